"""Long filter runs (issue 6): 10^6 predict/update steps of the C filter (double and float,
tests/fuzz/long_run.c) and 2*10^4 of each Python filter, with realistic noise, outliers,
long gaps without detections and bad input injected along the way; and the simulator's
refusal of time that goes backwards.

These are stability tests, not consistency tests. Checked: the covariance stays finite,
symmetric and positive definite (Cholesky and eigenvalues) at every step, the gate
rejects every outlier, bad input gets its documented error and leaves the filter
unchanged, and the time-averaged NEES of the one long run stays in a wide band around 3.
That band only guards against divergence or a gross miscalibration: the NEES of one run
is strongly correlated in time (through gaps of 10^4 steps), so its mean has no χ² law
to set a tight band from. The consistency test, with its power against a 10 %
miscalibration, is tests/test_filters.py. ANGLESTATE_LONG_RUN_STEPS (default 10^6) and ANGLESTATE_PYTHON_RUN_STEPS
(default 2*10^4) set the lengths.
"""

import dataclasses
import math
import os

import numpy as np
import pytest
from fuzz import build as fb
from fuzz import hostile_cases as hc

from anglestate.experiment import simulator
from anglestate.experiment.scenario import default_scenario
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.filters import AngularStateEKF, PoseEKF
from anglestate.runtime.triangulation import bearings_from_pose, wrap_angle

C_STEPS = int(os.environ.get("ANGLESTATE_LONG_RUN_STEPS", "1000000"))
PYTHON_STEPS = int(os.environ.get("ANGLESTATE_PYTHON_RUN_STEPS", "20000"))
LANDMARKS = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])


def _parse(stdout):
    return {key: float(value) for key, value in (line.split() for line in stdout.splitlines() if line.strip())}


def _check_summary(summary, steps):
    assert summary["steps"] == steps
    assert summary["outliers"] > 0 and summary["outliers_rejected"] == summary["outliers"], summary
    # a consistent gate at 0.999 rejects ~0.1 % of good detections
    assert summary["inliers_rejected"] <= 0.005 * (summary["detections"] - summary["outliers"]), summary
    assert 2.5 <= summary["nees_mean"] <= 3.6, summary  # divergence guard (module doc), not consistency
    assert summary["nees_above_999"] < 0.01, summary
    assert summary["position_error_max"] < 0.2 and summary["position_rmse"] < 0.02, summary
    assert summary["min_eigenvalue"] > 0 and summary["min_pose_eigenvalue"] > 0, summary
    assert summary["max_eigenvalue"] < 1e-1, summary  # bounded through the longest gap
    assert summary["gap_steps"] > 0.15 * steps and summary["longest_silence_steps"] >= min(10000, steps // 4)
    assert summary["bad_inputs_refused"] >= 12 * (steps // 10007)


@pytest.mark.parametrize("precision", ["double", "float"])
def test_c_filter_long_run_stability(precision, tmp_path):
    from cbuild import run_compiler

    binary = tmp_path / f"long_run_{precision}"
    run_compiler(
        [
            *fb.WARNINGS,
            "-Werror",
            "-O2",
            *(["-DANGLESTATE_USE_FLOAT"] if precision == "float" else []),
            f"-I{fb.GENERATED_C}",
            fb.FUZZ / "long_run.c",
            *fb.sources(),
            "-o",
            binary,
            "-lm",
        ]
    )
    result = fb.run([binary, C_STEPS, 20260612], timeout=600)
    fb.require_clean(result, f"long run ({precision})")
    summary = _parse(result.stdout)
    print(f"\nC {precision} filter, {C_STEPS} steps: {summary}")
    _check_summary(summary, C_STEPS)


@pytest.mark.parametrize("name", ["gcc", "clang"])
def test_c_filter_stability_under_sanitizers(name, tmp_path):
    """The same run, 3*10^4 steps (through one 100 s gap), under ASan, UBSan and
    float-cast-overflow, with gcc and with clang (a skip without clang, a failure under
    ANGLESTATE_REQUIRE_CC=1)."""
    path = fb.require(name)
    binary = fb.build(path, [fb.FUZZ / "long_run.c"], tmp_path / f"long_run_{name}")
    result = fb.run([binary, 30000, 3], timeout=300)
    fb.require_clean(result, f"sanitized long run ({name})")
    _check_summary(_parse(result.stdout), 30000)


# ---- the Python filters ---------------------------------------------------------------------

TWIST = (0.5, 0.0, 0.4)
DT = 0.01
Q = np.diag([2e-4**2] * 3)
SIGMA = 1e-3
GATE_PROBABILITY = 0.999
GATE = float(chi2_quantile(GATE_PROBABILITY, 1))


def _true_pose(step):
    a = TWIST[2] * DT * step
    return np.array([1.25 * math.cos(a), 1.25 * math.sin(a), float(wrap_angle(a + math.pi / 2))])


def _snapshot(ekf):
    return (
        (ekf.bearings if isinstance(ekf, AngularStateEKF) else ekf.pose).tobytes(),
        (ekf.bearing_covariance if isinstance(ekf, AngularStateEKF) else ekf.pose_covariance).tobytes(),
        ekf.last_nis,
    )


BAD_CALLS = [
    (lambda ekf: ekf.update(3, 0.1), "landmark index 3 is out of range"),
    (lambda ekf: ekf.update(-1, 0.1), "landmark index -1 is out of range"),
    (lambda ekf: ekf.update(np.int64(10**6), 0.1), "out of range"),
    (lambda ekf: ekf.update(1.0, 0.1), "landmark must be an integer index"),
    (lambda ekf: ekf.update(0, math.nan), "bearing must be finite"),
    (lambda ekf: ekf.update(1, -math.inf), "bearing must be finite"),
    (lambda ekf: ekf.update(2, 1e300), "bearing must be at most"),
    (lambda ekf: ekf.predict([0.005, math.nan, 0.004], Q), "delta must be finite"),
    (lambda ekf: ekf.predict([0.005, 0.0, math.inf], Q), "delta must be finite"),
    (
        lambda ekf: ekf.predict([0.005, 0.0, 0.004], np.diag([4e-8, -4e-8, 4e-8])),
        "must be symmetric and positive semidefinite",
    ),
    (lambda ekf: ekf.predict([0.005, 0.0, 0.004], Q + np.eye(3, k=1) * 1e-8), "must be symmetric"),
    (
        lambda ekf: ekf.predict([0.005, 0.0, 0.004], np.array([[1, 2, 0], [2, 1, 0], [0, 0, 1]]) * 4e-8),
        "must be symmetric and positive semidefinite",
    ),
    (lambda ekf: ekf.predict([0.005, 0.0, 0.004], np.full((3, 3), math.nan)), "must be finite"),
]


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_python_filter_long_run_stability(cls):
    """The C run's scheme in Python, PYTHON_STEPS steps: circle at 0.5 m/s, odometry noise
    2e-4, a detection every 4 ticks (sigma 1e-3), every 97th an outlier, detections off
    for 10 s of every 50 s, bad input every 1001 steps."""
    rng = np.random.default_rng(20260613)
    steps = PYTHON_STEPS
    c = TWIST[2] * DT
    true_delta = np.array([TWIST[0] * DT * math.sin(c) / c, TWIST[0] * DT * (1 - math.cos(c)) / c, c])
    p0 = np.diag([4e-4, 4e-4, 1e-4])
    ekf = cls(
        LANDMARKS, _true_pose(0) + rng.normal(0, np.sqrt(np.diag(p0))), p0, SIGMA, gate_probability=GATE_PROBABILITY
    )
    covariances = np.empty((steps, 3, 3))
    pose_covariances = np.empty((steps, 3, 3))
    errors = np.empty((steps, 3))
    detections = outliers = outliers_rejected = inliers_rejected = refused = 0
    noise = rng.normal(0, 2e-4, (steps, 3))
    for k in range(steps):
        ekf.predict(true_delta + noise[k], Q)
        truth = _true_pose(k + 1)
        gap = k % 5000 >= 4000
        if not gap and k % 4 == 3:
            landmark = detections % 3
            z = float(bearings_from_pose(truth, LANDMARKS)[landmark]) + rng.normal(0, SIGMA)
            outlier = detections % 97 == 48
            if outlier:
                z += rng.choice([-1, 1]) * rng.uniform(0.1, math.pi)
            accepted = ekf.update(landmark, z)
            assert (ekf.last_nis <= GATE) == accepted
            detections += 1
            if outlier:
                outliers += 1
                outliers_rejected += not accepted
            else:
                inliers_rejected += not accepted
        if k % 1001 == 1000:
            before = _snapshot(ekf)
            for call, message in BAD_CALLS:
                with pytest.raises(ValueError, match=message):
                    call(ekf)
                assert _snapshot(ekf) == before, message
                refused += 1
        covariances[k] = ekf.bearing_covariance if isinstance(ekf, AngularStateEKF) else ekf.pose_covariance
        pose, pose_covariances[k] = ekf.pose_and_covariance()
        errors[k] = hc.pose_error_wrapped(pose, truth)
    for name, matrices in (("covariance", covariances), ("pose covariance", pose_covariances)):
        assert np.isfinite(matrices).all(), name
        assert np.array_equal(matrices, np.swapaxes(matrices, 1, 2)), name
        eigenvalues = np.linalg.eigvalsh(matrices)
        assert (eigenvalues[:, 0] > 0).all(), (name, eigenvalues[:, 0].min())
        np.linalg.cholesky(matrices)  # raises unless every one is positive definite
    warm = slice(1000, None)
    nees = np.einsum("ni,ni->n", errors[warm], np.linalg.solve(pose_covariances[warm], errors[warm][..., None])[..., 0])
    print(
        f"\n{cls.__name__}, {steps} steps: {detections} detections, {outliers} outliers "
        f"({outliers_rejected} rejected), {inliers_rejected} good ones rejected, {refused} bad calls "
        f"refused, mean NEES {nees.mean():.3f}, eigenvalues of P in "
        f"[{np.linalg.eigvalsh(covariances)[:, 0].min():.3g}, {np.linalg.eigvalsh(covariances)[:, 2].max():.3g}]"
    )
    assert outliers > 0 and outliers_rejected == outliers
    assert inliers_rejected <= max(3, 0.005 * detections)
    assert refused == len(BAD_CALLS) * (steps // 1001)
    assert 2.3 <= nees.mean() <= 3.8  # divergence guard (module doc); consistency: tests/test_filters.py


# ---- time going backwards -------------------------------------------------------------------


@pytest.fixture(scope="module")
def run():
    return simulator.simulate_run(default_scenario(), 0, duration=3.0)


def _edited(run, **changes):
    fields = {f.name: getattr(run, f.name) for f in dataclasses.fields(run)}
    fields.update(changes)
    return simulator.SimulatedRun(**fields)


def test_a_simulated_run_is_valid(run):
    simulator.check_run(run)
    assert (np.diff(run.times) > 0).all() and (np.diff(run.detection_times) >= 0).all()


def test_tick_times_going_backwards_are_refused_with_the_offending_entry(run):
    times = run.times.copy()
    times[120] = times[119] - 1e-3
    with pytest.raises(ValueError, match=r"time goes backwards: times\[120\] = .* s is not after times\[119\]"):
        _edited(run, times=times)
    times = run.times.copy()
    times[7] = times[6]  # a repeated time is not progress either
    with pytest.raises(ValueError, match=r"times\[7\]"):
        _edited(run, times=times)
    times = run.times.copy()
    times[3] = math.nan
    with pytest.raises(ValueError, match=r"times\[3\] = nan is not a finite time"):
        _edited(run, times=times)


def test_detection_times_going_backwards_are_refused_with_the_offending_entry(run):
    detection_times = run.detection_times.copy()
    detection_times[[10, 11]] = detection_times[[11, 10]]
    with pytest.raises(
        ValueError,
        match=r"time goes backwards: detection_times\[11\] = .* is before "
        r"detection_times\[10\]",
    ):
        _edited(run, detection_times=detection_times)
    detection_times = run.detection_times.copy()
    detection_times[5] = run.times[run.detection_ticks[5] + 1] + 0.05  # after its tick
    detection_times[5:] = np.maximum.accumulate(detection_times[5:])
    with pytest.raises(ValueError, match=r"detection_times\[5\] = .* s is not inside its tick"):
        _edited(run, detection_times=detection_times)
    ticks = run.detection_ticks.copy()
    ticks[2] = len(run.deltas) + 3
    with pytest.raises(ValueError, match=r"detection_ticks\[2\] = .* is not a tick index"):
        _edited(run, detection_ticks=ticks)
    with pytest.raises(ValueError, match="detection_bearings must have one entry per detection"):
        _edited(run, detection_bearings=run.detection_bearings[:-1])
    with pytest.raises(ValueError, match="deltas must have one row per tick"):
        _edited(run, deltas=run.deltas[:-2])


@pytest.mark.parametrize(
    "duration, message",
    [
        (-5.0, "duration must be a positive finite number of seconds, got -5.0"),
        (0.0, "duration must be a positive finite number of seconds, got 0.0"),
        (math.nan, "duration must be a positive finite number of seconds, got nan"),
        (math.inf, "duration must be a positive finite number of seconds, got inf"),
        ("10", "duration must be a positive finite number of seconds, got '10'"),
        (1e6, r"duration: 1e\+06 s at 100 Hz is 1e\+08 odometry ticks, more than the 1e\+07"),
    ],
)
def test_simulator_refuses_a_bad_duration_before_any_work(duration, message):
    with pytest.raises(ValueError, match=message):
        simulator.simulate_run(default_scenario(), 0, duration=duration)


@pytest.mark.parametrize("index", [-1, 1.5, True, "0"])
def test_simulator_refuses_a_bad_run_index(index):
    with pytest.raises(ValueError, match="run_index must be a non-negative integer"):
        simulator.simulate_run(default_scenario(), index, duration=1.0)


def test_there_is_no_log_reader():
    """The issue asks that any log reader refuse time going backwards: there is none (the
    runtime reads scenario TOML files only; their one time, duration, is checked above and
    in tests/test_hostile_python.py). If one is added, this test reminds its author."""
    import pkgutil

    import anglestate.runtime as runtime

    modules = {m.name for m in pkgutil.iter_modules(runtime.__path__)}
    assert not {name for name in modules if "log" in name or "replay" in name or "record" in name}, modules
