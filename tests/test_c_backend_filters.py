"""The filters' C backend (runtime/cfilter.py, issue #14 item 3): ``AngularStateEKF(...,
backend="c")`` and ``PoseEKF(..., backend="c")`` against the Python backend.

Agreement at every step of 1000 predict + update steps with a mount, a gate and an outlier
every 17th detection (test_c_filter_n.py's seeded runs): robot pose, bearings and both
covariances within 1e-12 absolute, the covariances within 1e-9 relative to their largest
entry (as test_c_filter_n.py holds the C filter; the reasons are in its docstring), the
NIS within 1e-9 of max(1, NIS); basis, mode, switches and accepted flags exactly. The same
exceptions with the same messages for a list of bad inputs, and the library cache (no
rebuild, a corrupt file rebuilt, a changed key a new file). Skipped without a C compiler
($CC or cc) unless ANGLESTATE_REQUIRE_CC=1."""

import os
import re
import subprocess

import numpy as np
import pytest
from cbuild import REPO, STRICT_FLAGS, missing
from test_c_filter_n import GATE_PROBABILITY, MOUNT, ODOMETRY_SIGMA, P0, SIGMA, STEPS, _run

from anglestate.runtime import AngularStateEKF, PoseEKF, cfilter, wrap_angle

TOLERANCE = 1e-12
RELATIVE_TOLERANCE = 1e-9


@pytest.fixture(scope="module", autouse=True)
def c_backend():
    if cfilter.compiler() is None:
        missing("no C compiler ($CC or cc) for the C backend")
    return cfilter.load()


def _differences(c, py):
    pose, covariance = c.pose_and_covariance()
    py_pose, py_covariance = py.pose_and_covariance()
    difference = np.abs(pose - py_pose)
    difference[2] = abs(float(wrap_angle(pose[2] - py_pose[2])))
    pose_covariance = float(np.abs(covariance - py_covariance).max())
    out = {
        "pose": float(difference.max()),
        "pose_covariance": pose_covariance,
        "pose_covariance_relative": pose_covariance / float(np.abs(py_covariance).max()),
    }
    if isinstance(py, AngularStateEKF):
        bearing_covariance = float(np.abs(c.bearing_covariance - py.bearing_covariance).max())
        out["bearings"] = float(np.abs(wrap_angle(c.bearings - py.bearings)).max())
        out["covariance"] = bearing_covariance
        out["covariance_relative"] = bearing_covariance / float(np.abs(py.bearing_covariance).max())
    if py.last_nis is not None:
        out["nis_relative"] = abs(c.last_nis - py.last_nis) / max(abs(py.last_nis), 1.0)  # to max(1, nis)
    return out


def _within(worst):
    for key, value in worst.items():
        limit = RELATIVE_TOLERANCE if key.endswith("relative") else TOLERANCE
        if not value <= limit:
            return False
    return True


def _compare(cls, landmarks, initial, deltas, detections, **options):
    """Both backends side by side; assert agreement at every step; return the worst
    differences and the Python filter."""
    py = cls(landmarks, initial, P0, SIGMA, gate_probability=GATE_PROBABILITY, **options)
    c = cls(landmarks, initial, P0, SIGMA, gate_probability=GATE_PROBABILITY, backend="c", **options)
    assert type(c) is not cls and isinstance(c, cls)
    worst = {}
    modes, counts = set(), {True: 0, False: 0}
    angular = cls is AngularStateEKF

    def check(step):
        for key, value in _differences(c, py).items():
            worst[key] = max(worst.get(key, 0.0), value)
        assert _within(worst), (step, " ".join(f"{k} {v:.2g}" for k, v in worst.items()))
        assert (c.last_nis is None) == (py.last_nis is None), step
        if angular:
            assert c.basis == py.basis, step
            assert c.mode == py.mode and c.degraded == py.degraded, step
            assert c.switches == py.switches, step
            modes.add(py.mode)

    check(-1)
    sigma = np.diag(ODOMETRY_SIGMA**2)
    for step, (delta, (landmark, bearing)) in enumerate(zip(deltas, detections)):
        py.predict(delta, sigma)
        c.predict(delta, sigma)
        check(step)
        own = 2e-3 if step % 5 == 0 else None  # some detections with their own sigma
        accepted = py.update(landmark, bearing, sigma=own)
        assert c.update(landmark, bearing, sigma=own) is accepted, step
        counts[accepted] += 1
        check(step)
    return worst, py, modes, counts


@pytest.mark.parametrize(("n", "seed"), [(3, 1), (8, 30), (32, 55)])
def test_the_angular_c_backend_matches_python(n, seed):
    landmarks, initial, deltas, detections = _run(seed, n)
    worst, py, modes, counts = _compare(AngularStateEKF, landmarks, initial, deltas, detections, mount=MOUNT)
    print(f"\nangular, n = {n}: worst over {STEPS} steps {worst}; {py.switches} switches, {modes}, {counts}")
    assert counts[False] >= STEPS // 17
    if n > 3:
        assert py.switches > 0


def test_the_angular_c_backend_across_the_circle():
    """Pose mode entered and left at the same steps by both backends."""
    landmarks = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
    twist = np.tile([0.5, 0.0, 0.0], (STEPS, 1))
    landmarks, initial, deltas, detections = _run(5, 3, landmarks=landmarks, twist=twist, start=[0, -1, 0])
    worst, _, modes, _ = _compare(AngularStateEKF, landmarks, initial, deltas, detections, mount=MOUNT)
    print(f"\nangular across the circle: worst {worst}, modes {modes}")
    assert modes == {"bearings", "pose"}


@pytest.mark.parametrize(("n", "seed", "mount"), [(3, 1, MOUNT), (8, 30, MOUNT), (8, 30, (0.0, 0.0, 0.0))])
def test_the_pose_c_backend_matches_python(n, seed, mount):
    landmarks, initial, deltas, detections = _run(seed, n, mount=np.asarray(mount))
    worst, _, _, counts = _compare(PoseEKF, landmarks, initial, deltas, detections, mount=mount)
    print(f"\npose, n = {n}, mount {mount}: worst over {STEPS} steps {worst}; {counts}")
    assert counts[False] >= STEPS // 17


def test_landmark_ids_and_the_readme_example():
    landmarks = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
    for cls in (AngularStateEKF, PoseEKF):
        results = []
        for backend in ("python", "c"):
            ekf = cls(
                landmarks,
                [1.25, 0.0, 1.5708],
                np.diag([4e-4, 4e-4, 1e-4]),
                1e-4,
                gate_probability=0.9999,
                landmark_ids=[6, 11, 14],
                backend=backend,
            )
            ekf.predict([0.005, -0.001, 0.002], [1e-8, 1e-8, 1e-8])  # a diagonal delta covariance
            accepted = ekf.update(6, 0.30) + ekf.update(11.0, 1.97, sigma=5e-4) + ekf.update(np.int64(14), -1.4)
            results.append((accepted, *ekf.pose_and_covariance(), ekf.last_nis, ekf.landmark_ids))
        (a, pose, cov, nis, ids), (b, c_pose, c_cov, c_nis, c_ids) = results
        assert a == b and ids == c_ids
        np.testing.assert_allclose(c_pose, pose, rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(c_cov, cov, rtol=0, atol=TOLERANCE)
        assert c_nis == pytest.approx(nis, rel=RELATIVE_TOLERANCE)


# ---- the same errors --------------------------------------------------------------------

LANDMARKS = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0], [4.0, 3.0]])
GOOD = {"landmarks": LANDMARKS, "pose": [0.5, 0.2, 0.3], "pose_covariance": P0, "bearing_sigma": SIGMA}

BAD_CONSTRUCTIONS = [
    {"landmarks": [[0.0, 1.0], [1.0, np.nan], [2.0, 0.0]]},
    {"landmarks": np.zeros((3, 3))},
    {"landmarks": [[0.0, 1.0], [0.0, 1.0], [2.0, 0.0]]},
    {"pose": [0.0, 0.0]},
    {"pose": [0.0, 0.0, 2e9]},
    {"pose": [0.0, np.inf, 0.0]},
    {"pose_covariance": np.ones((3, 3)) * -1.0},
    {"pose_covariance": np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])},
    {"bearing_sigma": 0.0},
    {"bearing_sigma": 1e-160},  # its square is subnormal: Python refuses, the C would not
    {"bearing_sigma": "x"},
    {"gate_probability": 1.5},
    {"epsilon": -1.0},
    {"mount": (0.0, 0.0, np.nan)},
    {"mount": (0.0, 0.0, 2e9)},
    {"landmark_ids": [1, 2, 2, 3]},
    {"landmark_ids": [1, 2]},
    {"landmark_ids": [1, 2, 3, "a"]},
    {"pose": [0.0, 4.0, 0.0]},  # on a landmark
    {"circle_margin": (5.0, 1.0)},
]


def _raised(call):
    try:
        call()
    except Exception as error:  # noqa: BLE001
        return type(error), str(error)
    return None


@pytest.mark.parametrize(
    ("cls", "bad"),
    [
        (cls, bad)
        for cls in (AngularStateEKF, PoseEKF)
        for bad in BAD_CONSTRUCTIONS
        if cls is AngularStateEKF or "circle_margin" not in bad
    ],
    ids=lambda value: ",".join(value) if isinstance(value, dict) else value.__name__,
)
def test_constructor_errors_are_the_python_ones(cls, bad):
    arguments = {**GOOD, **bad}
    expected = _raised(lambda: cls(**arguments))
    got = _raised(lambda: cls(**arguments, backend="c"))
    assert got == expected


BAD_STEPS = [
    ("predict", ([0.1, 0.0], np.eye(3) * 1e-6)),
    ("predict", ([0.1, np.nan, 0.0], np.eye(3) * 1e-6)),
    ("predict", ([0.1, 0.0, 2e9], np.eye(3) * 1e-6)),
    ("predict", ([0.1, 0.0, 0.0], [1e-6, -1e-6, 1e-6])),
    ("predict", ([0.1, 0.0, 0.0], np.array([[1e-6, 1e-7, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-6]]))),
    ("predict", ([0.1, 0.0, 0.0], np.diag([1e-6, -1e-6, 1e-6]))),
    ("predict", (["a", 0.0, 0.0], np.eye(3))),
    ("update", (7, 0.3)),
    ("update", (-1, 0.3)),
    ("update", (1.5, 0.3)),
    ("update", (True, 0.3)),
    ("update", (1, np.nan)),
    ("update", (1, 2e9)),
    ("update", (1, "0.3")),
    ("update", (1, 0.3, 0.0)),
    ("update", (1, 0.3, 1e-160)),
    ("update", (1, 0.3, np.inf)),
]


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
@pytest.mark.parametrize(("method", "args"), BAD_STEPS)
def test_step_errors_are_the_python_ones_and_leave_the_filter_unchanged(cls, method, args):
    filters = [cls(**GOOD, mount=MOUNT, backend=backend) for backend in ("python", "c")]
    results = []
    for ekf in filters:
        before = ekf.pose_and_covariance()
        results.append(_raised(lambda: getattr(ekf, method)(*args)))
        after = ekf.pose_and_covariance()
        np.testing.assert_array_equal(before[0], after[0])
        np.testing.assert_array_equal(before[1], after[1])
    assert results[0] is not None
    assert results[1] == results[0]


def test_landmark_id_errors_are_the_python_ones():
    for cls in (AngularStateEKF, PoseEKF):
        filters = [cls(**GOOD, landmark_ids=[6, 11, 14, 20], backend=b) for b in ("python", "c")]
        for landmark in (7, 6.5, "6", None):
            expected = _raised(lambda: filters[0].update(landmark, 0.3))
            assert expected is not None
            assert _raised(lambda: filters[1].update(landmark, 0.3)) == expected


def _masked(outcome):
    """(type, message) with its numbers masked: a message quoting the largest entry of a
    covariance computed from a state that differs from Python's by rounding (here, a
    Joseph form cancelling 1e-4 down to 1e-20) may quote another number."""
    return None if outcome is None else (outcome[0], re.sub(r"-?\d[\d.]*(e[-+]?\d+)?", "#", outcome[1]))


def test_the_indefinite_step_is_refused_as_python_refuses_it():
    """Covariances spanning more than double precision (a 1e-140 bearing variance against
    1e-2, or 1e100 against 1e-4): Python's _still_psd refuses an update; so does the C
    backend at the same step, with the same message (up to the quoted scale, see
    _masked), the filter unchanged."""
    for cls in (PoseEKF, AngularStateEKF):
        covariance = np.diag([1e-2, 1e-2, 1e-4]) if cls is AngularStateEKF else np.diag([1e100, 1e100, 1e-4])
        filters = [
            cls(**{**GOOD, "pose_covariance": covariance, "bearing_sigma": 1e-70}, backend=b) for b in ("python", "c")
        ]
        outcomes = []
        for ekf in filters:
            outcome = []
            for landmark in range(4):
                before = ekf.pose_and_covariance()
                result = _raised(lambda: ekf.update(landmark, 0.31))
                outcome.append(result)
                if result is not None:
                    after = ekf.pose_and_covariance()
                    np.testing.assert_array_equal(before[1], after[1])
            outcomes.append(outcome)
        assert [_masked(o) for o in outcomes[1]] == [_masked(o) for o in outcomes[0]], cls
        assert any(outcomes[0]), cls  # the case does reach the refusal


def test_an_unknown_backend_is_refused():
    for cls in (AngularStateEKF, PoseEKF):
        with pytest.raises(ValueError, match='backend must be "python" or "c"'):
            cls(**GOOD, backend="fortran")


def test_more_landmarks_than_the_c_capacity_are_refused():
    many = np.column_stack([np.arange(40.0), np.arange(40.0) ** 2 / 7.0])
    with pytest.raises(ValueError, match="at most 32 landmarks"):
        PoseEKF(many, [0.5, 3.0, 0.1], P0, SIGMA, backend="c")


# ---- no compiler, the cache ---------------------------------------------------------------


def test_without_a_compiler_backend_c_raises_one_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv(cfilter.ENVIRONMENT_VARIABLE, str(tmp_path / "cache"))
    monkeypatch.setattr(cfilter, "_LOADED", {})
    with pytest.raises(cfilter.CBackendError, match="needs a C compiler: none found"):
        AngularStateEKF(**GOOD, backend="c")
    AngularStateEKF(**GOOD)  # the Python backend needs none
    PoseEKF(**GOOD)


def test_a_failed_build_raises_one_clear_error(monkeypatch, tmp_path):
    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\necho 'fakecc: no' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv(cfilter.ENVIRONMENT_VARIABLE, str(tmp_path / "cache"))
    with pytest.raises(cfilter.CBackendError, match="building the C filters failed"):
        PoseEKF(**GOOD, backend="c")


def test_the_cache_builds_once_rebuilds_a_corrupt_file_and_keys_the_sources(monkeypatch, tmp_path):
    monkeypatch.setenv(cfilter.ENVIRONMENT_VARIABLE, str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    path, key = cfilter.library_path()
    assert path.parent == tmp_path / "c" and key[:32] in path.name
    first = path.stat().st_mtime_ns
    again, again_key = cfilter.library_path()
    assert (again, again_key) == (path, key) and path.stat().st_mtime_ns == first  # not rebuilt
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])  # corrupt (truncated)
    rebuilt, _ = cfilter.library_path()
    assert rebuilt == path and path.stat().st_mtime_ns != first
    assert cfilter._trusted(path, path.with_suffix(".json"), key)
    other, other_key = cfilter.library_path(extra="a changed source")
    assert other_key != key and other != path and other.exists() and path.exists()
    assert not [p for p in tmp_path.joinpath("c").iterdir() if p.name.startswith(".build-")]


def test_the_key_follows_the_bytes_of_the_sources(monkeypatch):
    command = cfilter.compiler()
    key = cfilter.build_key(command)
    monkeypatch.setattr(cfilter, "SHIM", cfilter.SHIM + "\n/* changed */\n")
    assert cfilter.build_key(command) != key
    assert cfilter.build_key(command, flags=(*cfilter.FLAGS, "-O3")) != key


# ---- the C pose EKF compiles clean --------------------------------------------------------


@pytest.mark.parametrize("name", ["gcc", "clang"])
@pytest.mark.parametrize("real", ["double", "float"])
def test_the_pose_filter_is_clean_under_the_strict_warnings(name, real, tmp_path):
    from fuzz.build import require

    path = require(name)
    defines = ["-DANGLESTATE_USE_FLOAT"] if real == "float" else []
    flags = [f for f in STRICT_FLAGS if f not in ("-shared", "-fPIC")]
    source = REPO / "runtime" / "c" / "anglestate_pose_filter.c"
    result = subprocess.run(
        [path, *flags, *defines, f"-I{REPO / 'generated' / 'c'}", "-c", str(source), "-o", str(tmp_path / "x.o")],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, f"{name} ({real}):\n{result.stderr}"


def test_the_cache_folder_is_derive_caches(monkeypatch, tmp_path):
    from anglestate.derive import cache

    monkeypatch.delenv(cfilter.ENVIRONMENT_VARIABLE, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cfilter.cache_root() == cache.cache_root() == tmp_path / "anglestate"
    monkeypatch.setenv(cfilter.ENVIRONMENT_VARIABLE, os.fspath(tmp_path / "x"))
    assert cfilter.cache_root() == cache.cache_root()


def test_a_covariance_changed_in_place_is_checked_again_and_delta_errors_come_first():
    """The C backend skips re-checking a delta_covariance with the bytes of the last one
    accepted: an array edited in place is checked again; and with both arguments bad the
    delta's error comes first, as in Python."""
    for cls in (AngularStateEKF, PoseEKF):
        filters = [cls(**GOOD, mount=MOUNT, backend=b) for b in ("python", "c")]
        sigma = np.diag(ODOMETRY_SIGMA**2)
        results = []
        for ekf in filters:
            ekf.predict(np.array([0.01, 0.0, 0.001]), sigma)
            sigma[1, 1] = -1e-6
            results.append(_raised(lambda: ekf.predict(np.array([0.01, 0.0, 0.001]), sigma)))
            results.append(_raised(lambda: ekf.predict(np.array([0.01, np.nan, 0.001]), sigma)))
            results.append(_raised(lambda: ekf.predict(np.array([0.01, 0.0, 2e9]), np.diag(ODOMETRY_SIGMA**2))))
            sigma[1, 1] = ODOMETRY_SIGMA[1] ** 2
            ekf.predict(np.array([0.01, 0.0, 0.001]), sigma)
            results.append(tuple(np.round(ekf.pose, 12)))
        python, c = results[:4], results[4:]
        assert all(r is not None for r in python[:3])
        assert "delta" in python[1][1] and "delta_covariance" in python[0][1]
        assert c == python, cls


def test_a_c_backed_filter_is_not_copied_silently():
    import copy
    import pickle

    for cls in (AngularStateEKF, PoseEKF):
        ekf = cls(**GOOD, backend="c")
        for attempt in (copy.copy, copy.deepcopy, pickle.dumps):
            with pytest.raises(TypeError, match="cannot be copied or pickled"):
                attempt(ekf)
        copy.deepcopy(cls(**GOOD))  # the Python backend still copies
