"""Tests with measured power (issue 25): each one decides mutants that the rest of the suite
let survive (docs/measurements.md, "Mutation testing"). The expected values come from the
math of the docstrings (the speed law's Δ(c), D = ∂Δ/∂c, the largest eigenvalue of a 2 × 2
covariance, the EKF bearing update), from numpy, or from the checked public path beside an
unchecked one; no expected number is read off the code under test.

Covered: the localizer's calibrator (runtime/localizer/calibrator.py) against a recording
filter and a real PoseEKF, DelaySearch.summary, pose_nees's refusals, the unchecked
predict_calibrated of the localizer, the generated programs' pose_bearing_update and the
steps of theirs the runtime does not call (update, update_sigma, set_landmark, the angular
init and set_circle_margin), the config's field helpers called in the test, LandmarkSlots,
refusals that name their argument, copies and pickles of both backends."""

import copy
import json
import math
import pickle
from dataclasses import dataclass

import numpy as np
import pytest

from anglestate.generated.py import angular_ekf, pose_filter
from anglestate.runtime import cbuild, cprogram, filters, mount
from anglestate.runtime.consistency import chi2_cdf, chi2_sf, fraction_inside, nees, nees_bounds, pose_nees
from anglestate.runtime.filters import AngularStateEKF, LandmarkSlots, PoseEKF
from anglestate.runtime.localizer.calibrator import Calibrator
from anglestate.runtime.localizer.config import (
    CalibrationConfig,
    ConfigError,
    FilterConfig,
    LocalizerConfig,
    _key,
    _one_of,
    _Table,
)
from anglestate.runtime.localizer.delay import DelayCandidate, DelaySearch

XY = [[4.0, 0.0], [0.0, 4.0], [-4.0, 0.0]]
SCALE = (1.1, 0.2)  # the speed law's a: prior mean, sigma
TURN = (0.3, 0.5)  # T (s)
WALK = (0.01, 0.02)  # variances per second of a and T


def speed_law(delta, sigma, rate, a, turn):
    """docs/logs.md's speed law, written out: Δ' = (a g Δx, a g Δy, Δψ), g = 1 − T|ω| (> 0
    here), Σ' = S Σ Sᵀ with S = diag(a g, a g, 1), and D = ∂Δ'/∂(a, T) padded to 3 × 3."""
    g = 1.0 - turn * rate
    assert g > 0.0
    moved = [a * g * delta[0], a * g * delta[1], delta[2]]
    s = np.diag([a * g, a * g, 1.0])
    scaled = (s @ np.reshape(sigma, (3, 3)) @ s).reshape(-1)
    d = np.array([[g * delta[0], -a * rate * delta[0], 0.0], [g * delta[1], -a * rate * delta[1], 0.0], [0, 0, 0]])
    return moved, scaled, d.reshape(-1)


class Recording:
    """A filter that records what the calibrator asks of it: the pose covariance it is
    given, the calibration states it is handed, and which predict it receives."""

    def __init__(self, covariance=None, calibration=(0.9, 0.1)):
        self.covariance = np.eye(3) if covariance is None else np.asarray(covariance, dtype=float)
        self.state = (np.array(calibration, dtype=float), np.diag([0.01, 0.04]))
        self.given = None
        self.calls = []

    def pose_and_covariance(self):
        return np.zeros(3), self.covariance.copy()

    def set_calibration(self, values, covariance):
        self.given = (list(values), np.array(covariance, dtype=float))
        self.handed = getattr(self, "handed", 0) + 1

    @property
    def calibration(self):
        return self.state[0].copy()

    def calibration_state(self):
        return self.state[0].copy(), self.state[1].copy(), np.zeros((3, 2))

    def _predict_floats(self, delta, sigma):
        self.calls.append(("plain", list(delta), list(sigma)))

    def _predict_calibrated_floats(self, delta, sigma, jacobian, noise):
        self.calls.append(("calibrated", list(delta), list(sigma), list(jacobian), list(noise)))


def calibrator(settle=0.0):
    return Calibrator(
        CalibrationConfig(model="speed_law", scale=SCALE, turn_factor=TURN, random_walk=WALK, settle_sigma=settle)
    )


DELTA = [0.2, 0.1, 0.3]
SIGMA = [0.01, 0.002, 0.0, 0.002, 0.02, 0.0, 0.0, 0.0, 0.03]


# ---- the calibrator ---------------------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.5, 2.0])
def test_calibrator_steps_dead_reckoning_at_its_prior(dt):
    """No filter: Δ(c), Σ(c) at the prior c with |ω| = |Δψ|/dt, and no terms."""
    c = calibrator()
    moved, sigma, terms = c.step(None, DELTA, SIGMA, dt)
    expected, scaled, _ = speed_law(DELTA, SIGMA, abs(DELTA[2]) / dt, SCALE[0], TURN[0])
    assert moved == pytest.approx(expected, rel=1e-12)
    assert sigma == pytest.approx(scaled, rel=1e-12)
    assert terms is None


def test_calibrator_takes_no_turn_rate_from_an_instant():
    """dt = 0 (a part of no duration): the rate is 0, so g = 1 and Δ' = (a Δx, a Δy, Δψ)."""
    moved, _, terms = calibrator().step(None, DELTA, SIGMA, 0.0)
    assert moved == pytest.approx([SCALE[0] * DELTA[0], SCALE[0] * DELTA[1], DELTA[2]], rel=1e-12)
    assert terms is None


def test_calibrator_hands_its_prior_to_the_filter_it_settles_on():
    """settle_sigma 0: the first detection's filter takes c and Pc = diag(σ²) of the priors;
    from then on its predictions are the calibrated ones, at its own c, with D padded to
    3 × 3 and the random walk's variances times dt on the diagonal."""
    c = calibrator()
    f = Recording(calibration=(0.9, 0.1))
    c.observe(f)
    values, covariance = f.given
    assert values == [SCALE[0], TURN[0]]
    np.testing.assert_allclose(covariance, np.diag([SCALE[1] ** 2, TURN[1] ** 2]), rtol=1e-12)
    dt = 0.5
    moved, sigma, terms = c.step(f, DELTA, SIGMA, dt)
    expected, scaled, jacobian = speed_law(DELTA, SIGMA, abs(DELTA[2]) / dt, 0.9, 0.1)  # the filter's c
    assert moved == pytest.approx(expected, rel=1e-12)
    assert sigma == pytest.approx(scaled, rel=1e-12)
    walk = [WALK[0] * dt, 0, 0, 0, WALK[1] * dt, 0, 0, 0, 0]
    assert terms is not None
    assert terms[0] == pytest.approx(list(jacobian), rel=1e-12, abs=1e-15)
    assert terms[1] == pytest.approx(walk, rel=1e-12, abs=0.0)
    assert len(f.calls) == 1 and f.calls[0][0] == "calibrated"
    assert f.calls[0][1:] == (moved, sigma, terms[0], terms[1])


def test_calibrator_predicts_a_filter_that_does_not_carry_the_states_plainly():
    """A filter it has not settled on: predicted with Δ(c), Σ(c) at the kept c, no terms."""
    c = calibrator(settle=0.5)
    f = Recording(covariance=np.eye(3))  # σ 1 m: not settled
    c.observe(f)
    assert f.given is None
    moved, sigma, terms = c.step(f, DELTA, SIGMA, 1.0)
    expected, scaled, _ = speed_law(DELTA, SIGMA, abs(DELTA[2]), SCALE[0], TURN[0])
    assert moved == pytest.approx(expected, rel=1e-12)
    assert terms is None
    assert f.calls == [("plain", moved, sigma)]


SPREADS = [
    [[0.3, 0.0], [0.0, 0.1]],
    [[0.1, 0.0], [0.0, 0.3]],
    [[0.2, 0.0], [0.0, 0.1]],
    [[0.2, 0.0], [0.0, 0.2]],
    [[0.1, 0.0], [0.0, 0.2]],
    [[0.3, 0.01], [0.01, 0.1]],
    [[0.2, 0.1], [0.1, 0.1]],
    [[0.12, 0.11], [0.11, 0.12]],
    [[0.24, 0.02], [0.02, 0.2]],
    [[0.05, 0.04], [0.04, 0.2]],
    [[0.26, 0.0], [0.0, 0.01]],
    [[0.01, 0.0], [0.0, 0.26]],
    [[0.24, 0.0], [0.0, 0.24]],
    [[0.15, 0.12], [0.12, 0.15]],
]


@pytest.mark.parametrize("spread", SPREADS)
def test_calibrator_settles_once_the_largest_position_variance_is_below_settle_sigma_squared(spread):
    """The states go to the filter when the largest eigenvalue of its position covariance
    (numpy's eigvalsh) is below settle_sigma² = 0.25, and only then."""
    covariance = np.zeros((3, 3))
    covariance[:2, :2] = spread
    covariance[2, 2] = 0.5
    c = calibrator(settle=0.5)
    f = Recording(covariance=covariance)
    c.observe(f)
    assert (f.given is not None) == (np.linalg.eigvalsh(np.array(spread)).max() < 0.25)


def test_calibrator_does_not_settle_at_exactly_settle_sigma():
    """The bound is strict: a largest variance of exactly settle_sigma² (0.25, with
    0.5 · (0.25 + 0.0625) + 0.5 · (0.25 − 0.0625) exact in binary) is not below it."""
    covariance = np.diag([0.25, 0.0625, 0.01])
    f = Recording(covariance=covariance)
    calibrator(settle=0.5).observe(f)
    assert f.given is None
    g = Recording(covariance=np.diag([0.249, 0.0625, 0.01]))
    calibrator(settle=0.5).observe(g)
    assert g.given is not None


def test_calibrator_keeps_a_lost_tracks_estimate_for_the_next():
    """drop of the carrying filter: its c and Pc are what the next filter is handed; drop of
    another filter (or None) changes nothing, and the carrying one still carries."""
    c = calibrator()
    first = Recording(calibration=(0.95, 0.2))
    c.observe(first)
    other = Recording(calibration=(5.0, 5.0))
    c.drop(other)
    c.drop(None)
    c.observe(None)
    c.observe(first)  # already carrying: not handed the prior again
    assert first.handed == 1
    c.step(first, DELTA, SIGMA, 1.0)
    assert first.calls[-1][0] == "calibrated"
    carried = c.summary(first)  # the carrying filter's estimate, σ from its Pc
    assert carried["scale"] == pytest.approx([0.95, 0.1]) and carried["turn_factor"] == pytest.approx([0.2, 0.2])
    assert c.summary(None) == {"scale": [SCALE[0], SCALE[1]], "turn_factor": [TURN[0], TURN[1]]}
    c.drop(first)
    summary = c.summary(None)
    assert summary["scale"] == pytest.approx([0.95, 0.1])
    assert summary["turn_factor"] == pytest.approx([0.2, 0.2])
    moved, _, terms = c.step(first, DELTA, SIGMA, 1.0)  # no longer carried: a plain predict at the kept c
    assert terms is None and first.calls[-1][0] == "plain"
    expected, _, _ = speed_law(DELTA, SIGMA, abs(DELTA[2]), 0.95, 0.2)
    assert moved == pytest.approx(expected, rel=1e-12)
    second = Recording()
    c.observe(second)
    assert second.given[0] == pytest.approx([0.95, 0.2])
    np.testing.assert_allclose(second.given[1], np.diag([0.01, 0.04]))


def test_calibrator_with_a_python_pose_filter():
    """The same with a real PoseEKF (Python backend): the filter starts from the priors, its
    calibrated predict moves the pose by Δ(c) and grows Pc by the random walk, and a drop
    keeps the filter's c, Pc."""
    c = calibrator()
    f = PoseEKF(XY, [0.0, 0.0, 0.0], np.diag([0.01, 0.01, 0.001]), 0.05, backend="python")
    c.observe(f)
    values, covariance, _ = f.calibration_state()
    np.testing.assert_allclose(values, [SCALE[0], TURN[0]])
    np.testing.assert_allclose(covariance, np.diag([SCALE[1] ** 2, TURN[1] ** 2]), rtol=1e-12)
    dt = 0.5
    moved, _, terms = c.step(f, DELTA, SIGMA, dt)
    assert terms is not None
    np.testing.assert_allclose(f.pose, moved, rtol=1e-12)  # from the origin, pose ⊕ Δ = Δ
    _, grown, _ = f.calibration_state()
    np.testing.assert_allclose(np.diag(grown), [SCALE[1] ** 2 + WALK[0] * dt, TURN[1] ** 2 + WALK[1] * dt])
    c.drop(f)
    assert c.summary(f)["scale"] == pytest.approx([SCALE[0], math.sqrt(SCALE[1] ** 2 + WALK[0] * dt)])


# ---- the delay search's summary ---------------------------------------------------------------


def test_delay_search_summary_lists_every_candidate_with_its_fields():
    """summary.json's delay_search: the chosen delay and, per candidate in the grid's order,
    its delay, log_likelihood, scored and lost (DelayCandidate's fields but the rate)."""
    candidates = [DelayCandidate(0.0, -12.5, 40, 1, 900.0), DelayCandidate(0.2, -3.25, 42, 0, 880.0)]
    summary = DelaySearch(candidates[1], None, candidates).summary()
    assert summary == {
        "chosen": 0.2,
        "candidates": [
            {"delay": c.delay, "log_likelihood": c.log_likelihood, "scored": c.scored, "lost": c.lost}
            for c in candidates
        ],
    }
    assert json.loads(json.dumps(summary)) == summary


# ---- pose_nees's refusals name their argument -------------------------------------------------


EYE = np.eye(3)


@pytest.mark.parametrize(
    "estimate, truth, covariance, message",
    [
        ([np.nan, 0, 0], [0, 0, 0], EYE, r"^estimate must be finite"),
        ([0, 0], [0, 0, 0], EYE, r"^estimate must have shape \(\.\.\., 3\)"),
        ([0, 0, 0], [0, np.inf, 0], EYE, r"^truth must be finite"),
        ([0, 0, 0], [0, 0], EYE, r"^truth must have shape \(\.\.\., 3\)"),
        (np.zeros((2, 3)), np.zeros((4, 3)), EYE, r"^estimate \(2, 3\) and truth \(4, 3\) do not broadcast"),
        ([0, 0, 0], [0, 0, 0], np.eye(2), r"^covariance must have shape \(\.\.\., 3, 3\)"),
    ],
)
def test_pose_nees_refusals_name_the_argument(estimate, truth, covariance, message):
    with pytest.raises(ValueError, match=message):
        pose_nees(estimate, truth, covariance)


def test_pose_nees_refuses_an_error_that_overflows():
    """Two finite poses whose difference is not finite (1.7e308 − (−1.7e308)): the error is
    refused by name, not turned into an infinite NEES."""
    with np.errstate(over="ignore"), pytest.raises(ValueError, match=r"^error must be finite"):
        pose_nees([1.7e308, 0.0, 0.0], [-1.7e308, 0.0, 0.0], EYE)


def test_pose_nees_wraps_the_heading_error():
    """ψ 3.1 against −3.1: the error is 6.2 − 2π, not 6.2."""
    value = pose_nees([1.0, 2.0, 3.1], [0.5, 2.0, -3.1], np.diag([0.25, 1.0, 0.01]))
    assert value == pytest.approx(0.25 / 0.25 + (6.2 - 2 * math.pi) ** 2 / 0.01, rel=1e-12)


# ---- the localizer's unchecked calibrated predict ---------------------------------------------


def calibrated_filter(backend="python"):
    f = PoseEKF(XY, [0.5, -0.2, 0.1], np.diag([0.04, 0.04, 0.01]), 0.05, backend=backend)
    f.set_calibration([1.0, 0.0], np.diag([0.01, 0.04]))
    return f


JACOBIAN = [0.2, -0.05, 0.0, 0.1, 0.02, 0.0, 0.0, 0.0, 0.0]
NOISE = [0.001, 0.0, 0.0, 0.0, 0.002, 0.0, 0.0, 0.0, 0.0]


def test_unchecked_calibrated_predict_is_the_checked_one():
    """_predict_calibrated_floats (the calibrator's, on floats already checked) leaves the
    filter where predict_calibrated (the public, checked path) does."""
    checked, unchecked = calibrated_filter(), calibrated_filter()
    checked.predict_calibrated(
        DELTA, np.reshape(SIGMA, (3, 3)), np.reshape(JACOBIAN, (3, 3))[:, :2], np.diag([0.001, 0.002])
    )
    unchecked._predict_calibrated_floats(DELTA, SIGMA, JACOBIAN, NOISE)
    for a, b in zip(checked.calibration_state(), unchecked.calibration_state()):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
    for a, b in zip(checked.pose_and_covariance(), unchecked.pose_and_covariance()):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(
    "sigma, noise, message",
    [
        (SIGMA[:4] + [math.nan] + SIGMA[5:], NOISE, r"^delta_covariance or calibration_noise must be finite \(predict"),
        (SIGMA, [-1.0] + NOISE[1:], r"^delta_covariance or calibration_noise must be symmetric and positive semi"),
    ],
)
def test_unchecked_calibrated_predict_refuses_as_the_program_does(sigma, noise, message):
    """The program's status becomes the error that names both arguments and the step."""
    f = calibrated_filter()
    before = f.pose_and_covariance()
    with pytest.raises(ValueError, match=message) as caught:
        f._predict_calibrated_floats(DELTA, sigma, JACOBIAN, noise)
    assert "refused it)" in str(caught.value)
    np.testing.assert_array_equal(f.pose_and_covariance()[0], before[0])


# ---- the generated programs' pose_bearing_update ----------------------------------------------

PROGRAMS = [pose_filter, angular_ekf]
POINT = (4.0, 1.0)
MOUNT = (0.3, -0.1, 0.2)


def wrap(angle):
    return math.remainder(angle, 2.0 * math.pi)


def ekf_bearing_update(pose, covariance, point, mount, bearing, noise):
    """The EKF update of a bearing z (sensor frame) of `point` from the sensor at pose ⊕ mount,
    written out: θ = atan2(ly − sy, lx − sx) − ψ − mψ, h = ∂θ/∂pose by hand, ν = wrap(z − θ),
    S = h P hᵀ + R, K = P hᵀ / S, pose + K ν (ψ wrapped), Joseph form (I − K h) P (I − K h)ᵀ + K R Kᵀ.
    (nis, pose', P', h, ν, S)."""
    x, y, psi = pose
    c, s = math.cos(psi), math.sin(psi)
    sx, sy = x + c * mount[0] - s * mount[1], y + s * mount[0] + c * mount[1]
    dx, dy = point[0] - sx, point[1] - sy
    r2 = dx * dx + dy * dy
    predicted = math.atan2(dy, dx) - psi - mount[2]
    h = np.array(
        [dy / r2, -dx / r2, (dy * (-s * mount[0] - c * mount[1]) - dx * (c * mount[0] - s * mount[1])) / r2 - 1]
    )
    p = np.reshape(covariance, (3, 3))
    innovation = wrap(bearing - predicted)
    variance = h @ p @ h + noise
    gain = p @ h / variance
    moved = np.array(pose, dtype=float) + gain * innovation
    moved[2] = wrap(moved[2])
    a = np.eye(3) - np.outer(gain, h)
    updated = a @ p @ a.T + noise * np.outer(gain, gain)
    return innovation * innovation / variance, moved, updated, h, innovation, variance


def bearing_update(program, pose, covariance, mounted=1, mount=MOUNT, bearing=0.3, noise=0.0025, gate=0.0):
    with np.errstate(all="ignore"):
        return program.pose_bearing_update(
            list(pose), tuple(np.ravel(covariance).tolist()), POINT, list(mount), mounted, bearing, noise, gate
        )


P0 = np.array([[0.04, 0.01, 0.002], [0.01, 0.05, -0.003], [0.002, -0.003, 0.01]])


@pytest.mark.parametrize("program", PROGRAMS)
@pytest.mark.parametrize("mounted", [0, 1])
def test_pose_bearing_update_is_the_ekf_update(program, mounted):
    """Accepted (no gate): OK, accepted 1 and the EKF update written out, from the sensor at
    pose ⊕ mount when mounted, at the pose itself (the mount ignored) when not."""
    pose = (0.2, -0.3, 0.4)
    status, accepted, nis, moved, updated, row, innovation, variance = bearing_update(program, pose, P0, mounted)
    expected = ekf_bearing_update(pose, P0, POINT, MOUNT if mounted else (0.0, 0.0, 0.0), 0.3, 0.0025)
    assert (status, accepted) == (program.OK, 1)
    assert nis == pytest.approx(expected[0], rel=1e-12)
    np.testing.assert_allclose(moved, expected[1], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.reshape(updated, (3, 3)), expected[2], rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(row, expected[3], rtol=1e-12, atol=1e-15)
    assert innovation == pytest.approx(expected[4], rel=1e-12)
    assert variance == pytest.approx(expected[5], rel=1e-12)


@pytest.mark.parametrize("program", PROGRAMS)
@pytest.mark.parametrize("mounted", [0, 1])
def test_pose_bearing_update_gated_keeps_the_state(program, mounted):
    """ν²/S above the gate's threshold: OK with accepted 0, the pose and covariance given back,
    and the ν²/S, h, ν, S it decided on."""
    pose = (0.2, -0.3, 0.4)
    status, accepted, nis, moved, updated, row, innovation, variance = bearing_update(
        program, pose, P0, mounted, bearing=2.5, gate=3.84
    )
    expected = ekf_bearing_update(pose, P0, POINT, MOUNT if mounted else (0.0, 0.0, 0.0), 2.5, 0.0025)
    assert expected[0] > 3.84
    assert (status, accepted) == (program.OK, 0)
    assert nis == pytest.approx(expected[0], rel=1e-12)
    assert list(moved) == list(pose) and list(updated) == P0.ravel().tolist()
    np.testing.assert_allclose(row, expected[3], rtol=1e-12, atol=1e-15)
    assert (innovation, variance) == pytest.approx(expected[4:], rel=1e-12)


@pytest.mark.parametrize("program", PROGRAMS)
@pytest.mark.parametrize("mounted, pose", [(0, (4.0, 1.0, 0.5)), (1, (3.5, 1.25, 0.0))])
def test_pose_bearing_update_from_the_landmark_itself(program, mounted, pose):
    """The sensor on the landmark (at pose ⊕ mount = (4, 1), exact in binary): ERR_ON_LANDMARK, nothing accepted,
    the state given back, ν²/S and ν 0 and S NaN (the C twin's outputs, generated/c, of the
    same program: ``*nis = 0, *innovation = 0, *variance = NAN``)."""
    status, accepted, nis, moved, updated, _, innovation, variance = bearing_update(
        program, pose, P0, mounted, mount=(0.5, -0.25, 0.2)
    )
    assert (status, accepted, nis, innovation) == (program.ERR_ON_LANDMARK, 0, 0.0, 0.0)
    assert math.isnan(variance)
    assert list(moved) == list(pose) and list(updated) == P0.ravel().tolist()


def refused(program, result, status, pose, covariance):
    assert result[:2] == (status, 0)
    assert list(result[3]) == list(pose) and list(result[4]) == np.ravel(covariance).tolist()


@pytest.mark.parametrize("program", PROGRAMS)
def test_pose_bearing_update_refuses_an_innovation_variance_that_overflows(program):
    """P = 1.7e308 I: S = h P hᵀ + R > REAL_MAX (h_ψ = −1 alone gives 1.7e308, plus the position
    terms): ERR_OVERFLOW, nothing accepted."""
    covariance = np.diag([1.7e308] * 3)
    refused(
        program, bearing_update(program, (0.0, 0.0, 0.1), covariance), program.ERR_OVERFLOW, (0.0, 0.0, 0.1), covariance
    )


@pytest.mark.parametrize("program", PROGRAMS)
def test_pose_bearing_update_refuses_a_covariance_that_overflows(program):
    """Position variances 1.5e308 correlated 0.9 with a finite S (about 5e306): the updated
    pose is finite, its covariance not (1.5e308 · (1 + …) terms): ERR_OVERFLOW, nothing accepted."""
    covariance = np.diag([1.5e308, 1.5e308, 1e-300])
    covariance[0, 1] = covariance[1, 0] = 0.9 * 1.5e308
    result = bearing_update(program, (0.0, 0.0, 0.1), covariance, mounted=0, noise=1e-300)
    assert math.isfinite(result[7])
    refused(program, result, program.ERR_OVERFLOW, (0.0, 0.0, 0.1), covariance)


@pytest.mark.parametrize("program", PROGRAMS)
def test_pose_bearing_update_heading_up_to_max_angle(program):
    """The updated heading may reach MAX_ANGLE (|ψ| <= MAX_ANGLE, the bound fuse's bearing
    check has too): ψ = MAX_ANGLE with a heading gain far below its ulp is accepted; a gain
    that carries ψ beyond it is ERR_OVERFLOW with nothing accepted."""
    at = (0.0, 0.0, program.MAX_ANGLE)
    small = np.diag([0.01, 0.01, 1e-12])  # K_ψ ν ~ 1e-12, half an ulp of 1e9 is 6e-8
    status, accepted = bearing_update(program, at, small)[:2]
    assert (status, accepted) == (program.OK, 1)
    expected = ekf_bearing_update(at, small, POINT, MOUNT, 0.3, 0.0025)
    assert expected[1][2] == pytest.approx(wrap(program.MAX_ANGLE), abs=1e-6)
    wide = np.diag([0.01, 0.01, 1.0])
    assert ekf_bearing_update(at, wide, POINT, MOUNT, -1.0, 0.0025)[1][2] != 0.0
    refused(program, bearing_update(program, at, wide, bearing=-1.0), program.ERR_OVERFLOW, at, wide)


# eigenvalues 2.7, 3.0e7 and 7.8e18: a span beyond double precision (1/ε ≈ 4.5e15)
SPANNING = np.array(
    [
        [4.566986384894916e16, -5.897883543489723e17, -7.86128050790158e16],
        [-5.897883543489723e17, 7.616626669936591e18, 1.0152190751796352e18],
        [-7.86128050790158e16, 1.0152190751796352e18, 1.353184047774308e17],
    ]
)


@pytest.mark.parametrize("program", PROGRAMS)
def test_pose_bearing_update_refuses_an_indefinite_result(program):
    """A covariance whose numbers span more than double precision, updated by a precise
    bearing: ERR_INDEFINITE, nothing accepted (docs of the status); the same covariance
    with a bearing so noisy it changes nearly nothing is accepted."""
    assert np.linalg.eigvalsh(SPANNING).min() / np.linalg.eigvalsh(SPANNING).max() < np.finfo(float).eps
    refused(
        program,
        bearing_update(program, (0.0, 0.0, 0.1), SPANNING, mounted=0, noise=1e-3),
        program.ERR_INDEFINITE,
        (0.0, 0.0, 0.1),
        SPANNING,
    )
    assert bearing_update(program, (0.0, 0.0, 0.1), SPANNING, mounted=0, noise=1e6)[:2] == (program.OK, 1)


# ---- the config's field declarations (_key, _one_of), called in the test ----------------------


def declared_table():
    """A table declared with the config's own helpers inside the test (the real tables are
    declared at import, where no test sees the helpers run): a choice, a checked number, a
    required key and a list of any length."""

    @dataclass(frozen=True)
    class Demo(_Table):
        TABLE = "demo"

        need: tuple = _key((0.0, 0.0), missing="[a, b] in a [demo] table")
        kind: str = _one_of("left", "right")
        size: float = _key(1.5, lambda v: v > 0, "a positive number")
        many: tuple = _key((1.0,), any_length=True)

    return Demo


def test_declared_table_defaults_and_requires():
    demo = declared_table()
    table = demo.from_dict({"need": [1, 2]})
    assert (table.need, table.kind, table.size, table.many) == ((1.0, 2.0), "left", 1.5, (1.0,))
    assert demo.from_dict({"need": [1, 2], "many": [1, 2, 3]}).many == (1.0, 2.0, 3.0)
    with pytest.raises(ConfigError, match=r"^key demo\.need: expected \[a, b\] in a \[demo\] table, missing$"):
        demo.from_dict({"kind": "right"})
    with pytest.raises(TypeError):
        demo()  # a required key has no default


@pytest.mark.parametrize(
    "keys, message",
    [
        ({"kind": "up"}, r"""^key demo\.kind: expected "left" or "right", got 'up'$"""),
        ({"kind": 3}, r"^key demo\.kind: expected a string, got 3$"),
        ({"size": -2}, r"^key demo\.size: expected a positive number, got -2\.0$"),
        ({"need": [1]}, r"^key demo\.need: expected a list of 2 finite numbers, got \[1\]$"),
        ({"many": [1, "x"]}, r"^key demo\.many: expected a list of finite numbers, got \[1, 'x'\]$"),
    ],
)
def test_declared_table_refusals(keys, message):
    with pytest.raises(ConfigError, match=message):
        declared_table().from_dict({"need": [0, 0], **keys})


def test_real_tables_choices_and_checks():
    """The tables declared at import: the first choice is the default, another choice is
    taken, one not offered is refused naming every choice; a check refuses by its words."""
    assert FilterConfig().type == "angular" and FilterConfig(type="pose").type == "pose"
    assert FilterConfig().backend == "auto"
    with pytest.raises(ConfigError, match=r"""^key filter\.backend: expected "auto" or "python" or "c", got 'rust'$"""):
        FilterConfig(backend="rust")
    with pytest.raises(ConfigError, match=r"^key filter\.bearing_sigma: expected a positive number \(rad\), got 0\.0$"):
        FilterConfig(bearing_sigma=0)
    with pytest.raises(
        ConfigError, match=r"^x\.toml: key initial\.pose: expected \[x, y, psi\] in an \[initial\] table"
    ):
        LocalizerConfig.from_dict({"initial": {"sigma": [1, 1, 1]}}, source="x.toml")


# ---- the programs' steps the runtime does not call (their C API's) ----------------------------

FLAT = [4.0, 0.0, 0.0, 4.0, -4.0, 0.0, 0.5, -3.5]  # four landmarks x1 y1 ...
START = [0.3, -0.2, 0.1]
START_P = (0.04, 0.0, 0.0, 0.0, 0.04, 0.0, 0.0, 0.0, 0.01)


def fields_of(ekf):
    return [getattr(ekf, name) for name in type(ekf).__slots__]


def started(program):
    if program is pose_filter:
        ekf = pose_filter.PoseEkf()
        status = pose_filter.init(ekf, 4, FLAT, START, START_P, 0.05, 0.0, (0.1, 0.0, 0.0))
    else:
        ekf = angular_ekf.AngularEkf()
        status = angular_ekf.init_with_margins(
            ekf, 4, FLAT, START, START_P, 0.05, 0.0, 1e-9, (0.1, 0.0, 0.0), angular_ekf.CIRCLE_MARGIN_ENTER, 8.0
        )
    assert status == program.OK
    return ekf


@pytest.mark.parametrize("program", PROGRAMS)
@pytest.mark.parametrize("landmark, bearing", [(0, -0.2), (3, -1.9), (1, 1.4)])
def test_program_update_is_update_variance_at_the_filters_variance(program, landmark, bearing):
    """update: the bearing with the filter's bearing variance; update_sigma: with σ² of its own
    σ; both the same step (result and every field) as update_variance with that variance."""
    a, b = started(program), started(program)
    assert a.bearing_variance == pytest.approx(0.05**2, rel=1e-15)
    assert (
        program.update(a, landmark, bearing)
        == program.update_variance(b, landmark, bearing, 0.05**2)
        == (program.OK, 1)
    )
    assert fields_of(a) == fields_of(b)
    c, d = started(program), started(program)
    assert program.update_sigma(c, landmark, bearing, 0.25) == program.update_variance(d, landmark, bearing, 0.0625)
    assert fields_of(c) == fields_of(d)
    assert fields_of(c) != fields_of(a)  # a different variance, a different step


@pytest.mark.parametrize("program", PROGRAMS)
@pytest.mark.parametrize(
    "sigma, status",
    [
        (math.nan, "ERR_NONFINITE"),
        (math.inf, "ERR_NONFINITE"),
        (0.0, "ERR_ARGUMENT"),
        (-0.1, "ERR_ARGUMENT"),
        (1e-160, "ERR_ARGUMENT"),
    ],
)
def test_program_update_sigma_refuses_a_sigma_without_a_normal_square(program, sigma, status):
    """σ not finite: ERR_NONFINITE; σ <= 0 or with a square below the normal range (1e-320):
    ERR_ARGUMENT; nothing accepted, the filter untouched."""
    ekf = started(program)
    before = fields_of(ekf)
    assert program.update_sigma(ekf, 0, -0.2, sigma) == (getattr(program, status), 0)
    assert fields_of(ekf) == before


@pytest.mark.parametrize("program", PROGRAMS)
@pytest.mark.parametrize("landmark", [-1, 4])
def test_program_update_refuses_a_landmark_not_in_the_map(program, landmark):
    ekf = started(program)
    before = fields_of(ekf)
    assert program.update(ekf, landmark, 0.1) == (program.ERR_INDEX, 0)
    assert program.update_sigma(ekf, landmark, 0.1, 0.1) == (program.ERR_INDEX, 0)
    assert fields_of(ekf) == before


@pytest.mark.parametrize(
    "landmark, x, y, status",
    [
        (-1, 1.0, 1.0, "ERR_INDEX"),
        (4, 1.0, 1.0, "ERR_INDEX"),
        (1, math.nan, 1.0, "ERR_NONFINITE"),
        (1, 1.0, math.inf, "ERR_NONFINITE"),
    ],
)
def test_pose_program_set_landmark_refusals(landmark, x, y, status):
    ekf = started(pose_filter)
    before = fields_of(ekf)
    assert pose_filter.set_landmark(ekf, landmark, x, y) == getattr(pose_filter, status)
    assert fields_of(ekf) == before


@pytest.mark.parametrize("landmark", [0, 3])
def test_pose_program_set_landmark_moves_one_landmark(landmark):
    """The landmark's two coordinates and nothing else; its next bearing is predicted from
    there: the same update as a filter started with the moved map."""
    ekf = started(pose_filter)
    assert pose_filter.set_landmark(ekf, landmark, 2.5, -1.5) == pose_filter.OK
    moved = list(FLAT)
    moved[2 * landmark : 2 * landmark + 2] = [2.5, -1.5]
    assert ekf.landmarks[:8] == moved and ekf.landmarks[8:] == [0.0] * (len(ekf.landmarks) - 8)
    fresh = pose_filter.PoseEkf()
    assert pose_filter.init(fresh, 4, moved, START, START_P, 0.05, 0.0, (0.1, 0.0, 0.0)) == pose_filter.OK
    assert pose_filter.update(ekf, landmark, -0.5) == pose_filter.update(fresh, landmark, -0.5)
    assert fields_of(ekf) == fields_of(fresh)


@pytest.mark.parametrize(
    "start, epsilon", [(START, 1e-9), ([1.0, 1.0, 7.0], 1e-6), (START, 0.0), ([math.nan, 0.0, 0.0], 1e-9)]
)
def test_angular_program_init_is_init_with_margins_4_and_8(start, epsilon):
    """init: init_with_margins with the default margins (4 and 8 standard deviations), the
    same status and the same state, refusals included."""
    a, b = angular_ekf.AngularEkf(), angular_ekf.AngularEkf()
    assert (angular_ekf.CIRCLE_MARGIN_ENTER, angular_ekf.CIRCLE_MARGIN_LEAVE) == (4.0, 8.0)
    mount = (0.1, -0.05, 0.2)
    status = angular_ekf.init(a, 4, FLAT, start, START_P, 0.05, 3.84, epsilon, mount)
    assert status == angular_ekf.init_with_margins(b, 4, FLAT, start, START_P, 0.05, 3.84, epsilon, mount, 4.0, 8.0)
    assert status == (angular_ekf.OK if epsilon > 0 and start[0] == start[0] else status)
    assert fields_of(a) == fields_of(b)
    if status == angular_ekf.OK:
        assert (a.margin_enter, a.margin_leave, a.count, a.gate_threshold, a.epsilon) == (4.0, 8.0, 4, 3.84, epsilon)


@pytest.mark.parametrize(
    "enter, leave, status",
    [
        (2.0, 3.0, "OK"),
        (0.0, 0.0, "OK"),
        (5.0, 5.0, "OK"),
        (3.0, 2.0, "ERR_ARGUMENT"),
        (-1.0, 2.0, "ERR_ARGUMENT"),
        (math.nan, 2.0, "ERR_NONFINITE"),
        (1.0, math.inf, "ERR_NONFINITE"),
    ],
)
def test_angular_program_set_circle_margin(enter, leave, status):
    """Finite margins with 0 <= enter <= leave are taken, as given; else refused, the filter untouched."""
    ekf = started(angular_ekf)
    before = fields_of(ekf)
    assert angular_ekf.set_circle_margin(ekf, enter, leave) == getattr(angular_ekf, status)
    if status == "OK":
        assert (ekf.margin_enter, ekf.margin_leave) == (enter, leave)
        before[type(ekf).__slots__.index("margin_enter")] = enter
        before[type(ekf).__slots__.index("margin_leave")] = leave
    assert fields_of(ekf) == before


# ---- the pose filter's landmark slots ---------------------------------------------------------


def test_landmark_slots_load_into_the_slot_loaded_longest_ago():
    """Slot k starts with map index k; an index not held goes into the slot loaded longest
    ago (round robin from slot 0), and is then held there."""
    slots = LandmarkSlots(3)
    assert [slots.slot(k) for k in (0, 1, 2)] == [(0, False), (1, False), (2, False)]
    assert slots.slot(7) == (0, True)
    assert slots.slot(7) == (0, False)
    assert slots.slot(0) == (1, True)  # 0 was evicted; slot 1 is now the oldest
    assert slots.slot(9) == (2, True)
    assert slots.slot(1) == (0, True)  # round again: 7 leaves slot 0
    assert [slots.slot(k) for k in (1, 0, 9)] == [(0, False), (1, False), (2, False)]
    copied = slots.copy()
    assert copied.slot(4) == (1, True)  # 0 leaves the copy's slot 1
    assert slots.slot(0) == (1, False)  # but not the original's
    assert copied.slot(0) == (2, True)
    assert slots.slot(4) == (1, True)


def test_python_pose_filter_on_a_map_larger_than_its_slots():
    """PoseEKF (Python backend) on 40 landmarks, more than the program's 32 slots: each
    update is that of a filter holding only the landmarks it was given, whichever slot the
    landmark was loaded into."""
    angles = np.linspace(0.0, 2.0 * math.pi, 40, endpoint=False)
    big = np.column_stack([6.0 * np.cos(angles), 6.0 * np.sin(angles)])
    large = PoseEKF(big, START, np.reshape(START_P, (3, 3)), 0.05, backend="python")
    for k, bearing in [(35, 0.4), (2, -1.0), (39, 0.2), (35, 0.35), (0, 0.1), (38, 1.0)]:
        small = PoseEKF(big[[k]], large.pose, large.pose_covariance, 0.05, backend="python")
        assert large.update(k, bearing) == small.update(0, bearing)
        np.testing.assert_array_equal(large.pose, small.pose)
        np.testing.assert_array_equal(large.pose_covariance, small.pose_covariance)


# ---- refusals that name their argument (consistency, mount) -----------------------------------


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: chi2_cdf("a", 2), r"^x must hold real numbers"),
        (lambda: chi2_sf([1j], 2), r"^x must hold real numbers"),
        (lambda: nees([np.nan, 0.0], np.eye(2)), r"^error must be finite"),
        (lambda: nees([0.0, 0.0], np.eye(3)), r"^covariance must have shape \(\.\.\., 2, 2\)"),
        (lambda: nees_bounds(3, 2, probability="most"), r"^probability must be a number in \(0, 1\), got 'most'$"),
        (lambda: fraction_inside(["a"], (0, 1)), r"^values must hold real numbers"),
        (lambda: fraction_inside([], (0, 1)), r"^values must not be empty$"),
        (lambda: mount.sensor_pose([0.0, 0.0], [0.0, 0.0, 0.0]), r"^pose must have shape \(\.\.\., 3\)"),
        (lambda: mount.sensor_pose([0.0, 0.0, 0.0], [0.0, 0.0]), r"^mount must have shape \(\.\.\., 3\)"),
        (lambda: mount.robot_pose([0.0, 0.0], [0.0, 0.0, 0.0]), r"^sensor pose must have shape \(\.\.\., 3\)"),
        (lambda: mount.robot_pose([0.0, 0.0, 0.0], [0.0]), r"^mount must have shape \(\.\.\., 3\)"),
        (lambda: mount.sensor_displacement([0.0], [0.0, 0.0, 0.0]), r"^delta must have shape \(\.\.\., 3\)"),
        (lambda: mount.sensor_displacement([0.0, 0.0, 0.0], [0.0, 0.0]), r"^mount must have shape \(\.\.\., 3\)"),
    ],
)
def test_refusals_name_the_argument(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_nees_of_an_empty_batch_is_empty():
    """No rows (0, n) against (0, n, n): no NEES, not an error."""
    result = nees(np.zeros((0, 3)), np.zeros((0, 3, 3)))
    assert isinstance(result, np.ndarray) and result.shape == (0,)


@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
def test_python_filter_copy_is_independent(cls):
    """copy.copy of a Python-backend filter: the same state, stepped apart afterwards."""
    ekf = cls(XY, START, np.reshape(START_P, (3, 3)), 0.05, backend="python")
    twin = copy.copy(ekf)
    assert twin.backend == "python"
    np.testing.assert_array_equal(twin.pose, ekf.pose)
    assert twin.update(0, -0.1)
    assert not np.array_equal(twin.pose, ekf.pose)
    assert ekf.update(0, -0.1)
    np.testing.assert_array_equal(twin.pose, ekf.pose)


@pytest.mark.skipif(not cbuild.available(), reason="no C compiler")
@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
def test_c_filter_says_its_backend_and_pickles(cls):
    """backend="c" reports "c"; a pickled C filter is restored into a state buffer of its own
    and steps as the original does."""
    ekf = cls(XY, START, np.reshape(START_P, (3, 3)), 0.05, backend="c")
    assert ekf.backend == "c"
    twin = pickle.loads(pickle.dumps(ekf))
    assert twin.backend == "c" and not isinstance(twin._state, bytes)
    assert twin.update(1, 1.2) == ekf.update(1, 1.2)
    np.testing.assert_array_equal(twin.pose_covariance, ekf.pose_covariance)


@pytest.mark.parametrize("backend", ["python", "c"])
def test_a_pickled_filter_restores_in_a_process_that_made_no_program(backend, monkeypatch):
    """Unpickled where no program was made yet (a fresh worker process: the cache of
    programs empty), the filter makes its own and steps as the original does."""
    if backend == "c" and not cbuild.available():
        pytest.skip("no C compiler")
    ekf = PoseEKF(XY, START, np.reshape(START_P, (3, 3)), 0.05, backend=backend)
    data = pickle.dumps(ekf)
    monkeypatch.setattr(filters, "_PROGRAMS", {})
    twin = pickle.loads(data)
    assert twin.backend == backend
    assert copy.copy(twin).update(2, 2.9) == ekf.update(2, 2.9)
    assert twin.update(2, 2.9)
    np.testing.assert_array_equal(twin.pose, ekf.pose)


@pytest.mark.skipif(not cbuild.available(), reason="no C compiler")
def test_c_program_binds_the_library_it_is_given():
    """c_program(module, lib): the entry points are looked up in that library, not the build's."""

    class Looked:
        def __init__(self, lib):
            self.lib, self.names = lib, []

        def __getattr__(self, name):
            self.names.append(name)
            return getattr(self.lib, name)

    lib = Looked(cbuild.library())
    program = cprogram.c_program(pose_filter, lib)
    assert program.backend == "c"
    assert "anglestate_pose_ekf_init" in lib.names


@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e6])
def test_nees_symmetry_tolerance_is_relative_to_the_matrix(scale):
    """The covariance's asymmetry is judged against its largest entry (1e-9 of it) at any
    scale: 1e-6 of it refused, 1e-12 of it taken (and the NEES of the symmetric part)."""
    for relative, refused in ((1e-6, True), (1e-12, False)):
        covariance = scale * np.array([[2.0, 1.0 + relative], [1.0, 2.0]])
        if refused:
            with pytest.raises(ValueError, match=r"^covariance must be symmetric"):
                nees([1.0, 0.0], covariance)
        else:
            assert nees([1.0, 0.0], covariance) == pytest.approx(2.0 / 3.0 / scale, rel=1e-9)
