"""The C angular-state EKF over n landmarks with the sensor mount, at its C API, built with
the strict flags (runtime/cbuild.py's, -ffp-contract=off among them), against the Python
AngularStateEKF: 1000 steps of predict + update for n = 3, 8 and 32 with a non-zero mount,
seeded random layouts and trajectories that switch the basis (n = 8 and 32), a run across
the circle (pose mode entered and left), the zero mount, the mount's refusals, the capacity
macro and the float build.

Both print one program (derive/programs/angular_ekf.py) on kernels whose scalar Python is
the C's to the bit: the double build equals Python at every step, bearings, covariances,
pose, basis, mode, accepted flags and switch counts, byte for byte (this run's seeds were
once chosen for agreement within 1e-12; any seed agrees now: tests/test_filter_backends.py
runs 50)."""

import ctypes

import numpy as np
import pytest
from cbuild import STRICT_FLAGS, build_shared, generated_sources
from fuzz.cwrap import MAX_LANDMARKS, CFilter

from anglestate.generated.py.status import ERR_ARGUMENT, ERR_INDEX, ERR_NONFINITE, ERR_OVERFLOW, OK  # noqa: E402
from anglestate.runtime import wrap_angle
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.filters import AngularStateEKF
from anglestate.runtime.triangulation import DEFAULT_EPSILON

MOUNT = np.array([0.2, 0.05, 0.1])
GATE_PROBABILITY = 0.999
GATE = float(chi2_quantile(GATE_PROBABILITY, 1))
STEPS = 1000
DT = 0.02
SIGMA = 1e-3
ODOMETRY_SIGMA = np.array([2e-4, 2e-4, 2e-4])
P0 = np.diag([0.02**2, 0.02**2, 0.01**2])


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    directory = tmp_path_factory.mktemp("c_filter_n")
    return build_shared(
        generated_sources(),
        directory,
        flags=[*STRICT_FLAGS, "-ffp-contract=off"],
        name="ekf_n_double",
    )


def _compose(pose, delta):
    """pose ⊕ delta (numpy, written here: the truth does not use the generated kernels)."""
    x, y, psi = pose
    c, s = np.cos(psi), np.sin(psi)
    return np.array([x + c * delta[0] - s * delta[1], y + s * delta[0] + c * delta[1], psi + delta[2]])


def _true_bearing(pose, mount, landmark):
    sensor = _compose(pose, mount)
    return float(wrap_angle(np.arctan2(landmark[1] - sensor[1], landmark[0] - sensor[0]) - sensor[2]))


def _layout(rng, n, radius):
    """n landmarks uniform in [-6, 6]², none within 0.6 m of the path's circle (radius)
    nor within 0.5 m of another."""
    points = []
    while len(points) < n:
        p = rng.uniform(-6.0, 6.0, 2)
        if abs(np.hypot(*p) - radius) < 0.6 or any(np.hypot(*(p - q)) < 0.5 for q in points):
            continue
        points.append(p)
    return np.array(points)


def _run(seed, n, steps=STEPS, mount=MOUNT, landmarks=None, twist=None, start=None):
    """A seeded run: (landmarks, start pose, deltas, detections (landmark, bearing) one per
    step, every 17th an outlier of 0.3 rad). The robot drives a wobbling circle of radius
    2.5 m about the origin at 0.5 m/s unless a twist (per step, (steps, 3)) is given."""
    rng = np.random.default_rng(seed)
    radius = 2.5
    if landmarks is None:
        landmarks = _layout(rng, n, radius)
    if twist is None:
        omega = 0.5 / radius + 0.15 * np.sin(np.arange(steps) * DT * 0.7)
        twist = np.column_stack([np.full(steps, 0.5), np.zeros(steps), omega])
    truth = np.array([radius, 0.0, np.pi / 2]) if start is None else np.asarray(start, dtype=float)
    initial = truth + rng.normal(0.0, np.sqrt(np.diag(P0)))
    deltas, detections = [], []
    for k in range(steps):
        true_delta = twist[k] * DT
        truth = _compose(truth, true_delta)
        deltas.append(true_delta + rng.normal(0.0, ODOMETRY_SIGMA))
        j = int(rng.integers(0, len(landmarks)))
        bearing = _true_bearing(truth, mount, landmarks[j]) + rng.normal(0.0, SIGMA)
        if k % 17 == 16:
            bearing += 0.3
        detections.append((j, bearing))
    return landmarks, initial, np.array(deltas), detections


def _differences(c_filter, python):
    """The state of both, as bytes: pose, its covariance, bearings, their covariance."""
    status, pose, covariance = c_filter.pose()
    assert status == OK
    py_pose, py_covariance = python.pose_and_covariance()
    return (
        (pose.tobytes(), covariance.tobytes(), c_filter.bearings.tobytes(), c_filter.covariance.tobytes()),
        (py_pose.tobytes(), py_covariance.tobytes(), python.bearings.tobytes(), python.bearing_covariance.tobytes()),
    )


def _compare(library, landmarks, initial, deltas, detections, mount=MOUNT, margins=None):
    """Run C and Python side by side; assert agreement at every step; return (worst
    differences, switches, modes seen, accepted count, rejected count)."""
    c_filter = CFilter(library, ctypes.c_double)
    options = {} if margins is None else {"circle_margin": margins}
    python = AngularStateEKF(
        landmarks,
        initial,
        P0,
        SIGMA,
        mount=mount,
        gate_probability=GATE_PROBABILITY,
        backend="python",
        epsilon=DEFAULT_EPSILON,
        **options,
    )
    assert c_filter.init(landmarks, initial, P0, SIGMA, GATE, DEFAULT_EPSILON, mount=mount) == OK
    if margins is not None:
        assert c_filter.set_circle_margin(*margins) == OK
    modes, counts = set(), {True: 0, False: 0}

    def check(step):
        c_state, python_state = _differences(c_filter, python)
        assert c_state == python_state, step
        assert c_filter.basis == python.basis, step
        assert c_filter.mode == python.mode, step
        assert c_filter.switches == python.switches, step
        modes.add(python.mode)

    check(-1)
    sigma = np.diag(ODOMETRY_SIGMA**2)
    for step, (delta, (landmark, bearing)) in enumerate(zip(deltas, detections)):
        python.predict(delta, sigma)
        assert c_filter.predict(delta, sigma) == OK, step
        check(step)
        accepted = python.update(landmark, bearing)
        status, c_accepted = c_filter.update(landmark, bearing)
        assert status == OK, step
        assert bool(c_accepted) == accepted, step
        counts[accepted] += 1
        check(step)
    return python.switches, modes, counts


@pytest.mark.parametrize(("n", "seed"), [(3, 1), (8, 30), (32, 55)])
def test_c_matches_python_over_n_landmarks_with_a_mount(library, n, seed):
    landmarks, initial, deltas, detections = _run(seed, n)
    switches, modes, counts = _compare(library, landmarks, initial, deltas, detections)
    print(f"\nn = {n}: {switches} basis switches, modes {modes}, {counts}")
    assert counts[False] >= STEPS // 17  # the outliers gated out, by both
    assert counts[True] > 0.9 * STEPS
    if n > 3:
        assert switches > 0  # the layout and the path make the basis switch (in both: compared every step)


def test_the_zero_mount_and_null_agree(library):
    """mount (0, 0, 0) and NULL are the same filter, byte for byte, and match Python's
    default (zero) mount."""
    landmarks, initial, deltas, detections = _run(4, 8, steps=200, mount=np.zeros(3))
    c_filter = CFilter(library, ctypes.c_double)
    assert c_filter.init(landmarks, initial, P0, SIGMA, GATE, DEFAULT_EPSILON) == OK
    null = c_filter.raw()
    assert c_filter.init(landmarks, initial, P0, SIGMA, GATE, DEFAULT_EPSILON, mount=np.zeros(3)) == OK
    assert c_filter.raw() == null
    _compare(library, landmarks, initial, deltas, detections, mount=np.zeros(3))


def test_a_run_across_the_circle_enters_and_leaves_pose_mode(library):
    """Three landmarks, the sensor driven straight out across the circle through them and
    on: C and Python go to pose mode before the circle and back to the bearings beyond
    it, at the same steps."""
    landmarks = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
    steps = 1000
    twist = np.tile([0.5, 0.0, 0.0], (steps, 1))  # 10 m east from (0, -1)
    landmarks, initial, deltas, detections = _run(5, 3, steps=steps, landmarks=landmarks, twist=twist, start=[0, -1, 0])
    switches, modes, _ = _compare(library, landmarks, initial, deltas, detections)
    assert modes == {"bearings", "pose"}
    assert switches == 0


def test_init_refusals_of_the_mount_and_the_count(library):
    c_filter = CFilter(library, ctypes.c_double)
    landmarks, initial, *_ = _run(8, 8, steps=1)
    assert c_filter.init(landmarks, initial, P0, SIGMA, GATE, DEFAULT_EPSILON, mount=MOUNT) == OK
    good = c_filter.raw()
    for mount, expected in (
        ([np.nan, 0.0, 0.0], ERR_NONFINITE),
        ([0.0, np.inf, 0.0], ERR_NONFINITE),
        ([0.0, 0.0, 2e9], ERR_ARGUMENT),
        ([1e308, 1e308, 0.0], ERR_OVERFLOW),  # the start through the mount overflows
    ):
        assert c_filter.init(landmarks, initial, P0, SIGMA, GATE, DEFAULT_EPSILON, mount=mount) == expected, mount
        assert c_filter.raw() == good
    many = np.column_stack([np.arange(MAX_LANDMARKS + 1.0), np.arange(MAX_LANDMARKS + 1.0) ** 2 / 7.0])
    assert c_filter.init(many, initial, P0, SIGMA, GATE, DEFAULT_EPSILON) == ERR_ARGUMENT
    assert c_filter.init(many[:MAX_LANDMARKS], [0.5, 3.0, 0.1], P0, SIGMA, GATE, DEFAULT_EPSILON) == OK
    assert c_filter.update(MAX_LANDMARKS, 0.0) == (ERR_INDEX, 0)


def test_the_old_capacity_macro_still_sets_the_capacity(tmp_path):
    """-DANGLESTATE_EKF_MAX_LANDMARKS=4 (the old name) builds a filter for at most 4."""
    lib = build_shared(
        generated_sources(),
        tmp_path,
        defines=["ANGLESTATE_EKF_MAX_LANDMARKS=4"],
        name="ekf_max4",
    )
    c_filter = CFilter(lib, ctypes.c_double)
    default = CFilter(build_shared(generated_sources(), tmp_path, name="ekf_default"), ctypes.c_double)
    assert c_filter.size == default.size - 2 * (MAX_LANDMARKS - 4) * ctypes.sizeof(ctypes.c_double)
    landmarks = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0], [4.0, 3.0], [-4.0, 3.0]])
    assert c_filter.init(landmarks[:4], [0.5, 0.0, 0.2], P0, SIGMA, GATE, DEFAULT_EPSILON) == OK
    assert c_filter.init(landmarks, [0.5, 0.0, 0.2], P0, SIGMA, GATE, DEFAULT_EPSILON) == ERR_ARGUMENT


@pytest.fixture(scope="module")
def float_library(tmp_path_factory):
    return build_shared(
        generated_sources(),
        tmp_path_factory.mktemp("c_filter_n_float"),
        defines=["ANGLESTATE_USE_FLOAT"],
        name="ekf_n_float",
    )


@pytest.mark.parametrize(("n", "seed"), [(8, 30), (32, 55)])
def test_the_float_build_follows_python_over_n_landmarks(float_library, n, seed):
    """The float build (epsilon 1e-4) over the same runs: every status OK, the same gate
    decisions, bases and switches as Python, the pose within 1 mm (seen: 1.7e-5 m for 8
    landmarks, 2.1e-4 m for 32, whose coordinates reach 6 m: float's spacing there is 5e-7 m
    and the state's errors random-walk between detections)."""
    landmarks, initial, deltas, detections = _run(seed, n)
    c_filter = CFilter(float_library, ctypes.c_float)
    python = AngularStateEKF(
        landmarks, initial, P0, SIGMA, mount=MOUNT, gate_probability=GATE_PROBABILITY, backend="python"
    )
    assert c_filter.init(landmarks, initial, P0, SIGMA, GATE, 1e-4, mount=MOUNT) == OK
    sigma = np.diag(ODOMETRY_SIGMA**2)
    worst = 0.0
    for step, (delta, (landmark, bearing)) in enumerate(zip(deltas, detections)):
        python.predict(delta, sigma)
        assert c_filter.predict(delta, sigma) == OK, step
        accepted = python.update(landmark, bearing)
        assert c_filter.update(landmark, bearing) == (OK, int(accepted)), step
        assert c_filter.basis == python.basis, step
        _, pose, _ = c_filter.pose()
        expected = python.pose
        difference = np.abs(pose - expected)
        difference[2] = abs(float(wrap_angle(pose[2] - expected[2])))
        worst = max(worst, float(difference.max()))
    print(f"\nfloat, n = {n}: worst pose difference {worst:.2g}")
    assert worst < 1e-3
    assert c_filter.switches == python.switches > 0
