"""The filters' two backends (issue 23): ``backend="c"`` (the C printing of each filter's
program, through its generated ctypes binding) against ``backend="python"`` (the Python
printing of the same program).

Both print one program (derive/programs/) whose every expression keeps its tree, on
kernels that are the C's to the bit (the scalar backend's sines, cosines and atan2 are the
C's algorithms) and a C built with -ffp-contract=off: the two take the same steps, so they
agree to the bit. Asserted exactly, at every step of 50 unchosen seeds (0..49) at n = 3, 8
and 32 with a mount, a gate and an outlier every 17th detection, for both filters; a run
across the circle (pose mode entered and left); the same exceptions for bad input; the
same refusal of an indefinite step; copies and pickles; the build cache (runtime/cbuild.py).
Skipped without a C compiler ($CC or cc) unless ANGLESTATE_REQUIRE_CC=1."""

import copy
import os
import pickle

import numpy as np
import pytest
from cbuild import REPO, STRICT_FLAGS, missing
from test_c_filter_n import DT, GATE_PROBABILITY, MOUNT, ODOMETRY_SIGMA, P0, SIGMA, _run

from anglestate.runtime import AngularStateEKF, PoseEKF, cbuild
from anglestate.runtime.calibration import SpeedLaw

SEEDS = range(50)
STEPS = 500


@pytest.fixture(scope="module", autouse=True)
def c_backend():
    if cbuild.compiler() is None:
        missing("no C compiler ($CC or cc) for the C backend")
    return cbuild.library()


def _state(ekf):
    """Everything a filter reports, as exact values."""
    pose, covariance = ekf.pose_and_covariance()
    state = [pose.tobytes(), covariance.tobytes(), ekf.last_nis, *(a.tobytes() for a in ekf.calibration_state())]
    if isinstance(ekf, AngularStateEKF):
        state += [ekf.bearings.tobytes(), ekf.bearing_covariance.tobytes(), ekf.basis, ekf.mode, ekf.switches]
    return state


def _compare(cls, landmarks, initial, deltas, detections, calibrated=False, **options):
    """Both backends side by side, the same state to the bit after every step; the
    Python filter, the modes seen, the accepted counts. ``calibrated``: with the speed law's
    calibration states, the odometry taken as its commands (runtime.calibration.SpeedLaw)."""
    filters = [
        cls(landmarks, initial, P0, SIGMA, gate_probability=GATE_PROBABILITY, backend=backend, **options)
        for backend in ("python", "c")
    ]
    law = SpeedLaw() if calibrated else None
    if calibrated:
        for ekf in filters:
            ekf.set_calibration([1.0, 0.0], np.diag([0.1**2, 1.5**2]))
    assert [f.backend for f in filters] == ["python", "c"]
    modes, counts = set(), {True: 0, False: 0}
    assert _state(filters[0]) == _state(filters[1])
    sigma = np.diag(ODOMETRY_SIGMA**2)
    for step, (delta, (landmark, bearing)) in enumerate(zip(deltas, detections)):
        for ekf in filters:
            if law is None:
                ekf.predict(delta, sigma)
            else:
                moved, moved_sigma, jacobian = law.step(
                    list(delta), sigma.reshape(9).tolist(), abs(delta[2]) / DT, ekf.calibration
                )
                ekf.predict_calibrated(moved, np.reshape(moved_sigma, (3, 3)), jacobian)
        assert _state(filters[0]) == _state(filters[1]), ("predict", step)
        own = 2e-3 if step % 5 == 0 else None  # some detections with their own sigma
        accepted = [ekf.update(landmark, bearing, sigma=own) for ekf in filters]
        assert accepted[0] is accepted[1], step
        assert _state(filters[0]) == _state(filters[1]), ("update", step)
        counts[accepted[0]] += 1
        if cls is AngularStateEKF:
            modes.add(filters[0].mode)
    return filters[0], modes, counts


@pytest.mark.parametrize("calibrated", [False, True])
@pytest.mark.parametrize("n", [3, 8, 32])
@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_both_backends_take_the_same_steps_to_the_bit_over_50_seeds(cls, n, calibrated):
    switches, refused = 0, 0
    for seed in SEEDS:
        landmarks, initial, deltas, detections = _run(seed, n, steps=STEPS)
        ekf, _, counts = _compare(cls, landmarks, initial, deltas, detections, calibrated, mount=MOUNT)
        refused += counts[False]
        switches += ekf.switches if cls is AngularStateEKF else 0
    assert refused >= len(SEEDS) * (STEPS // 17)  # the outliers were gated: the gate's path ran
    if cls is AngularStateEKF and n > 3:
        assert switches > 0  # and the basis switch's


@pytest.mark.parametrize("calibrated", [False, True])
def test_both_backends_cross_the_circle_alike(calibrated):
    """Pose mode entered and left at the same steps by both backends."""
    landmarks = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
    twist = np.tile([0.5, 0.0, 0.0], (1000, 1))
    landmarks, initial, deltas, detections = _run(5, 3, landmarks=landmarks, twist=twist, start=[0, -1, 0])
    _, modes, _ = _compare(AngularStateEKF, landmarks, initial, deltas, detections, calibrated, mount=MOUNT)
    assert modes == {"bearings", "pose"}


def _alone(cls, seed, backend):
    """Every state of one seeded run (n = 8, mount), the filter stepped by this thread alone."""
    landmarks, initial, deltas, detections = _run(seed, 8, steps=300)
    ekf = cls(landmarks, initial, P0, SIGMA, gate_probability=GATE_PROBABILITY, mount=MOUNT, backend=backend)
    sigma, states = np.diag(ODOMETRY_SIGMA**2), []
    for delta, (landmark, bearing) in zip(deltas, detections):
        ekf.predict(delta, sigma)
        ekf.update(landmark, bearing)
        states.append(_state(ekf))
    return states


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_filters_stepped_from_several_threads_take_their_own_steps(cls):
    """The C binding's argument buffers are shared by its calls and ctypes releases the GIL
    during each: four threads stepping their own C filters at once give each filter the
    states it has stepped alone (the binding's lock keeps a call's buffers its own)."""
    from concurrent.futures import ThreadPoolExecutor

    seeds = range(4)
    expected = [_alone(cls, seed, "c") for seed in seeds]
    for _ in range(3):
        with ThreadPoolExecutor(max_workers=4) as pool:
            found = list(pool.map(lambda seed: _alone(cls, seed, "c"), seeds))
        assert found == expected


def test_the_default_backend_is_the_c_one_when_it_builds():
    for cls in (AngularStateEKF, PoseEKF):
        assert cls(**GOOD).backend == "c"


def test_without_a_compiler_the_default_backend_is_python_and_c_says_why(monkeypatch, tmp_path):
    from anglestate.runtime import filters

    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv(cbuild.ENVIRONMENT_VARIABLE, str(tmp_path / "cache"))
    monkeypatch.setattr(cbuild, "_LOADED", {})
    monkeypatch.setattr(filters, "_PROGRAMS", {})
    with pytest.raises(cbuild.CBuildError, match="no C compiler found"):
        AngularStateEKF(**GOOD, backend="c")
    assert AngularStateEKF(**GOOD).backend == "python"
    assert PoseEKF(**GOOD).backend == "python"


# ---- the same errors --------------------------------------------------------------------

LANDMARKS = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0], [4.0, 3.0]])
GOOD = {"landmarks": LANDMARKS, "pose": [0.5, 0.2, 0.3], "pose_covariance": P0, "bearing_sigma": SIGMA}

ON_LANDMARK = {"pose": [0.0, 4.0, 0.0]}
DUPLICATES = {"landmarks": [[0.0, 1.0], [0.0, 1.0], [2.0, 0.0]]}
ACCEPTED = {AngularStateEKF: [ON_LANDMARK], PoseEKF: [ON_LANDMARK, DUPLICATES]}
"""Not bad for that filter: landmark 0 need not be in the basis, the pose EKF needs no distinct landmarks."""

BAD_CONSTRUCTIONS = [
    {"landmarks": [[0.0, 1.0], [1.0, np.nan], [2.0, 0.0]]},
    {"landmarks": np.zeros((3, 3))},
    DUPLICATES,
    {"pose": [0.0, 0.0]},
    {"pose": [0.0, 0.0, 2e9]},
    {"pose": [0.0, np.inf, 0.0]},
    {"pose_covariance": np.ones((3, 3)) * -1.0},
    {"pose_covariance": np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])},
    {"bearing_sigma": 0.0},
    {"bearing_sigma": 1e-160},  # its square is subnormal
    {"bearing_sigma": "x"},
    {"gate_probability": 1.5},
    {"epsilon": -1.0},
    {"mount": (0.0, 0.0, np.nan)},
    {"mount": (0.0, 0.0, 2e9)},
    {"landmark_ids": [1, 2, 2, 3]},
    {"landmark_ids": [1, 2]},
    {"landmark_ids": [1, 2, 3, "a"]},
    ON_LANDMARK,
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
def test_constructor_errors_are_the_same(cls, bad):
    arguments = {**GOOD, **bad}
    expected = _raised(lambda: cls(**arguments, backend="python"))
    got = _raised(lambda: cls(**arguments, backend="c"))
    if not any(bad is accepted for accepted in ACCEPTED[cls]):
        assert expected is not None
    assert got == expected


BAD_STEPS = [
    ("predict", ([0.1, 0.0], np.eye(3) * 1e-6)),
    ("predict", ([0.1, np.nan, 0.0], np.eye(3) * 1e-6)),
    ("predict", ([0.1, 0.0, 2e9], np.eye(3) * 1e-6)),
    ("predict", ([0.1, 0.0, 0.0], [1e-6, -1e-6, 1e-6])),
    ("predict", ([0.1, 0.0, 0.0], np.array([[1e-6, 1e-7, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-6]]))),
    ("predict", ([0.1, 0.0, 0.0], np.array([[1e-6, 0.0, 0.0], [0.0, -1e-6, 0.0], [0.0, 0.0, 1e-6]]))),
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
def test_step_errors_are_the_same_and_leave_the_filter_unchanged(cls, method, args):
    filters = [cls(**GOOD, mount=MOUNT, backend=backend) for backend in ("python", "c")]
    results = []
    for ekf in filters:
        before = _state(ekf)
        results.append(_raised(lambda: getattr(ekf, method)(*args)))
        assert _state(ekf) == before
    assert results[0] is not None
    assert results[1] == results[0]


def test_landmark_id_errors_are_the_same():
    for cls in (AngularStateEKF, PoseEKF):
        filters = [cls(**GOOD, landmark_ids=[6, 11, 14, 20], backend=b) for b in ("python", "c")]
        for landmark in (7, 6.5, "6", None):
            expected = _raised(lambda: filters[0].update(landmark, 0.3))
            assert expected is not None
            assert _raised(lambda: filters[1].update(landmark, 0.3)) == expected


def test_the_indefinite_step_is_refused_alike():
    """Covariances spanning more than double precision (a 1e-140 bearing variance against
    1e-2, or 1e100 against 1e-4): an update comes out indefinite; both backends refuse it
    at the same step with the same message, the filter unchanged."""
    for cls in (PoseEKF, AngularStateEKF):
        covariance = np.diag([1e-2, 1e-2, 1e-4]) if cls is AngularStateEKF else np.diag([1e100, 1e100, 1e-4])
        filters = [
            cls(**{**GOOD, "pose_covariance": covariance, "bearing_sigma": 1e-70}, backend=b) for b in ("python", "c")
        ]
        outcomes = []
        for ekf in filters:
            outcome = []
            for landmark in range(4):
                before = _state(ekf)
                result = _raised(lambda: ekf.update(landmark, 0.31))
                outcome.append(result)
                if result is not None:
                    assert _state(ekf) == before
            outcomes.append(outcome)
        assert outcomes[1] == outcomes[0], cls
        assert any(o is not None and "indefinite" in o[1] for o in outcomes[0]), cls  # the case reaches the refusal


def test_an_unknown_backend_is_refused():
    for cls in (AngularStateEKF, PoseEKF):
        with pytest.raises(ValueError, match="backend must be one of 'auto', 'python', 'c'"):
            cls(**GOOD, backend="fortran")


def test_more_landmarks_than_the_capacity_are_refused():
    """By the angular-state filter (its state has an angle per landmark); the pose filter
    takes any map (tests/test_landmark_scale.py)."""
    many = np.column_stack([np.arange(40.0), np.arange(40.0) ** 2 / 7.0])
    with pytest.raises(ValueError, match="at most 32 landmarks"):
        AngularStateEKF(many, [0.5, 3.0, 0.1], P0, SIGMA)


# ---- copies ------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["python", "c"])
@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_a_copy_or_a_pickle_is_the_same_filter_and_independent(cls, backend):
    ekf = cls(**GOOD, mount=MOUNT, backend=backend)
    ekf.predict([0.01, 0.0, 0.001], np.eye(3) * 1e-6)
    before = _state(ekf)
    for twin in (copy.copy(ekf), copy.deepcopy(ekf), pickle.loads(pickle.dumps(ekf))):
        assert twin.backend == backend and _state(twin) == before
        twin.predict([0.5, 0.0, 0.1], np.eye(3) * 1e-6)
        assert _state(twin) != before and _state(ekf) == before  # the copy moved alone


# ---- the build --------------------------------------------------------------------------


def test_a_failed_build_raises_one_clear_error(monkeypatch, tmp_path):
    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\necho 'fakecc: no' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv(cbuild.ENVIRONMENT_VARIABLE, str(tmp_path / "cache"))
    monkeypatch.setattr(cbuild, "_LOADED", {})
    with pytest.raises(cbuild.CBuildError, match="(?s)building the C library failed .*fakecc: no"):
        cbuild.library()


def test_the_cache_builds_once_rebuilds_a_corrupt_file_and_keys_the_sources(monkeypatch, tmp_path):
    monkeypatch.setenv(cbuild.ENVIRONMENT_VARIABLE, str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    path, key = cbuild.library_path()
    assert path.parent == tmp_path / "c" and key[:32] in path.name
    first = path.stat().st_mtime_ns
    again, again_key = cbuild.library_path()
    assert (again, again_key) == (path, key) and path.stat().st_mtime_ns == first  # not rebuilt
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])  # corrupt (truncated)
    rebuilt, _ = cbuild.library_path()
    assert rebuilt == path and path.stat().st_mtime_ns != first
    assert cbuild._trusted(path, path.with_suffix(".json"), key)
    other, other_key = cbuild.library_path(extra="a changed source")
    assert other_key != key and other != path and other.exists() and path.exists()
    assert not [p for p in tmp_path.joinpath("c").iterdir() if p.name.startswith(".build-")]


def test_the_key_follows_the_sources_the_compiler_and_the_flags(monkeypatch, tmp_path):
    command = cbuild.compiler()
    key = cbuild.build_key(command)
    assert cbuild.build_key(command, flags=(*cbuild.FLAGS, "-O3")) != key
    changed = tmp_path / "extra.c"
    changed.write_text("/* a source */\n")
    inputs = cbuild._inputs
    monkeypatch.setattr(cbuild, "_inputs", lambda: [*inputs(), changed])
    with_one = cbuild.build_key(command)
    assert with_one != key
    changed.write_text("/* another */\n")
    assert cbuild.build_key(command) not in (key, with_one)


def test_the_cache_folder_is_derive_caches(monkeypatch, tmp_path):
    from anglestate.derive import cache

    monkeypatch.delenv(cbuild.ENVIRONMENT_VARIABLE, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cbuild.cache_root() == cache.cache_root() == tmp_path / "anglestate"
    monkeypatch.setenv(cbuild.ENVIRONMENT_VARIABLE, os.fspath(tmp_path / "x"))
    assert cbuild.cache_root() == cache.cache_root()


@pytest.mark.parametrize("name", ["gcc", "clang"])
@pytest.mark.parametrize("real", ["double", "float"])
def test_the_generated_c_is_clean_under_the_strict_warnings(name, real, tmp_path):
    import subprocess

    from fuzz.build import require

    path = require(name)
    defines = ["-DANGLESTATE_USE_FLOAT"] if real == "float" else []
    flags = [f for f in STRICT_FLAGS if f not in ("-shared", "-fPIC")]
    for source in sorted((REPO / "generated" / "c").glob("*.c")):
        result = subprocess.run(
            [path, *flags, *defines, f"-I{REPO / 'generated' / 'c'}", "-c", str(source), "-o", str(tmp_path / "x.o")],
            capture_output=True,
            text=True,
        )
        assert result.returncode == 0, f"{name} ({real}) {source.name}:\n{result.stderr}"
