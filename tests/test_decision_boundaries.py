"""Tests at the decision boundaries (issue 25): tests with measured power.

- **The χ² gate within 1 % of its threshold.** A detection whose NIS is 0.99 of the
  χ²₁ quantile is taken, one at 1.01 is refused, for both filters and both backends, a
  basis landmark and a landmark outside the basis, the localizer's association gate
  alike. The NIS is built here from the filter's reported state (S = h C hᵀ + σ², h
  written here) and the threshold from scipy, not from the runtime's own quantile. A gate
  on χ²₂ (its quantile is 1.15 to 1.7 times χ²₁'s at these probabilities) or a threshold
  2 % off fails them (test_the_boundary_check_catches_wrong_gates).
- **NEES sized for the process Jacobian.** The 2000-run NEES of test_filters.py has a
  detection on every tick, so the prediction's Jacobian F hardly enters the final
  covariance: F with a wrong sign in ∂d/∂p passes it. Here the robot dead-reckons 2 m
  (40 odometry steps of 0.1 s, no detection) from a start known to 5 cm and 0.03 rad, so
  the final covariance is F's: the same two-sided χ² test (false alarm 1e-3) over 2000
  runs, which a 10 % covariance error fails with probability 0.97 (test_filters.
  nees_power: 0.974 and 0.972), and which F with the sign of ∂d/∂p flipped (the angular-state filter) or
  with ∂(x, y)/∂ψ negated (the pose filter) fails on 300 of the same runs.
"""

import numpy as np
import pytest
from filter_runs import LANDMARKS, make_run
from scipy import stats
from test_filters import NEES_FALSE_ALARM, nees_power, nees_test

from anglestate.generated.py import angular_ekf, pose_filter
from anglestate.runtime import cbuild, filter_base, triangulate
from anglestate.runtime.consistency import pose_nees
from anglestate.runtime.filters import AngularStateEKF, PoseEKF

PROBABILITIES = (0.9, 0.99, 0.9999, 1 - 1e-6)
MARGIN = 0.01  # the NIS at (1 ∓ MARGIN) times the threshold
P0 = np.diag([0.02**2, 0.015**2, 0.01**2])
START = np.array([0.4, -0.3, 0.7])
SIGMA = 2e-3


def _backends():
    backends = ["python"]
    if cbuild.available():
        backends.append("c")
    return backends


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _bearing_row(pose, point):
    """(θ, ∂θ/∂(x, y, ψ)) of the landmark at point from the pose, written here."""
    dx, dy = point[0] - pose[0], point[1] - pose[1]
    r2 = dx * dx + dy * dy
    return np.arctan2(dy, dx) - pose[2], np.array([dy / r2, -dx / r2, -1.0])


def _predicted(ekf, landmark):
    """(predicted bearing, S) of a detection of ``landmark`` for the filter's state: a basis
    bearing of the angular state is θk itself with S = Pkk + σ²; any other is the bearing
    from the reported pose with S = h C hᵀ + σ²."""
    if isinstance(ekf, AngularStateEKF) and landmark in ekf.basis:
        k = ekf.basis.index(landmark)
        return ekf.bearings[k], ekf.bearing_covariance[k, k] + SIGMA**2
    bearing, h = _bearing_row(ekf.pose, ekf.landmarks[landmark])
    return bearing, h @ ekf.pose_covariance @ h + SIGMA**2


def gate_mismatches(make, landmarks):
    """[(probability, landmark, side, factor, accepted, nis)] of every decision the gate gets
    wrong: for each probability, landmark and side (±), a fresh filter from make(probability)
    sees a detection at NIS (1 − MARGIN)·χ²₁ (must be taken) and (1 + MARGIN)·χ²₁ (must be
    refused); the NIS it reports must be that one to 1e-9 relative."""
    wrong = []
    for probability in PROBABILITIES:
        threshold = stats.chi2.ppf(probability, 1)
        for landmark in landmarks:
            for side in (1.0, -1.0):
                for factor in (1 - MARGIN, 1 + MARGIN):
                    ekf = make(probability)
                    predicted, s = _predicted(ekf, landmark)
                    z = float(_wrap(predicted + side * np.sqrt(factor * threshold * s)))
                    accepted = ekf.update(landmark, z)
                    nis = ekf.last_nis
                    if accepted != (factor < 1) or abs(nis - factor * threshold) > 1e-9 * threshold:
                        wrong.append((probability, landmark, side, factor, accepted, nis))
    return wrong


FOUR = np.vstack([LANDMARKS, [[4.0, 3.0]]])


def _filter(cls, landmarks, backend):
    def make(probability):
        return cls(landmarks, START, P0, SIGMA, gate_probability=probability, backend=backend)

    return make


@pytest.mark.parametrize("backend", _backends())
@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
def test_gate_decides_within_one_percent_of_its_threshold(cls, backend):
    make = _filter(cls, FOUR, backend)
    outside = sorted(set(range(4)) - set(make(0.9).basis)) if cls is AngularStateEKF else []
    assert cls is PoseEKF or len(outside) == 1  # a landmark outside the basis: H = h J
    assert gate_mismatches(make, range(4)) == []


@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
def test_the_boundary_check_catches_wrong_gates(cls, monkeypatch):
    """The mutants of the one gate rule fail the check above: the χ²₂ quantile in place of
    χ²₁ (filter_base.gate_threshold), and the threshold shifted by 2 %."""
    make = _filter(cls, FOUR, "python")
    chi2_quantile = filter_base.chi2_quantile
    monkeypatch.setattr(filter_base, "chi2_quantile", lambda p, dof: chi2_quantile(p, dof + 1))
    assert len(gate_mismatches(make, [0])) >= len(PROBABILITIES) * 2  # every 1.01 taken
    monkeypatch.setattr(filter_base, "chi2_quantile", lambda p, dof: 1.02 * chi2_quantile(p, dof))
    assert gate_mismatches(make, [0])


def test_the_association_gate_decides_within_one_percent_of_its_threshold():
    """runtime.association.gate_candidates keeps a landmark at NIS 0.99 of the gate and
    drops it at 1.01; the localizer's gates are scipy's χ² quantiles with 1 and 2 degrees
    of freedom (the joint test of two detections has two)."""
    from anglestate.runtime.association import gate_candidates
    from anglestate.runtime.localizer import LocalizerConfig
    from anglestate.runtime.localizer.associator import Associator

    for probability in PROBABILITIES:
        config = LocalizerConfig().updated({"filter": {"gate_probability": probability}})
        associator = Associator(None, config)  # its map is not needed for its gates
        for dof in (1, 2):
            assert associator.gate(dof) == pytest.approx(stats.chi2.ppf(probability, dof), rel=1e-9)
        gate = associator.gate(1)
        for landmark in range(4):
            predicted, h = _bearing_row(START, FOUR[landmark])
            s = h @ P0 @ h + SIGMA**2
            for side in (1.0, -1.0):
                for factor in (1 - MARGIN, 1 + MARGIN):
                    z = float(_wrap(predicted + side * np.sqrt(factor * gate * s)))
                    inside, nis = gate_candidates(
                        START, P0, FOUR, np.zeros(3), z, SIGMA**2, gate, (0.0, 100.0), 2 * np.pi
                    )
                    assert (landmark in inside) == (factor < 1), (probability, landmark, side, factor)
                    if landmark in inside:
                        assert nis[list(inside).index(landmark)] == pytest.approx(factor * gate, rel=1e-9)


# ---- NEES sized for the process Jacobian --------------------------------------------------------

DEAD_RECKONING = dict(steps=40, dt=0.1, detect_every=10**9, odometry_sigma=(1e-3, 1e-3, 1e-3))
DR_INITIAL_SIGMA = (0.05, 0.05, 0.03)
DR_RUNS, DR_MUTANT_RUNS = 2000, 300


def _dead_reckoning_nees(cls, runs, backend="auto"):
    """One pose NEES per run at the end of 2 m of dead reckoning (truth in closed form)."""
    rng = np.random.default_rng(20261222)
    nees = []
    for _ in range(runs):
        run = make_run(rng, phase=rng.uniform(0, 2 * np.pi), initial_sigma=DR_INITIAL_SIGMA, **DEAD_RECKONING)
        ekf = cls(LANDMARKS, run.initial_pose, run.initial_covariance, run.bearing_sigma, backend=backend)
        for delta in run.deltas:
            ekf.predict(delta, run.delta_covariance)
        nees.append(float(pose_nees(ekf.pose, run.true_poses[-1], ekf.pose_covariance)))
    return np.array(nees)


@pytest.fixture(scope="module")
def dead_reckoning_nees():
    return {cls: _dead_reckoning_nees(cls, DR_RUNS) for cls in (PoseEKF, AngularStateEKF)}


@pytest.mark.parametrize("cls", [PoseEKF, AngularStateEKF])
def test_dead_reckoning_nees_is_consistent_and_detects_ten_percent(cls, dead_reckoning_nees):
    """Consistent over 2000 runs; the covariance 10 % too small or too large (scaling P0 and
    Q scales P exactly: no update) fails: with probability 0.974 and 0.972 by nees_power,
    and on these runs."""
    nees = dead_reckoning_nees[cls]
    assert nees_test(nees)[0], nees.mean()
    assert nees_power(DR_RUNS, 1.1) > 0.97 and nees_power(DR_RUNS, 1 / 1.1) > 0.97
    assert not nees_test(1.1 * nees)[0] and not nees_test(nees / 1.1)[0]


_angular_state_predict = angular_ekf._angular_state_predict
_pose_compose = pose_filter._pose_compose


def angular_predict_with_the_distance_sign_flipped(bearings, landmarks, delta):
    """The generated prediction with ∂di/∂p = +(Li − p)/di instead of −(Li − p)/di
    (derive/angular_state.distance_jacobian): F = D + T·∂d/∂θ becomes D − T·∂d/∂θ, i.e.
    2D − F, D = diag(∂θi'/∂θi) of the turned form (written here), T·∂d/∂θ off it."""
    predicted, f, g, reliability = _angular_state_predict(bearings, landmarks, delta)
    f = np.reshape(f, (3, 3))
    points = np.reshape(landmarks, (3, 2))
    position = triangulate(np.array(bearings), points)[:2]
    dx, dy, _ = delta
    direct = np.empty(3)
    for i, theta in enumerate(bearings):
        d = np.hypot(*(points[i] - position))
        across, along = np.sin(theta) * dx - np.cos(theta) * dy, d - np.cos(theta) * dx - np.sin(theta) * dy
        across_t, along_t = np.cos(theta) * dx + np.sin(theta) * dy, np.sin(theta) * dx - np.cos(theta) * dy
        direct[i] = 1.0 + (along * across_t - across * along_t) / (across * across + along * along)
    mutant = -f + np.diag(2.0 * direct)
    return predicted, tuple(mutant.ravel().tolist()), g, reliability


def pose_compose_with_the_heading_sign_flipped(pose, delta):
    """pose ⊕ Δ with ∂(x, y)/∂ψ negated in F."""
    moved, f, g = _pose_compose(pose, delta)
    f = list(f)
    f[2], f[5] = -f[2], -f[5]
    return moved, tuple(f), g


@pytest.mark.parametrize(
    "cls, module, name, mutant",
    [
        (AngularStateEKF, angular_ekf, "_angular_state_predict", angular_predict_with_the_distance_sign_flipped),
        (PoseEKF, pose_filter, "_pose_compose", pose_compose_with_the_heading_sign_flipped),
    ],
)
def test_a_process_jacobian_sign_error_fails_the_dead_reckoning_nees(
    cls, module, name, mutant, monkeypatch, dead_reckoning_nees
):
    """The mutant's program (the Python printing, its kernel patched) fails the NEES test on
    the first 300 of the runs that the filter passes (and passes on those 300): at 300 runs
    its acceptance interval is wider than at 2000, so the full test fails it too."""
    assert nees_test(dead_reckoning_nees[cls][:DR_MUTANT_RUNS])[0]
    monkeypatch.setattr(module, name, mutant)
    wrong = _dead_reckoning_nees(cls, DR_MUTANT_RUNS, backend="python")
    consistent, _, high = nees_test(wrong)
    assert not consistent and wrong.mean() > high, (wrong.mean(), high)


def test_the_false_alarm_rate_is_the_stated_one():
    assert nees_power(DR_RUNS, 1.0) == pytest.approx(NEES_FALSE_ALARM, rel=1e-6)
