"""The generated C99 backend: strict compilation (double and float), agreement with an
independent ToTal implementation (bench/c/total_reference.c) and with the generated NumPy
code, the float build against the double build, and the documented status codes."""

import ctypes
import math
import shutil
import subprocess

import numpy as np
import pytest
from cbuild import BENCH_C, GENERATED_C, build_object, build_shared, generated_sources, missing

from anglestate import runtime
from anglestate.derive.domains import circumcircle
from anglestate.runtime.triangulation import bearings_from_pose, wrap_angle
from anglestate.verify.checks import PIERLOT_LANDMARKS, distance_to_singular_circle, pose_error, random_configurations

OK, ERR_NONFINITE, ERR_SINGULAR, ERR_ARGUMENT = 0, 1, 2, 3
N_CONFIGURATIONS = 1000


class Backend:
    """ctypes wrapper of one build of the generated C (real = c_double or c_float)."""

    def __init__(self, lib, real):
        self.lib, self.real = lib, real
        p, r = ctypes.POINTER(real), real
        signatures = {
            "anglestate_triangulate": [p, p, p],
            "anglestate_triangulate_eps": [p, p, r, p],
            "anglestate_triangulate_with_jacobian": [p, p, p, p],
            "anglestate_triangulate_with_jacobian_eps": [p, p, r, p, p],
            "anglestate_pose_covariance_eps": [p, p, p, r, p],
            "anglestate_pose_bias_eps": [p, p, p, r, p],
        }
        for name, argtypes in signatures.items():
            function = getattr(lib, name)
            function.argtypes, function.restype = argtypes, ctypes.c_int

    def array(self, values, n):
        values = np.asarray(values, dtype=float).ravel()
        assert values.size == n
        return (self.real * n)(*values)

    def call(self, name, *args, outputs):
        """Call ``name`` with arrays/scalars ``args``; return (status, *output arrays)."""
        out = [(self.real * n)() for n in outputs]
        status = getattr(self.lib, name)(*args, *out)
        return (status, *(np.array(o[:], dtype=float) for o in out))

    def triangulate(self, bearings, landmarks, epsilon=None):
        args = [self.array(bearings, 3), self.array(landmarks, 6)]
        if epsilon is None:
            return self.call("anglestate_triangulate", *args, outputs=[3])
        return self.call("anglestate_triangulate_eps", *args, epsilon, outputs=[3])

    def triangulate_with_jacobian(self, bearings, landmarks, epsilon=None):
        args = [self.array(bearings, 3), self.array(landmarks, 6)]
        if epsilon is None:
            status, pose, jac = self.call("anglestate_triangulate_with_jacobian", *args, outputs=[3, 9])
        else:
            status, pose, jac = self.call("anglestate_triangulate_with_jacobian_eps", *args, epsilon, outputs=[3, 9])
        return status, pose, jac.reshape(3, 3)

    def covariance(self, bearings, landmarks, sigma, epsilon=1e-9):
        status, cov = self.call(
            "anglestate_pose_covariance_eps",
            self.array(bearings, 3),
            self.array(landmarks, 6),
            self.array(sigma, 3),
            epsilon,
            outputs=[9],
        )
        return status, cov.reshape(3, 3)

    def bias(self, bearings, landmarks, sigma, epsilon=1e-9):
        return self.call(
            "anglestate_pose_bias_eps",
            self.array(bearings, 3),
            self.array(landmarks, 6),
            self.array(sigma, 3),
            epsilon,
            outputs=[3],
        )


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("c_backend")


@pytest.fixture(scope="module")
def cdouble(build_dir):
    return Backend(build_shared(generated_sources(), build_dir), ctypes.c_double)


@pytest.fixture(scope="module")
def cfloat(build_dir):
    lib = build_shared(generated_sources(), build_dir, defines=["ANGLESTATE_USE_FLOAT"])
    return Backend(lib, ctypes.c_float)


@pytest.fixture(scope="module")
def reference(build_dir):
    lib = build_shared([BENCH_C / "total_reference.c"], build_dir)
    p = ctypes.POINTER(ctypes.c_double)
    lib.total_reference.argtypes, lib.total_reference.restype = [p, p, p], ctypes.c_int

    def total_reference(bearings, landmarks):
        pose = (ctypes.c_double * 3)()
        status = lib.total_reference(
            (ctypes.c_double * 3)(*bearings), (ctypes.c_double * 6)(*np.ravel(landmarks)), pose
        )
        return status, np.array(pose[:])

    return total_reference


@pytest.fixture(scope="module")
def configurations():
    landmarks, poses = random_configurations(np.random.default_rng(20240611), N_CONFIGURATIONS, min_bearing_sine=0.05)
    return landmarks, poses, bearings_from_pose(poses, landmarks)


def scaled_error(value, expected):
    """max |value - expected| / max(1, |expected|), element-wise."""
    return float(np.max(np.abs(np.asarray(value) - expected) / np.maximum(1.0, np.abs(expected))))


# ---- compilation ------------------------------------------------------------------------


@pytest.mark.parametrize("defines", [(), ("ANGLESTATE_USE_FLOAT",)], ids=["double", "float"])
def test_generated_c_compiles_strictly(build_dir, defines):
    for source in generated_sources():
        build_object(source, build_dir / f"{source.stem}_{len(defines)}.o", defines=defines)
    build_shared(generated_sources(), build_dir, defines=defines, name=f"strict{len(defines)}")


def test_reference_compiles_strictly(build_dir):
    build_object(BENCH_C / "total_reference.c", build_dir / "total_reference.o")


DOUBLE_MATH = {"sin", "cos", "tan", "sincos", "atan2", "sqrt", "ceil", "fabs", "fmin", "fmax"}
FLOAT_MATH = {name + "f" for name in DOUBLE_MATH}


def undefined_symbols(obj):
    result = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True)
    return {line.split()[-1].split("@")[0] for line in result.stdout.splitlines() if line.strip()}


def test_float_build_calls_float_math(build_dir):
    if shutil.which("nm") is None:
        missing("nm is not installed")
    source = GENERATED_C / "anglestate_triangulation.c"
    double_syms = undefined_symbols(build_object(source, build_dir / "math_d.o"))
    float_syms = undefined_symbols(build_object(source, build_dir / "math_f.o", defines=["ANGLESTATE_USE_FLOAT"]))
    assert "atan2" in double_syms and double_syms & {"sin", "sincos"}  # the check can see calls
    assert "atan2f" in float_syms and float_syms & {"sinf", "sincosf"}, float_syms
    assert not float_syms & DOUBLE_MATH, f"float build calls double math: {float_syms & DOUBLE_MATH}"
    assert not double_syms & FLOAT_MATH, f"double build calls float math: {double_syms & FLOAT_MATH}"


# ---- double build against the reference and NumPy -----------------------------------------


def test_double_matches_independent_total_reference(cdouble, reference, configurations):
    landmarks, poses, bearings = configurations
    worst_vs_ref = worst_vs_truth = 0.0
    for lm, truth, b in zip(landmarks, poses, bearings):
        status, pose = cdouble.triangulate(b, lm)
        ref_status, ref_pose = reference(b, lm)
        assert status == OK and ref_status == OK
        worst_vs_ref = max(worst_vs_ref, np.abs(pose_error(pose, ref_pose)).max())
        worst_vs_truth = max(worst_vs_truth, np.abs(pose_error(pose, truth)).max())
    assert worst_vs_ref <= 1e-8
    assert worst_vs_truth <= 1e-8


def test_double_jacobian_entry_matches_reference_and_numpy(cdouble, reference, configurations):
    landmarks, _, bearings = configurations
    np_pose, np_jac = runtime.triangulate_with_jacobian(bearings, landmarks)
    for i, (lm, b) in enumerate(zip(landmarks, bearings)):
        status, pose, jac = cdouble.triangulate_with_jacobian(b, lm)
        assert status == OK
        assert np.abs(pose_error(pose, reference(b, lm)[1])).max() <= 1e-8
        assert np.abs(pose_error(pose, np_pose[i])).max() <= 1e-10
        assert scaled_error(jac, np_jac[i]) <= 1e-10, (i, jac, np_jac[i])


def test_double_matches_numpy(cdouble, configurations):
    landmarks, _, bearings = configurations
    np_pose = runtime.triangulate(bearings, landmarks)
    worst = max(
        np.abs(pose_error(cdouble.triangulate(b, lm)[1], expected)).max()
        for lm, b, expected in zip(landmarks, bearings, np_pose)
    )
    assert worst <= 1e-10


def test_jacobian_matches_finite_differences(cdouble, configurations):
    """J from the C build is the derivative of the C pose (central differences)."""
    landmarks, _, bearings = configurations
    h = 1e-6
    for lm, b in list(zip(landmarks, bearings))[:100]:
        _, pose, jac = cdouble.triangulate_with_jacobian(b, lm)
        for k in range(3):
            step = np.eye(3)[k] * h
            plus, minus = cdouble.triangulate(b + step, lm)[1], cdouble.triangulate(b - step, lm)[1]
            numeric = pose_error(plus, minus) / (2 * h)
            assert scaled_error(numeric, jac[:, k]) <= 1e-5


# ---- float build --------------------------------------------------------------------------

FLOAT_EPS = 2.0**-24
WELL_CONDITIONED_JACOBIAN = 10.0  # max |dpose/dtheta| (m/rad) of a well-conditioned input


def test_float_matches_double(cdouble, cfloat, configurations):
    """Both builds get the same float-representable inputs, so the difference is the float
    arithmetic alone. Pose: within 1e-4 everywhere. Jacobian: within 1e-4 where
    max|J| <= 10 m/rad. Its float error grows like eps_f * |J|^2 (J depends on the
    position, whose own float error is ~ eps_f * |J|; measured constants <= 17 and <= 13
    over 10^4 inputs), so ill-conditioned inputs (|J| up to ~120 m/rad in this set) are
    held to that scaling instead of the fixed 1e-4."""
    landmarks, _, bearings = configurations
    worst = {"pose": 0.0, "jacobian": 0.0, "pose_scaled": 0.0, "jacobian_scaled": 0.0}
    well_conditioned = 0
    for lm, b in zip(landmarks, bearings):
        b32, lm32 = b.astype(np.float32), lm.astype(np.float32)
        status_d, pose_d, jac_d = cdouble.triangulate_with_jacobian(b32, lm32)
        status_f, pose_f, jac_f = cfloat.triangulate_with_jacobian(b32, lm32)
        assert status_d == OK and status_f == OK
        pose_err = float(np.max(np.abs(pose_error(pose_f, pose_d)) / np.maximum(1, np.abs(pose_d))))
        jac_err = scaled_error(jac_f, jac_d)
        size = max(1.0, float(np.abs(jac_d).max()))
        worst["pose"] = max(worst["pose"], pose_err)
        worst["pose_scaled"] = max(worst["pose_scaled"], pose_err / (FLOAT_EPS * size))
        worst["jacobian_scaled"] = max(worst["jacobian_scaled"], jac_err / (FLOAT_EPS * size**2))
        if size <= WELL_CONDITIONED_JACOBIAN:
            well_conditioned += 1
            worst["jacobian"] = max(worst["jacobian"], jac_err)
    assert well_conditioned >= N_CONFIGURATIONS // 2
    assert worst["pose"] <= 1e-4, worst
    assert worst["jacobian"] <= 1e-4, worst
    assert worst["pose_scaled"] <= 50 and worst["jacobian_scaled"] <= 50, worst


def test_float_status_codes(cfloat):
    lm = PIERLOT_LANDMARKS
    b = bearings_from_pose([0.1, 0.2, 0.3], lm)
    status, pose = cfloat.triangulate(b, lm)
    assert status == OK and np.abs(pose - [0.1, 0.2, 0.3]).max() < 1e-4
    status, pose = cfloat.triangulate([b[0], math.nan, b[2]], lm)
    assert status == ERR_NONFINITE and np.isnan(pose).all()
    status, pose = cfloat.triangulate(b, lm, epsilon=0.0)
    assert status == ERR_ARGUMENT and np.isnan(pose).all()


# ---- status codes -------------------------------------------------------------------------


def _inside_pose():
    pose = np.array([0.1, -0.2, 0.7])
    return pose, bearings_from_pose(pose, PIERLOT_LANDMARKS)


def all_entry_points(backend, bearings, landmarks, epsilon=None):
    """Status and outputs of every checked entry point (default or given epsilon)."""
    sigma = [0.01, 0.01, 0.01]
    eps = 1e-9 if epsilon is None else epsilon
    status_t, pose = backend.triangulate(bearings, landmarks, epsilon)
    status_j, pose_j, jac = backend.triangulate_with_jacobian(bearings, landmarks, epsilon)
    status_c, cov = backend.covariance(bearings, landmarks, sigma, eps)
    status_b, bias = backend.bias(bearings, landmarks, sigma, eps)
    return [(status_t, pose), (status_j, np.concatenate([pose_j, jac.ravel()])), (status_c, cov), (status_b, bias)]


@pytest.mark.parametrize("where", ["bearing", "landmark"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_nonfinite_input(cdouble, where, value):
    _, bearings = _inside_pose()
    landmarks = PIERLOT_LANDMARKS.copy()
    if where == "bearing":
        bearings = bearings.copy()
        bearings[1] = value
    else:
        landmarks[2, 0] = value
    for status, outputs in all_entry_points(cdouble, bearings, landmarks):
        assert status == ERR_NONFINITE
        assert np.isnan(outputs).all()


def test_nonfinite_sigma(cdouble):
    _, bearings = _inside_pose()
    status, cov = cdouble.covariance(bearings, PIERLOT_LANDMARKS, [0.01, math.nan, 0.01])
    assert status == ERR_NONFINITE and np.isnan(cov).all()
    status, bias = cdouble.bias(bearings, PIERLOT_LANDMARKS, [0.01, 0.01, math.inf])
    assert status == ERR_NONFINITE and np.isnan(bias).all()


def _circle_points(landmarks, angles):
    centre, radius = circumcircle(np.asarray(landmarks))
    return [centre + radius * np.array([math.cos(a), math.sin(a)]) for a in angles]


SQRT3_2 = math.sqrt(3.0) / 2.0
EXACT_UNIT_LANDMARKS = np.array([[0.0, 1.0], [-SQRT3_2, -0.5], [SQRT3_2, -0.5]])


@pytest.mark.parametrize("landmarks", [PIERLOT_LANDMARKS, EXACT_UNIT_LANDMARKS], ids=["pierlot", "exact_unit"])
@pytest.mark.parametrize("angle", [-math.pi / 2, 0.0, 0.4, 2.5])
def test_robot_on_singular_circle(cdouble, landmarks, angle):
    (position,) = _circle_points(landmarks, [angle])
    assert distance_to_singular_circle(position, landmarks) < 1e-12
    bearings = bearings_from_pose(np.append(position, 0.3), landmarks)
    for status, outputs in all_entry_points(cdouble, bearings, landmarks):
        assert status == ERR_SINGULAR
        assert np.isnan(outputs).all()


def test_near_circle_is_not_singular(cdouble):
    """A pose 1% of the radius off the circle is triangulated fine (the gate is not too wide)."""
    (position,) = _circle_points(PIERLOT_LANDMARKS, [-math.pi / 2])
    pose = np.append(position * 0.99, 0.3)
    status, estimate = cdouble.triangulate(bearings_from_pose(pose, PIERLOT_LANDMARKS), PIERLOT_LANDMARKS)
    assert status == OK and np.abs(pose_error(estimate, pose)).max() < 1e-9


@pytest.mark.parametrize("gap", [0.0, 1e-10, 1e-3])
def test_coincident_landmarks(cdouble, gap):
    """Two landmarks closer than 1e-9 x max(1 m, largest |coordinate|) are singular."""
    landmarks = PIERLOT_LANDMARKS.copy()
    landmarks[2] = landmarks[1] + [gap, 0.0]
    bearings = bearings_from_pose([0.1, 0.3, 0.2], landmarks)
    for status, outputs in all_entry_points(cdouble, bearings, landmarks):
        if gap < 1e-9:
            assert status == ERR_SINGULAR and np.isnan(outputs).all()
        else:  # 1 mm apart: a poor but legal layout (|D| / ℓ² ~ 1e-6 > epsilon), still exact
            assert status == OK and np.isfinite(outputs).all()
    status, pose = cdouble.triangulate(bearings, landmarks)
    if gap >= 1e-9:
        assert np.abs(pose_error(pose, [0.1, 0.3, 0.2])).max() <= 1e-9


@pytest.mark.parametrize("epsilon", [0.0, -1e-9, math.nan, math.inf])
def test_bad_epsilon(cdouble, epsilon):
    _, bearings = _inside_pose()
    for status, outputs in all_entry_points(cdouble, bearings, PIERLOT_LANDMARKS, epsilon):
        assert status == ERR_ARGUMENT
        assert np.isnan(outputs).all()


def test_negative_sigma(cdouble):
    _, bearings = _inside_pose()
    status, cov = cdouble.covariance(bearings, PIERLOT_LANDMARKS, [0.01, -0.01, 0.01])
    assert status == ERR_ARGUMENT and np.isnan(cov).all()


@pytest.mark.parametrize("size", [1e-3, 1.0, 1e6])
def test_epsilon_is_the_gate(cdouble, size):
    """The _eps variants flag |D| <= epsilon·ℓ² (ℓ the largest landmark gap): just below
    |D|/ℓ² is fine, just above singular, whatever the layout's size."""
    _, bearings = _inside_pose()
    landmarks = size * PIERLOT_LANDMARKS
    relative = 1.0 / (runtime.reliability(bearings, landmarks) * runtime.layout_scale(landmarks))
    assert 1.0 < relative < 10.0  # |D| / ℓ² = 11 / 3 here, at every size
    for function in (cdouble.triangulate, cdouble.triangulate_with_jacobian):
        assert function(bearings, landmarks, epsilon=0.99 * relative)[0] == OK
        status, *outputs = function(bearings, landmarks, epsilon=1.01 * relative)
        assert status == ERR_SINGULAR and all(np.isnan(o).all() for o in outputs)


@pytest.mark.parametrize("pair", [(0, 1), (1, 2), (2, 0)])
@pytest.mark.parametrize("where", ["beyond", "between"])
def test_robot_in_line_with_two_landmarks(cdouble, reference, pair, where):
    """Bearing difference exactly 0 (beyond landmark i) or pi (between i and j): a
    pseudo-singularity of the published ToTal, exact in the homogeneous form."""
    i, j = pair
    li, lj = PIERLOT_LANDMARKS[i], PIERLOT_LANDMARKS[j]
    position = li + 0.5 * (li - lj) if where == "beyond" else li + 0.3 * (lj - li)
    pose = np.append(position, -2.0)
    bearings = bearings_from_pose(pose, PIERLOT_LANDMARKS)
    shift = 0.0 if where == "beyond" else math.pi
    bearings[j] = wrap_angle(bearings[i] + shift)  # exactly in line
    status, estimate = cdouble.triangulate(bearings, PIERLOT_LANDMARKS)
    assert status == OK
    assert np.abs(pose_error(estimate, pose)).max() <= 1e-9
    status, estimate, jac = cdouble.triangulate_with_jacobian(bearings, PIERLOT_LANDMARKS)
    assert status == OK and np.isfinite(jac).all()
    assert np.abs(pose_error(estimate, pose)).max() <= 1e-9
    # The published form only approximates this pose (cot clamped to 1e8): do not assert.
    ref_status, ref_pose = reference(bearings, PIERLOT_LANDMARKS)
    assert ref_status == OK and np.isfinite(ref_pose).all()


# ---- covariance and bias --------------------------------------------------------------------


def test_covariance_and_bias_match_numpy(cdouble, configurations):
    landmarks, _, bearings = configurations
    landmarks, bearings = landmarks[:200], bearings[:200]
    sigma = np.random.default_rng(7).uniform(1e-4, 2e-2, (200, 3))
    np_cov = runtime.pose_covariance(bearings, landmarks, sigma)
    np_bias = runtime.pose_bias(bearings, landmarks, sigma)
    for i in range(200):
        status_c, cov = cdouble.covariance(bearings[i], landmarks[i], sigma[i])
        status_b, bias = cdouble.bias(bearings[i], landmarks[i], sigma[i])
        assert status_c == OK and status_b == OK
        assert np.abs(cov - np_cov[i]).max() <= 1e-10 * np.abs(np_cov[i]).max()
        assert np.abs(bias - np_bias[i]).max() <= 1e-10 * np.abs(np_bias[i]).max()
