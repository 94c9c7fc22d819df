"""The C angular-state EKF at its C API (generated/c/anglestate_angular_ekf.c, the C printing
of derive/programs/angular_ekf.py) against the Python AngularStateEKF: strict builds
(double and float), the double build equal to the bit at every step of a seeded 1000-step
run with a gate and injected outliers (both print one program), the float build within a
loose tolerance, and the documented status codes, each leaving the filter's bytes
unchanged."""

import ctypes

import numpy as np
import pytest
from cbuild import build_shared, generated_sources
from filter_runs import LANDMARKS, START, make_run
from fuzz.cwrap import MAX_LANDMARKS, CFilter

from anglestate.generated.py.status import (  # noqa: E402
    ERR_ARGUMENT,
    ERR_COINCIDENT,
    ERR_COVARIANCE,
    ERR_INDEX,
    ERR_NONFINITE,
    ERR_ON_LANDMARK,
    ERR_SINGULAR,
    OK,
)
from anglestate.runtime import bearings_from_pose, wrap_angle
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.filters import AngularStateEKF, SingularGeometryError
from anglestate.runtime.triangulation import DEFAULT_EPSILON, layout_scale, reliability

GATE_PROBABILITY = 0.999
GATE = float(chi2_quantile(GATE_PROBABILITY, 1))
STEPS = 1000
OUTLIER = 0.2  # rad, added to every 9th detection: 200 sigma, always gated out
FLOAT_EPSILON = 1e-4  # ANGLESTATE_SINGULAR_EPSILON of the float build


@pytest.fixture(scope="module")
def libraries(tmp_path_factory):
    directory = tmp_path_factory.mktemp("c_filter")
    sources = generated_sources()
    return {
        "double": CFilter(build_shared(sources, directory, name="ekf_double"), ctypes.c_double),
        "float": CFilter(
            build_shared(sources, directory, defines=["ANGLESTATE_USE_FLOAT"], name="ekf_float"),
            ctypes.c_float,
        ),
    }


def _fresh(libraries, kind):
    existing = libraries[kind]
    return CFilter(existing.lib, existing.real)


def _gated_run(seed=7):
    """The 1000-step run with every 9th detection an outlier and every 7th one given
    unwrapped (z +- 2 pi: the same bearing, to be accepted as such)."""
    run = make_run(np.random.default_rng(seed), steps=STEPS)
    outliers = set()
    for count, step in enumerate(sorted(run.detections)):
        landmark, bearing = run.detections[step]
        if count % 9 == 4:
            bearing += OUTLIER if count % 2 else -OUTLIER
            outliers.add(step)
        elif count % 7 == 3:
            bearing += 2 * np.pi if count % 2 else -2 * np.pi
        run.detections[step] = (landmark, bearing)
    return run, outliers


def _angle_difference(a, b):
    return np.abs(wrap_angle(np.asarray(a) - np.asarray(b)))


def _pose_difference(a, b):
    difference = np.abs(np.asarray(a) - np.asarray(b))
    difference[2] = _angle_difference(a[2], b[2])
    return difference


def _relative(a, b):
    """max |a - b| over max |b|: covariance entries span m^2 to rad^2 and are far below 1."""
    return float(np.abs(a - b).max() / np.abs(b).max())


def _track_worst(worst, c_filter, python, pose, covariance):
    """Raise worst[...] to the C-vs-Python differences of this step (pose, bearings, pose
    covariance and bearing covariance, the covariances relative); return Python's pose and
    pose covariance."""
    py_pose, py_covariance = python.pose_and_covariance()
    worst["pose"] = max(worst["pose"], _pose_difference(pose, py_pose).max())
    worst["bearings"] = max(worst["bearings"], _angle_difference(c_filter.bearings, python.bearings).max())
    worst["pose_covariance"] = max(worst["pose_covariance"], _relative(covariance, py_covariance))
    worst["covariance"] = max(worst["covariance"], _relative(c_filter.covariance, python.bearing_covariance))
    return py_pose, py_covariance


def _drive(c_filter, run, epsilon):
    """Run the C filter and the Python filter side by side; yield per step (step, python,
    (c pose status, pose, covariance), decision pair or None, python nis)."""
    python = AngularStateEKF(
        LANDMARKS,
        run.initial_pose,
        run.initial_covariance,
        run.bearing_sigma,
        gate_probability=GATE_PROBABILITY,
        backend="python",
    )
    assert c_filter.init(LANDMARKS, run.initial_pose, run.initial_covariance, run.bearing_sigma, GATE, epsilon) == OK
    yield -1, python, c_filter.pose(), None, None
    for step, delta in enumerate(run.deltas):
        python.predict(delta, run.delta_covariance)
        assert c_filter.predict(delta, run.delta_covariance) == OK, step
        decision, nis = None, None
        if step in run.detections:
            landmark, bearing = run.detections[step]
            accepted = python.update(landmark, bearing)
            status, c_accepted = c_filter.update(landmark, bearing)
            assert status == OK, step
            decision, nis = (accepted, bool(c_accepted)), python.last_nis
        yield step, python, c_filter.pose(), decision, nis


def test_double_build_agrees_with_python_at_every_step(libraries):
    run, outliers = _gated_run()
    c_filter = _fresh(libraries, "double")
    decisions, wraps, previous = [], 0, None
    for step, python, (status, pose, covariance), decision, _ in _drive(c_filter, run, DEFAULT_EPSILON):
        assert status == OK, step
        if previous is not None:
            wraps += int((np.abs(python.bearings - previous) > np.pi).sum())
        previous = python.bearings
        py_pose, py_covariance = python.pose_and_covariance()
        assert pose.tobytes() == py_pose.tobytes() and covariance.tobytes() == py_covariance.tobytes(), step
        assert c_filter.bearings.tobytes() == python.bearings.tobytes(), step
        assert c_filter.covariance.tobytes() == python.bearing_covariance.tobytes(), step
        if decision is not None:
            assert decision[0] == decision[1], (step, decision)
            decisions.append((step, decision[0]))
    rejected = {step for step, accepted in decisions if not accepted}
    assert outliers <= rejected  # every injected outlier gated out, by both
    assert len(decisions) - len(rejected) > 200  # and the run is mostly accepted updates
    # A state bearing crosses the +-pi wrap during the run, so the wrapping is exercised.
    assert wraps >= 1


def test_float_build_tracks_python_within_float_tolerance(libraries):
    """Float has 24 bits (ulp 2.4e-7 at a bearing of 3 rad). Each predict rounds the
    bearings by about that, the error random-walks between detections and the updates pull
    it back, so it stays bounded: seen, bearings ~2e-6 rad and poses ~1e-5 m (through
    d pose / d bearings of a few m/rad), under 1 % of the filter's own standard deviation
    (~1.7 mm); covariances ~6e-6 relative. Bounds, 10x above and still under 10 % of that
    sigma: pose 1e-4 m / rad, bearings 1e-4 rad, covariances 1e-3 relative. The gate
    decides alike wherever the NIS is not within 1 % of the threshold (every update of this
    seeded run, whose closest NIS is 8 % away; asserted)."""
    run, outliers = _gated_run()
    c_filter = _fresh(libraries, "float")
    worst = dict(pose=0.0, bearings=0.0, pose_covariance=0.0, covariance=0.0)
    for step, python, (status, pose, covariance), decision, nis in _drive(c_filter, run, FLOAT_EPSILON):
        assert status == OK, step
        _track_worst(worst, c_filter, python, pose, covariance)
        if decision is not None:
            assert abs(nis / GATE - 1.0) > 0.01, (step, nis)  # no borderline update in this run
            assert decision[0] == decision[1], (step, decision, nis)
    print(f"\nfloat build vs Python (double), worst over {STEPS} steps: {worst}")
    assert worst["pose"] < 1e-4 and worst["bearings"] < 1e-4, worst
    assert worst["pose_covariance"] < 1e-3 and worst["covariance"] < 1e-3, worst


# ---- status codes ---------------------------------------------------------------------

SIGMA = 1e-3
P0 = np.diag([0.02**2, 0.02**2, 0.01**2])
Q = np.diag([2e-4**2, 2e-4**2, 2e-4**2])
DELTA = np.array([0.005, 0.0, 0.004])


@pytest.fixture(params=["double", "float"])
def started(request, libraries):
    c_filter = _fresh(libraries, request.param)
    epsilon = DEFAULT_EPSILON if request.param == "double" else FLOAT_EPSILON
    assert c_filter.init(LANDMARKS, START, P0, SIGMA, GATE, epsilon) == OK
    assert c_filter.predict(DELTA, Q) == OK
    return c_filter


def _unchanged(c_filter, call, expected):
    before = c_filter.raw()
    result = call()
    status = result[0] if isinstance(result, tuple) else result
    assert status == expected
    assert c_filter.raw() == before
    return result


def test_update_errors_leave_the_state_unchanged(started):
    bearing = float(bearings_from_pose(START, LANDMARKS)[0])
    for landmark in (-1, 3, 1000):
        assert _unchanged(started, lambda: started.update(landmark, bearing), ERR_INDEX) == (ERR_INDEX, 0)
    for bad in (np.nan, np.inf, -np.inf):
        assert _unchanged(started, lambda: started.update(0, bad), ERR_NONFINITE) == (ERR_NONFINITE, 0)
    # An outlier is not an error: OK, rejected, the state unchanged (its NIS is kept as last_nis).
    state = started.bearings.tobytes(), started.covariance.tobytes(), started.pose()[1].tobytes()
    assert started.update(0, bearing + 0.5) == (OK, 0)
    assert (started.bearings.tobytes(), started.covariance.tobytes(), started.pose()[1].tobytes()) == state
    before = started.raw()
    assert started.update(0, bearing) == (OK, 1)
    assert started.raw() != before


def test_predict_errors_leave_the_state_unchanged(started):
    for bad in (np.nan, np.inf):
        delta = DELTA.copy()
        delta[1] = bad
        _unchanged(started, lambda: started.predict(delta, Q), ERR_NONFINITE)
        covariance = Q.copy()
        covariance[2, 2] = bad
        _unchanged(started, lambda: started.predict(DELTA, covariance), ERR_NONFINITE)
    not_psd = np.diag([4e-8, -4e-8, 4e-8])
    _unchanged(started, lambda: started.predict(DELTA, not_psd), ERR_COVARIANCE)
    # Symmetric, positive diagonal, but indefinite (eigenvalues 3e-8 and -1e-8).
    indefinite = np.array([[1e-8, 2e-8, 0.0], [2e-8, 1e-8, 0.0], [0.0, 0.0, 1e-8]])
    _unchanged(started, lambda: started.predict(DELTA, indefinite), ERR_COVARIANCE)
    asymmetric = Q.copy()
    asymmetric[0, 1] = 1e-9
    _unchanged(started, lambda: started.predict(DELTA, asymmetric), ERR_COVARIANCE)
    # A zero and a rank-one covariance are positive semidefinite: accepted.
    assert started.predict(DELTA, np.zeros((3, 3))) == OK
    g = np.array([1e-4, 2e-4, -1e-4])
    assert started.predict(DELTA, np.outer(g, g)) == OK


def _circle_point(angle):
    """A point of the circle through the three landmarks (where |D| = 0)."""
    (ax, ay), (bx, by), (cx, cy) = LANDMARKS
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / d
    uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / d
    radius = np.hypot(ax - ux, ay - uy)
    return np.array([ux + radius * np.cos(angle), uy + radius * np.sin(angle)])


def test_init_errors(libraries):
    for kind in ("double", "float"):
        c_filter = _fresh(libraries, kind)
        epsilon = DEFAULT_EPSILON if kind == "double" else FLOAT_EPSILON
        assert c_filter.init(LANDMARKS, START, P0, SIGMA, GATE, epsilon) == OK
        good = c_filter.raw()

        def refused(
            expected,
            landmarks=LANDMARKS,
            pose=START,
            covariance=P0,
            sigma=SIGMA,
            gate=GATE,
            eps=epsilon,
            count=None,
            mount=None,
        ):
            status = c_filter.init(landmarks, pose, covariance, sigma, gate, eps, count, mount)
            assert status == expected, (kind, status, expected)
            assert c_filter.raw() == good, kind

        # count 3 .. ANGLESTATE_MAX_LANDMARKS (32): 33 distinct landmarks are refused.
        beyond = np.column_stack([np.arange(MAX_LANDMARKS + 1.0), np.arange(MAX_LANDMARKS + 1.0) ** 2])
        refused(ERR_ARGUMENT, landmarks=beyond)  # count 33
        refused(ERR_ARGUMENT, landmarks=LANDMARKS[:2])  # count 2
        refused(ERR_ARGUMENT, count=0)
        refused(ERR_ARGUMENT, count=-1)
        refused(ERR_NONFINITE, pose=START, covariance=P0, mount=[0.1, np.nan, 0.0])
        refused(ERR_ARGUMENT, mount=[0.1, 0.0, 1e17])  # a mount yaw beyond ANGLESTATE_MAX_ANGLE
        four = np.vstack([LANDMARKS, LANDMARKS[1] + 1e-12])
        refused(ERR_COINCIDENT, landmarks=four)  # landmark 4 coincides with landmark 2
        refused(ERR_ARGUMENT, sigma=0.0)
        refused(ERR_ARGUMENT, sigma=-1e-3)
        refused(ERR_ARGUMENT, eps=0.0)
        refused(ERR_NONFINITE, sigma=np.nan)
        refused(ERR_NONFINITE, gate=np.nan)
        refused(ERR_NONFINITE, pose=[np.nan, 0.0, 0.0])
        refused(ERR_NONFINITE, landmarks=np.where(LANDMARKS == 4.0, np.inf, LANDMARKS))
        refused(ERR_NONFINITE, covariance=np.where(P0 == P0.max(), np.nan, P0))
        refused(ERR_COVARIANCE, covariance=np.diag([4e-4, 4e-4, -1e-4]))
        asymmetric = P0.copy()
        asymmetric[1, 0] = 1e-5
        refused(ERR_COVARIANCE, covariance=asymmetric)
        coincident = LANDMARKS.copy()
        coincident[2] = coincident[1]
        refused(ERR_COINCIDENT, landmarks=coincident)
        # A start on the circle through the landmarks: Python refuses it too.
        on_circle = np.array([*_circle_point(0.3), 0.2])
        with pytest.raises(SingularGeometryError):
            AngularStateEKF(LANDMARKS, on_circle, P0, SIGMA)
        refused(ERR_SINGULAR, pose=on_circle)
        refused(ERR_ON_LANDMARK, pose=[*LANDMARKS[0], 0.0])  # on a landmark


def test_a_step_onto_the_circle_goes_to_pose_mode_in_both(libraries):
    """Move the robot onto the circle through the landmarks: C and Python both take that
    step in pose mode (the bearings there cannot be triangulated), keep predicting, keep a
    finite pose and agree."""
    c_filter = _fresh(libraries, "double")
    python = AngularStateEKF(LANDMARKS, START, P0, SIGMA, gate_probability=GATE_PROBABILITY, backend="python")
    assert c_filter.init(LANDMARKS, START, P0, SIGMA, GATE, DEFAULT_EPSILON) == OK
    target = _circle_point(0.0)
    heading = START[2]
    world = target - START[:2]
    delta = np.array(
        [
            np.cos(heading) * world[0] + np.sin(heading) * world[1],
            -np.sin(heading) * world[0] + np.cos(heading) * world[1],
            0.1,
        ]
    )
    python.predict(delta, Q)
    assert c_filter.predict(delta, Q) == OK
    assert python.mode == c_filter.mode == "pose"
    for _ in range(3):
        python.predict(DELTA, Q)
        assert c_filter.predict(DELTA, Q) == OK
    status, pose, covariance = c_filter.pose()
    expected, expected_covariance = python.pose_and_covariance()
    assert status == OK and pose.tobytes() == expected.tobytes()
    assert covariance.tobytes() == expected_covariance.tobytes()
    assert c_filter.bearings.tobytes() == python.bearings.tobytes()
    bearing = float(python.bearings[1]) + 1e-3
    assert c_filter.update(1, bearing) == (OK, int(python.update(1, bearing)))
    assert c_filter.pose()[1].tobytes() == python.pose.tobytes()


@pytest.mark.parametrize("size", [1e-3, 1e6])
def test_singular_threshold_is_relative_to_the_layout(libraries, size):
    """C and Python refuse a start with |D| <= epsilon·ℓ² alike, whatever the layout's
    size: the same geometry scaled by 1e-3 or 1e6 passes or fails at the same epsilon."""
    landmarks = size * LANDMARKS
    centre = _circle_point(0.0) + _circle_point(np.pi)  # twice the centre
    near = 0.5 * centre + 1.01 * (_circle_point(0.4) - 0.5 * centre)  # 1 % outside the circle
    start = np.array([*(size * near), 0.2])
    p0 = np.diag([size, size, 1.0]) @ P0 @ np.diag([size, size, 1.0])
    relative = 1.0 / (reliability(bearings_from_pose(start, landmarks), landmarks) * layout_scale(landmarks))
    assert 1e-4 < relative < 1e-1
    c_filter = _fresh(libraries, "double")
    assert c_filter.init(landmarks, start, p0, SIGMA, GATE, 0.5 * relative) == OK
    AngularStateEKF(landmarks, start, p0, SIGMA, epsilon=0.5 * relative)
    assert c_filter.init(landmarks, start, p0, SIGMA, GATE, 2.0 * relative) == ERR_SINGULAR
    with pytest.raises(SingularGeometryError):
        AngularStateEKF(landmarks, start, p0, SIGMA, epsilon=2.0 * relative)
