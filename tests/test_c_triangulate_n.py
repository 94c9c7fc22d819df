"""The C n-bearing triangulation (runtime/c/anglestate_triangulate_n.c) against the Python
one: strict compilation in double and float, the same pose, Jacobian and information as
runtime.triangulation to 1e-12 (double), the documented status codes."""

import ctypes

import numpy as np
import pytest
from cbuild import REPO, build_shared, generated_sources

import anglestate.runtime as rt
from anglestate.runtime import triangulation as tri

OK, ERR_NONFINITE, ERR_SINGULAR, ERR_ARGUMENT = 0, 1, 2, 3
SOURCE = REPO / "runtime" / "c" / "anglestate_triangulate_n.c"
MAX_LANDMARKS = 32


class TriangulateN:
    def __init__(self, lib, real):
        self.function, self.real = lib.anglestate_triangulate_n, real
        pointer = ctypes.POINTER(real)
        self.function.argtypes = [ctypes.c_int, pointer, pointer, pointer, pointer, real, pointer, pointer, pointer]
        self.function.restype = ctypes.c_int

    def _array(self, values):
        return None if values is None else (self.real * len(values))(*map(float, values))

    def __call__(self, bearings, landmarks, weights=None, start=None, epsilon=tri.DEFAULT_EPSILON, count=None):
        n = len(bearings) if count is None else count
        pose, jacobian, information = (self.real * 3)(), (self.real * (3 * max(n, 1)))(), (self.real * 9)()
        status = self.function(
            n,
            self._array(bearings),
            self._array(np.ravel(landmarks)),
            self._array(weights),
            self._array(start),
            epsilon,
            pose,
            jacobian,
            information,
        )
        return status, np.array(pose[:]), np.array(jacobian[:]).reshape(3, -1), np.array(information[:]).reshape(3, 3)


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    directory = tmp_path_factory.mktemp("triangulate_n")
    sources = [SOURCE, *generated_sources()]
    return {
        "double": TriangulateN(build_shared(sources, directory, name="tn_double"), ctypes.c_double),
        "float": TriangulateN(
            build_shared(sources, directory, defines=["ANGLESTATE_USE_FLOAT"], name="tn_float"), ctypes.c_float
        ),
    }


def _case(seed, n=6, rows=80):
    rng = np.random.default_rng(seed)
    while True:
        landmarks = rng.uniform(-5, 5, (n, 2))
        gaps = np.linalg.norm(landmarks[:, None] - landmarks[None], axis=-1) + np.eye(n) * 1e9
        if gaps.min() >= 1.0:
            break
    poses = []
    while len(poses) < rows:
        p = rng.uniform(-3.5, 3.5, 2)
        if np.linalg.norm(landmarks - p, axis=-1).min() >= 1.0:
            poses.append([*p, rng.uniform(-np.pi, np.pi)])
    poses = np.array(poses)
    bearings = rt.bearings_from_pose(poses, landmarks) + rng.normal(0, 1e-3, (rows, n))
    bearings[::5, 1] = np.nan
    bearings[::7, [0, 2, 4]] = np.nan  # some rows keep exactly three
    sigma = rng.uniform(5e-4, 3e-3, n)
    return landmarks, poses, bearings, sigma


def test_double_matches_python(builds):
    """The same solver as runtime.pose_solver's with the same weights and start (through
    runtime.triangulation.fit_rows): within 1e-12. The public batch functions weigh by σ
    (relative to the smallest) and stop within STEP_TOLERANCE of the same optimum from
    their own iterates, so they agree to the convergence tolerance (~1e-11 m) instead."""
    c = builds["double"]
    landmarks, poses, bearings, sigma = _case(60)
    pose, jacobian = rt.triangulate_with_jacobian(bearings, landmarks, sigma=sigma)
    weights = 1 / sigma**2
    worst_python, worst_batch = [0.0, 0.0, 0.0], 0.0
    for start in (None, poses + [0.01, -0.01, 0.005]):
        python = tri.fit_rows(bearings, landmarks, weights=weights, start=start)
        for row in range(len(bearings)):
            status, c_pose, c_jacobian, information = c(
                bearings[row], landmarks, weights, None if start is None else start[row]
            )
            fast_pose, fast_jacobian, fast_information = (v[row] for v in python)
            if np.isnan(fast_pose).any():
                assert np.isnan(pose[row]).all()
                assert status == ERR_SINGULAR and np.isnan(c_pose).all()
                continue
            assert status == OK, row
            worst_python[0] = max(worst_python[0], np.abs(rt.wrap_angle(c_pose - fast_pose)).max())
            worst_python[1] = max(
                worst_python[1], np.abs(c_jacobian - fast_jacobian).max() / np.abs(fast_jacobian).max()
            )
            worst_python[2] = max(
                worst_python[2], np.abs(information - fast_information).max() / np.abs(fast_information).max()
            )
            worst_batch = max(worst_batch, np.abs(rt.wrap_angle(c_pose - pose[row])).max())
    print(
        f"\nC double vs fit_rows: pose {worst_python[0]:.1e}, Jacobian {worst_python[1]:.1e}, "
        f"information {worst_python[2]:.1e} (relative); pose vs the batch {worst_batch:.1e}"
    )
    assert max(worst_python) <= 1e-12 and worst_batch <= 1e-10


def test_float_build_is_close(builds):
    c = builds["float"]
    landmarks, poses, bearings, sigma = _case(61, rows=30)
    pose = rt.triangulate(bearings, landmarks, sigma=sigma)
    worst, converged = 0.0, 0
    for row in range(len(bearings)):
        status, c_pose, _, _ = c(bearings[row], landmarks, 1 / sigma**2)
        if status == OK and np.isfinite(pose[row]).all():
            converged += 1
            worst = max(worst, np.abs(rt.wrap_angle(c_pose - pose[row])).max())
    print(f"\nC float vs Python double: pose {worst:.1e} over {converged} rows")
    assert converged >= 25 and worst <= 1e-3


def test_status_codes(builds):
    c = builds["double"]
    landmarks, poses, bearings, _ = _case(62, rows=3)
    good = bearings[0].copy()
    good[np.isnan(good)] = rt.bearings_from_pose(poses[0], landmarks)[np.isnan(good)]
    assert c(good, landmarks)[0] == OK
    two = np.full(6, np.nan)
    two[:2] = good[:2]
    status, pose, jacobian, information = c(two, landmarks)
    assert status == ERR_SINGULAR and np.isnan(pose).all() and np.isnan(jacobian).all() and np.isnan(information).all()
    bad = landmarks.copy()
    bad[3, 1] = np.inf
    assert c(good, bad)[0] == ERR_NONFINITE
    assert c(good, landmarks, weights=[1, 1, -1, 1, 1, 1])[0] == ERR_ARGUMENT
    assert c(good, landmarks, weights=[1, 1, np.nan, 1, 1, 1])[0] == ERR_ARGUMENT
    assert c(good, landmarks, start=[0, np.nan, 0])[0] == ERR_NONFINITE
    assert c(good, landmarks, epsilon=0.0)[0] == ERR_ARGUMENT
    assert c(good[:2], landmarks[:2])[0] == ERR_ARGUMENT
    many = np.zeros(MAX_LANDMARKS + 1)
    assert c(many, np.zeros((MAX_LANDMARKS + 1, 2)))[0] == ERR_ARGUMENT
    # a weight of zero is a missing bearing
    status, pose, jacobian, _ = c(good, landmarks, weights=[1, 0, 1, 1, 1, 1])
    assert status == OK and (jacobian[:, 1] == 0).all()
    reference = rt.triangulate(np.where(np.arange(6) == 1, np.nan, good), landmarks)
    assert np.abs(rt.wrap_angle(pose - reference)).max() <= 1e-12
