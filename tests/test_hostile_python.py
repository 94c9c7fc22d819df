"""Hostile input to the Python API (issue 6): Hypothesis property tests over the
triangulation, the filters and the scenario files, seeded and bounded.

Every input must give a valid result, a documented NaN row, or a ValueError naming the
argument; a finite result is *checked* (tests/fuzz/hostile_cases.judge): with a known
truth the pose is recovered within the conditioning bound, without one the bearings seen
from the result reproduce the input. Results that the judge cannot verify, of kinds
described in hostile_cases.KNOWN (near a landmark, ill-conditioned beyond every digit,
bearings beyond 1e15 rad, ...), are counted, not failed; any other wrong result fails.

Budget: ANGLESTATE_HYPOTHESIS_EXAMPLES (default 10500) examples in all, split over the
property tests by WEIGHTS; ANGLESTATE_HYPOTHESIS_SEED=N draws fresh (seeded) examples
instead of the derandomized default. Counts per category are printed (pytest -s).
"""

import collections
import itertools
import json
import math
import os
import pathlib
import subprocess
import sys
import tempfile

import numpy as np
import pytest
from fuzz import hostile_cases as hc
from hypothesis import HealthCheck, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st

from anglestate.experiment.scenario import ScenarioError, load_scenario
from anglestate.runtime import (
    bearings_from_pose,
    pose_bias,
    pose_covariance,
    reliability,
    triangulate,
    triangulate_with_jacobian,
    wrap_angle,
)
from anglestate.runtime.filters import MAX_ANGLE, AngularStateEKF, PoseEKF, SingularGeometryError
from anglestate.runtime.triangulation import CHUNK, DEFAULT_EPSILON, layout_scale

BUDGET = int(os.environ.get("ANGLESTATE_HYPOTHESIS_EXAMPLES", "10500"))
SEED = os.environ.get("ANGLESTATE_HYPOTHESIS_SEED")
WEIGHTS = {
    "structured": 0.42,
    "raw_floats": 0.2,
    "shapes_dtypes": 0.14,
    "parameters": 0.06,
    "filters": 0.1,
    "scenarios": 0.08,
}
COUNTS = collections.defaultdict(collections.Counter)
LANDMARKS = np.array([[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]])
REPO = pathlib.Path(__file__).resolve().parent.parent
DEFAULT_TOML = REPO / "experiment" / "scenarios" / "default.toml"


def examples(name):
    return max(20, int(BUDGET * WEIGHTS[name]))


def run_property(name, strategy, body):
    """Run ``body(case, counter)`` over Hypothesis examples of ``strategy``; print and
    return the counter (its "cases" entry counts the calls)."""
    counter = COUNTS[name]

    @settings(
        max_examples=examples(name),
        deadline=None,
        derandomize=SEED is None,
        database=None,
        suppress_health_check=list(HealthCheck),
        print_blob=True,
    )
    @given(strategy)
    def property_test(case):
        counter["cases"] += 1
        body(case, counter)

    if SEED is not None:
        property_test = hypothesis_seed(int(SEED))(property_test)
    property_test()
    print(f"\n{name}: {dict(counter)}")
    assert counter["cases"] >= 0.9 * examples(name)
    return counter


def same(a, b):
    """Equal arrays, NaN equal to NaN, bit for bit otherwise."""
    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


# ---- 1. structured hostile cases ------------------------------------------------------

STRUCTURED = st.one_of(
    st.tuples(
        st.sampled_from(hc.LAYOUTS), st.sampled_from(hc.ROBOTS), st.sampled_from(hc.BEARINGS), st.integers(0, 2**63 - 1)
    ),
    # ordinary cases too, so that the strict check (well_conditioned) runs often
    st.tuples(*(st.sampled_from(kinds) for kinds in hc.TYPICAL), st.integers(0, 2**63 - 1)),
)
OTHER_ROWS = [
    hc.make_case("random", "inside", "consistent", 1)[:2],
    hc.make_case("equilateral", "on_circle", "consistent", 2)[:2],
]


def check_structured(case, counter):
    *kinds, seed = case
    with np.errstate(all="ignore"):
        landmarks, values, truth, perturbation = hc.make_case(*kinds, seed)
    pose, jacobian = triangulate_with_jacobian(values, landmarks)
    verdict = hc.judge(landmarks, values, truth, pose, jacobian, perturbation)
    counter[verdict if not verdict.startswith("WRONG") else "WRONG"] += 1
    where = f"case {kinds}, seed {seed}: landmarks {landmarks.tolist()}, bearings {values.tolist()}"
    assert not verdict.startswith("WRONG"), f"{where}: {verdict}"
    if hc.nan_required(landmarks, values):
        assert verdict == "nan", f"{where}: documented NaN row, got {pose}"
    if hc.well_conditioned(landmarks, truth, values):
        counter["well_conditioned"] += 1
        assert verdict == "ok", f"{where}: well-conditioned, yet {verdict}"
    # The other entry points: the same pose, NaN on the same rows, the documented reliability.
    plain = triangulate(values, landmarks)
    if np.isnan(pose).all() and not np.isnan(plain).all():
        # Documented: a row is NaN when *a result* overflows, and only the Jacobian did.
        plain_verdict = hc.judge(landmarks, values, truth, plain, None, perturbation)
        assert not plain_verdict.startswith("WRONG"), f"{where}: triangulate: {plain_verdict}"
        counter["finite pose, NaN Jacobian row: " + plain_verdict] += 1
    else:
        assert np.isnan(plain).all() == np.isnan(pose).all(), where
    if np.isfinite(pose).all():
        assert np.abs(hc.pose_error_wrapped(plain, pose)).max() <= 1e-9 * hc.scale_of(landmarks, values) * max(
            1.0, float(np.abs(jacobian).max())
        ), where
    covariance = pose_covariance(values, landmarks, 1e-4)
    bias = pose_bias(values, landmarks, 1e-4)
    if np.isnan(pose).all():
        assert np.isnan(covariance).all() and np.isnan(bias).all(), where
    for output in (covariance, bias):  # all or nothing per row
        assert np.isnan(output).all() or np.isfinite(output).all(), where
    if np.isfinite(covariance).all():
        assert (
            same(covariance, covariance.T)
            or np.abs(covariance - covariance.T).max() <= 1e-12 * np.abs(covariance).max()
        ), where
        assert np.linalg.eigvalsh(covariance)[0] >= -1e-9 * np.abs(covariance).max(), where
    r = reliability(values, landmarks)
    if not np.isfinite(values).all():  # NaN, or inf when the landmarks also coincide
        assert np.isnan(r) or (r == np.inf and hc.nan_required(landmarks, np.zeros(3))), where
    elif np.isfinite(pose).all():
        assert r * (float(layout_scale(landmarks)) * DEFAULT_EPSILON) < 1.0, where
    # Row independence: the same row inside a batch gives the same bits.
    batch_bearings = np.stack([OTHER_ROWS[0][1], values, OTHER_ROWS[1][1]])
    batch_landmarks = np.stack([OTHER_ROWS[0][0], landmarks, OTHER_ROWS[1][0]])
    batch_pose, batch_jacobian = triangulate_with_jacobian(batch_bearings, batch_landmarks)
    assert same(batch_pose[1], pose) and same(batch_jacobian[1], jacobian), where
    # Integer and float32 inputs are computed in float64.
    with np.errstate(over="ignore"):
        as32 = values.astype(np.float32)
    assert same(triangulate(as32, landmarks), triangulate(as32.astype(np.float64), landmarks)), where


def test_structured_hostile_cases():
    counter = run_property("structured", STRUCTURED, check_structured)
    assert counter["WRONG"] == 0
    assert counter["inconsistent_not_flagged"] == 0  # fixed: the consistency flag
    assert counter["well_conditioned"] >= 0.05 * counter["cases"]  # the strict check ran
    assert counter["ok"] >= 0.15 * counter["cases"] and counter["nan"] >= 0.15 * counter["cases"]


# ---- 2. raw floats: any float64 in bearings and landmarks ---------------------------

SPECIAL = [
    0.0,
    -0.0,
    math.pi,
    -math.pi,
    2 * math.pi,
    1e-300,
    5e-324,
    1e-9,
    1e6,
    -1e6,
    1e16,
    1e17,
    1e300,
    -1e300,
    1.7976931348623157e308,
    math.nan,
    math.inf,
    -math.inf,
]
ANY_FLOAT = st.one_of(
    st.floats(-10, 10), st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
)
FINITE_FLOAT = st.one_of(
    st.floats(-10, 10),
    st.sampled_from([s for s in SPECIAL if math.isfinite(s)]),
    st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=True),
)
RAW = st.tuples(
    st.lists(ANY_FLOAT, min_size=3, max_size=3),
    st.one_of(st.lists(FINITE_FLOAT, min_size=6, max_size=6), st.lists(ANY_FLOAT, min_size=6, max_size=6)),
)


def check_raw(case, counter):
    values, flat = np.array(case[0]), np.array(case[1])
    landmarks = flat.reshape(3, 2)
    if not np.isfinite(landmarks).all():
        with pytest.raises(ValueError, match="landmarks must be finite"):
            triangulate(values, landmarks)
        counter["ValueError landmarks"] += 1
        return
    pose, jacobian = triangulate_with_jacobian(values, landmarks)
    verdict = hc.judge(landmarks, values, None, pose, jacobian)
    counter[verdict if not verdict.startswith("WRONG") else "WRONG"] += 1
    assert not verdict.startswith("WRONG"), f"landmarks {landmarks.tolist()}, bearings {values.tolist()}: {verdict}"
    if hc.nan_required(landmarks, values):
        assert verdict == "nan"
    for output in (pose_covariance(values, landmarks, 1e-3), pose_bias(values, landmarks, 1e-3)):
        assert np.isnan(output).all() or np.isfinite(output).all()


def test_raw_float_inputs():
    counter = run_property("raw_floats", RAW, check_raw)
    assert counter["WRONG"] == 0 and counter["inconsistent_not_flagged"] == 0


# ---- 3. shapes and dtypes -----------------------------------------------------------

DTYPES = [
    "int8",
    "int64",
    "uint8",
    "uint64",
    "float16",
    "float32",
    "float64",
    "longdouble",
    "bool",
    "complex128",
    "object",
    "str",
    "datetime64[s]",
    "list",
    "scalar",
    "none",
]
SHAPE = st.lists(st.integers(0, 3), max_size=3)


def _array(kind, shape, rng):
    data = rng.uniform(-5, 5, shape)
    if kind == "list":
        return data.tolist()
    if kind == "scalar":
        return 1.5
    if kind == "none":
        return None
    if kind == "str":
        return data.astype(str)
    if kind.startswith("datetime"):
        return data.astype(np.int64).astype(kind)
    if kind in ("int8", "int64", "uint8", "uint64"):
        return np.abs(data).astype(kind) if kind.startswith("u") else data.astype(kind)
    return data.astype(kind)


VALID_DTYPES = ["int8", "int64", "uint8", "float16", "float32", "float64", "longdouble", "list"]
SHAPES_DTYPES = st.tuples(
    SHAPE,
    st.one_of(st.just((3,)), st.sampled_from([(3,), (2,), (4,), ()])),
    st.one_of(st.sampled_from(VALID_DTYPES), st.sampled_from(DTYPES)),
    SHAPE,
    st.one_of(st.just((3, 2)), st.sampled_from([(3, 2), (2, 3), (3,), (4, 2), (3, 2, 1)])),
    st.one_of(st.sampled_from(VALID_DTYPES), st.sampled_from(DTYPES)),
    st.integers(0, 2**32),
)


def _expected_error(name, value, trailing):
    """The message the validation must give for ``value`` as argument ``name``, or None."""
    if value is None or isinstance(value, float):
        return f"{name} must" if value is None or trailing != () else None
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        return f"{name} must hold real numbers"
    if array.shape[array.ndim - len(trailing) :] != trailing or array.ndim < len(trailing):
        return f"{name} must have shape"
    return None


def check_shapes(case, counter):
    batch_b, trail_b, kind_b, batch_l, trail_l, kind_l, seed = case
    rng = np.random.default_rng(seed)
    values = _array(kind_b, tuple(batch_b) + trail_b, rng)
    landmarks = _array(kind_l, tuple(batch_l) + trail_l, rng)
    if kind_l not in ("str", "datetime64[s]", "none") and kind_l != "scalar":
        # a well-conditioned layout in whatever dtype, so that results are comparable
        base = np.asarray(landmarks).astype(float) if np.asarray(landmarks).dtype.kind in "iufb" else None
        if base is not None and base.shape[-2:] == (3, 2):
            landmarks = (
                np.broadcast_to(LANDMARKS, base.shape).astype(np.asarray(landmarks).dtype)
                if kind_l != "list"
                else np.broadcast_to(LANDMARKS, base.shape).tolist()
            )
    shape_b = np.shape(values) if kind_b not in ("scalar", "none") else ()
    n = shape_b[-1] if len(shape_b) >= 1 and shape_b[-1] >= 3 else 3  # n >= 3 bearings are valid
    error_b = _expected_error("bearings", values, (n,))
    error_l = _expected_error("landmarks", landmarks, (n, 2))
    expected = error_b or error_l
    if expected is None:
        batch = None
        try:
            batch = np.broadcast_shapes(np.shape(values)[:-1], np.shape(landmarks)[:-2])
        except ValueError:
            expected = "broadcast"
    try:
        pose = triangulate(values, landmarks)
    except ValueError as error:
        message = str(error)
        if expected == "broadcast":
            # Known: numpy's own message, which does not name the arguments (see
            # test_broadcast_mismatch_names_the_arguments).
            assert "broadcast" in message, message
            counter["ValueError broadcast (unnamed)"] += 1
            return
        assert expected is not None, (
            f"unexpected ValueError {message!r} for {kind_b} {np.shape(values)}, {kind_l} {np.shape(landmarks)}"
        )
        assert message.startswith(expected), (message, expected)
        counter["ValueError " + message.split(" must")[0]] += 1
        return
    assert expected is None, f"no error for {kind_b} {np.shape(values)}, {kind_l} {np.shape(landmarks)}: {expected}"
    assert pose.shape == batch + (3,) and pose.dtype == np.float64
    reference = triangulate(np.asarray(values, dtype=np.float64), np.asarray(landmarks, dtype=np.float64))
    assert same(pose, reference)
    counter["empty batch" if pose.size == 0 else "result"] += 1


def test_shapes_and_dtypes():
    counter = run_property("shapes_dtypes", SHAPES_DTYPES, check_shapes)
    assert counter["result"] > 0 and counter["empty batch"] > 0


def test_empty_batches():
    for b_shape, l_shape, out in [
        ((0, 3), (3, 2), (0, 3)),
        ((0, 3), (0, 3, 2), (0, 3)),
        ((2, 0, 3), (3, 2), (2, 0, 3)),
        ((3,), (0, 3, 2), (0, 3)),
    ]:
        values, landmarks = np.zeros(b_shape), np.broadcast_to(LANDMARKS, l_shape)
        assert triangulate(values, landmarks).shape == out
        pose, jacobian = triangulate_with_jacobian(values, landmarks)
        assert pose.shape == out and jacobian.shape == out + (3,)
        assert pose_covariance(values, landmarks, 1e-3).shape == out + (3,)
        assert pose_bias(values, landmarks, np.zeros(3)).shape == out
        assert reliability(values, landmarks).shape == out[:-1]


def test_rows_across_chunk_boundaries_are_independent():
    """A batch larger than CHUNK with NaN and singular rows placed across the chunk
    boundaries gives each row what it gives alone."""
    rng = np.random.default_rng(6)
    n = 2 * CHUNK + 5
    cases = [hc.make_case(hc.LAYOUTS[i % 10], hc.ROBOTS[i % 7], hc.BEARINGS[i % 14], i) for i in range(64)]
    pick = rng.integers(0, 64, n)
    for special in (CHUNK - 1, CHUNK, CHUNK + 1, 2 * CHUNK):
        pick[special] = 4 if special % 2 else 13  # coincident / NaN bearings rows
    values = np.array([cases[i][1] for i in pick])
    landmarks = np.array([cases[i][0] for i in pick])
    with np.errstate(all="ignore"):
        pose, jacobian = triangulate_with_jacobian(values, landmarks)
    for row in sorted(set(range(CHUNK - 3, CHUNK + 3)) | set(range(2 * CHUNK - 2, n)) | {0, 1}):
        single_pose, single_jacobian = triangulate_with_jacobian(values[row], landmarks[row])
        assert same(pose[row], single_pose) and same(jacobian[row], single_jacobian), row


# ---- 4. sigma and epsilon -----------------------------------------------------------

PARAMETER = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-5, 5),
    st.booleans(),
    st.text(max_size=4),
    st.none(),
    st.just([1e-3, 2e-3]),
    st.just(np.array([1e-3])),
    st.just(np.array(2e-3)),
    st.just(1 + 1j),
    st.just(10**400),
)
PARAMETERS = st.tuples(st.sampled_from(["epsilon", "sigma"]), PARAMETER)


def check_parameters(case, counter):
    name, value = case
    values = bearings_from_pose([0.1, 0.2, 0.3], LANDMARKS)
    try:
        if name == "epsilon":
            result = triangulate(values, LANDMARKS, epsilon=value)
        else:
            result = pose_covariance(values, LANDMARKS, value)
    except ValueError as error:
        assert str(error).startswith(name), (value, str(error))
        counter[f"ValueError {name}"] += 1
        return
    # Accepted: a real number (or real array for sigma), not bool or text, finite, and
    # positive (epsilon) / non-negative (sigma).
    array = np.asarray(value)
    assert not isinstance(value, (bool, str)) and array.dtype.kind in "iuf", (name, value)
    assert np.isfinite(array).all()
    if name == "epsilon":
        assert float(value) > 0 and result.shape == (3,)
    else:
        assert (array >= 0).all()
    counter[f"accepted {name}"] += 1


def test_sigma_and_epsilon():
    counter = run_property("parameters", PARAMETERS, check_parameters)
    assert counter["ValueError epsilon"] and counter["ValueError sigma"]


# ---- 5. filters under hostile call sequences ------------------------------------------

P0 = np.diag([0.02**2, 0.02**2, 0.01**2])
GATE = float(__import__("anglestate.runtime.consistency", fromlist=["chi2_quantile"]).chi2_quantile(0.999, 1))
Q = np.diag([2e-4**2, 2e-4**2, 2e-4**2])
BAD_INDICES = [-1, 3, 1000, 1.0, True, "0", None, np.int64(7), 2**70]
BAD_BEARINGS = [
    math.nan,
    math.inf,
    -math.inf,
    "0.3",
    True,
    None,
    [0.1],
    np.array([0.1, 0.2]),
    1 + 2j,
    1e17,
    -1e300,
    2 * MAX_ANGLE,
]
BAD_DELTAS = [
    [0.01, math.nan, 0.0],
    [math.inf, 0, 0],
    [0.01, 0.0],
    [[0.01, 0, 0]],
    "abc",
    None,
    [0.0, 0.0, 1e20],
    [True, False, True],
]
BAD_COVARIANCES = [
    np.diag([1e-8, -1e-6, 1e-8]),
    np.array([[1, 2, 0], [0, 1, 0], [0, 0, 1]]) * 1e-8,
    np.full((3, 3), math.nan),
    np.eye(2),
    np.eye(3)[None],
    "x",
    np.array([[1e-8, 2e-8, 0], [2e-8, 1e-8, 0], [0, 0, 1e-8]]),
]
OPERATION = st.one_of(
    st.tuples(st.just("predict"), st.floats(-0.02, 0.02), st.floats(-0.02, 0.02), st.floats(-0.05, 0.05)),
    st.tuples(st.just("update"), st.integers(0, 2), st.floats(-3e-3, 3e-3)),
    st.tuples(st.just("outlier"), st.integers(0, 2), st.sampled_from([0.3, -0.5, math.pi])),
    st.tuples(st.just("bad_index"), st.sampled_from(range(len(BAD_INDICES)))),
    st.tuples(st.just("bad_bearing"), st.integers(0, 2), st.sampled_from(range(len(BAD_BEARINGS)))),
    st.tuples(st.just("bad_delta"), st.sampled_from(range(len(BAD_DELTAS)))),
    st.tuples(st.just("bad_covariance"), st.sampled_from(range(len(BAD_COVARIANCES)))),
    st.tuples(st.just("huge_covariance"), st.sampled_from([1e150, 1e300])),
    st.tuples(
        st.just("pose"),
    ),
)
FILTER_RUNS = st.tuples(
    st.sampled_from(["angular", "pose"]),
    st.floats(-1.5, 1.5),
    st.floats(-1.0, 1.0),
    st.floats(-math.pi, math.pi),
    st.lists(OPERATION, min_size=1, max_size=25),
)


def snapshot(ekf):
    return (
        snapshot_state(ekf).tobytes(),
        (ekf.bearing_covariance if isinstance(ekf, AngularStateEKF) else ekf.pose_covariance).tobytes(),
        ekf.last_nis,
    )


def _call(ekf, operation, truth):
    """Perform one operation; return the argument name a ValueError must name, or None."""
    kind = operation[0]
    if kind == "predict":
        ekf.predict(list(operation[1:]), Q)
        return None
    if kind in ("update", "outlier"):
        return ekf.update(operation[1], float(bearings_from_pose(truth, LANDMARKS)[operation[1]]) + operation[2])
    if kind == "bad_index":
        ekf.update(BAD_INDICES[operation[1]], 0.1)
        return "landmark"
    if kind == "bad_bearing":
        ekf.update(operation[1], BAD_BEARINGS[operation[2]])
        return "bearing"
    if kind == "bad_delta":
        ekf.predict(BAD_DELTAS[operation[1]], Q)
        return "delta"
    if kind == "bad_covariance":
        ekf.predict([0.01, 0.0, 0.0], BAD_COVARIANCES[operation[1]])
        return "delta_covariance"
    if kind == "huge_covariance":
        ekf.predict([0.01, 0.0, 0.0], np.eye(3) * operation[1])
        return "predict"  # may overflow (a clear error, filter unchanged) or succeed
    ekf.pose_and_covariance()
    return None


def check_filter_run(case, counter):
    kind, x, y, heading, operations = case
    cls = AngularStateEKF if kind == "angular" else PoseEKF
    start = np.array([x, y, heading])
    ekf = cls(LANDMARKS, start, P0, 1e-3, gate_probability=0.999)
    truth = start.copy()
    for operation in operations:
        before = snapshot(ekf)
        try:
            argument = _call(ekf, operation, truth)
        except SingularGeometryError:
            counter["SingularGeometryError"] += 1
            assert snapshot(ekf) == before, operation
            continue
        except ValueError as error:
            message = str(error)
            expected = {
                "bad_index": "landmark",
                "bad_bearing": "bearing",
                "bad_delta": "delta",
                "bad_covariance": "delta_covariance",
                "huge_covariance": "predict",
            }.get(operation[0])
            if message.startswith(
                ("update would leave the covariance indefinite", "predict would leave the covariance indefinite")
            ):
                expected = message[:6]  # numbers beyond double precision after a huge covariance
                counter["ValueError indefinite after " + operation[0]] += 1
            assert expected is not None, (operation, message)
            assert message.startswith(expected), (operation, message)
            assert snapshot(ekf) == before, (operation, message)
            counter["ValueError " + operation[0]] += 1
            continue
        assert operation[0] in ("predict", "update", "outlier", "pose", "huge_covariance"), f"{operation} was accepted"
        if operation[0] == "predict":
            truth = np.array(hc.compose(truth, operation[1:]))
        if operation[0] in ("update", "outlier"):
            accepted = argument
            assert isinstance(accepted, bool)
            assert (ekf.last_nis <= GATE) == accepted, (operation, ekf.last_nis)  # the gate decides
            if not accepted:
                assert snapshot(ekf)[:2] == before[:2], f"rejected {operation} changed the state"
            if operation[0] == "outlier":
                counter["outliers"] += 1
                counter["outliers rejected"] += not accepted
        counter["ok " + operation[0]] += 1
        covariance = ekf.bearing_covariance if isinstance(ekf, AngularStateEKF) else ekf.pose_covariance
        assert np.isfinite(covariance).all() and np.isfinite(snapshot_state(ekf)).all()
        assert np.array_equal(covariance, covariance.T)
        # PSD to the filters' own tolerance (a step that would break it raises instead).
        scale = max(float(np.abs(covariance).max()), 1e-300)
        assert np.linalg.eigvalsh(covariance)[0] >= -2e-9 * scale, covariance


def snapshot_state(ekf):
    return ekf.bearings if isinstance(ekf, AngularStateEKF) else ekf.pose


def test_filters_under_hostile_call_sequences():
    counter = run_property("filters", FILTER_RUNS, check_filter_run)
    for kind in ("bad_index", "bad_bearing", "bad_delta", "bad_covariance"):
        assert counter["ValueError " + kind] > 0, kind
    assert counter["outliers rejected"] > 0.5 * counter["outliers"] and counter["ok update"] > 0


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_filter_construction_refuses_hostile_parameters(cls):
    start = [0.5, 0.2, 0.1]
    cases = [
        (dict(bearing_sigma=1e-300), "bearing_sigma must have a square"),
        (dict(bearing_sigma=1e200), "bearing_sigma must have a square"),
        (dict(bearing_sigma="1e-3"), "bearing_sigma must be a positive number"),
        (dict(bearing_sigma=True), "bearing_sigma must be a positive number"),
        (dict(gate_probability=1.5), "gate_probability must be None or a probability"),
        (dict(gate_probability=1.0), "gate_probability must be None or a probability"),
        (dict(gate_probability=math.nan), "gate_probability must be None or a probability"),
        (dict(gate_probability=True), "gate_probability must be None or a probability"),
        (dict(gate_probability="0.9"), "gate_probability must be None or a probability"),
        (dict(epsilon=True), "epsilon must be a positive number"),
        (dict(epsilon="1e-9"), "epsilon must be a positive number"),
        (dict(pose=[0.5, 0.2, 1e17]), r"pose\[2\] \(the heading\) must be at most"),
        (dict(pose=[0.5, math.nan, 0.1]), "pose must be finite"),
        (
            dict(pose_covariance=np.eye(3) * 1.7e308),
            "would make the state or its covariance overflow" if cls is AngularStateEKF else None,
        ),
        (
            dict(pose_covariance=np.array([[1.7e308, -1.7e308, 0], [1.7e308, 1.7e308, 0], [0, 0, 1]])),
            "pose_covariance must be symmetric",
        ),
        (dict(pose_covariance=-np.eye(3) * 1.7e308), "pose_covariance must be symmetric and positive semidefinite"),
    ]
    for changes, message in cases:
        arguments = dict(landmarks=LANDMARKS, pose=start, pose_covariance=P0, bearing_sigma=1e-3)
        arguments.update(changes)
        if message is None:  # accepted (the PoseEKF keeps a huge, finite covariance as it is)
            cls(**arguments)
            continue
        with pytest.raises(ValueError, match=message):
            cls(**arguments)
    if cls is AngularStateEKF:
        with pytest.raises(SingularGeometryError, match="on a landmark"):
            cls(LANDMARKS, [*LANDMARKS[1], 0.0], P0, 1e-3)


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_huge_bearing_is_refused_not_wrapped_into_garbage(cls):
    """1e17 rad wraps to nonsense (the spacing of doubles there is 16 rad): before the
    fix it was accepted, as a perfect match or a random one."""
    ekf = cls(LANDMARKS, [0.5, 0.2, 0.1], P0, 1e-3)
    before = snapshot(ekf)
    for value in (1e17, -1e300, 1.0000001 * MAX_ANGLE):
        with pytest.raises(ValueError, match="bearing must be at most"):
            ekf.update(0, value)
        assert snapshot(ekf) == before
    # 1e6 rad (unwrapped) is still fine: the same as the wrapped bearing to 1e-9.
    other = cls(LANDMARKS, [0.5, 0.2, 0.1], P0, 1e-3)
    bearing = float(bearings_from_pose([0.5, 0.2, 0.1], LANDMARKS)[0]) + 1e-3
    turns = 2 * np.pi * 159_155
    assert ekf.update(0, bearing + turns) and other.update(0, bearing)
    assert np.abs(snapshot_state(ekf) - snapshot_state(other)).max() < 1e-9


@pytest.mark.parametrize("cls", [AngularStateEKF, PoseEKF])
def test_overflowing_step_is_refused_and_keeps_the_state(cls):
    ekf = cls(LANDMARKS, [0.5, 0.2, 0.1], np.eye(3) * 1e-4, 1e-3)
    ekf.predict([0.01, 0.0, 0.0], np.eye(3) * 1e300)
    before = snapshot(ekf)
    with pytest.raises(ValueError, match="would make the state or its covariance overflow"):
        for _ in range(3):
            ekf.predict([0.01, 0.0, 0.0], np.eye(3) * 1e308)
    assert np.isfinite(ekf.bearing_covariance if isinstance(ekf, AngularStateEKF) else ekf.pose_covariance).all()
    ekf2 = cls(LANDMARKS, [0.5, 0.2, 0.1], np.eye(3) * 1e-4, 1e-3)
    # 1e300 m away the bearings are all alike: the angular filter takes that step in pose
    # mode (issue #16), where it overflows as the pose EKF's does.
    before = snapshot(ekf2)
    with pytest.raises(ValueError, match="overflow"):
        ekf2.predict([1e300, 0.0, 0.0], np.eye(3) * 1e300)
    assert snapshot(ekf2) == before


# ---- 6. scenario files ----------------------------------------------------------------


def _toml_string(text):
    """A TOML basic string: JSON's escapes, raw non-ASCII, DEL escaped (TOML forbids it raw)."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value == math.inf else "-inf" if value == -math.inf else repr(value))
        )
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_string(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def dump_toml(data):
    """A minimal TOML writer for scenario-shaped data (top keys, then one table each)."""
    lines = [f"{_toml_string(k)} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for name, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{_toml_string(name)}]")
            lines += [f"{_toml_string(k)} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def default_data():
    import tomllib

    return tomllib.loads(DEFAULT_TOML.read_text())


KEYS = (
    [(None, k) for k, v in default_data().items() if not isinstance(v, dict)]
    + [(section, key) for section, table in default_data().items() if isinstance(table, dict) for key in table]
    + [(None, "duration")]
)
HOSTILE_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**20), 10**20),
    st.booleans(),
    st.text(max_size=6),
    st.sampled_from(
        [
            -8.0,
            -1,
            0,
            0.0,
            1e-300,
            1e300,
            10**400,
            [],
            [1, 2],
            [[0, 0]] * 3,
            {"a": 1},
            "line",
            [["x", 1], [2, 3], [4, 5]],
            [1e-9] * 3,
        ]
    ),
    st.lists(st.floats(-10, 10), max_size=4),
)
MUTATION = st.one_of(
    st.tuples(st.just("delete"), st.sampled_from(KEYS)),
    st.tuples(st.just("set"), st.sampled_from(KEYS), HOSTILE_VALUES),
    st.tuples(st.just("negate"), st.sampled_from(KEYS)),
    st.tuples(
        st.just("unknown"),
        st.sampled_from([None, "landmarks", "robot", "sensor", "filter"]),
        st.text(min_size=1, max_size=6),
    ),
    st.tuples(
        st.just("table_as_value"),
        st.sampled_from(["landmarks", "robot", "odometry", "sensor", "trajectory", "filter"]),
        HOSTILE_VALUES,
    ),
)
CROSS_KEY = (
    "[sensor] rate: expected at most half the odometry rate",
    "duration: expected a run of at most",
    "[trajectory] speed: expected a run of at most",
    "[trajectory] end: expected a point other than start",
    "[trajectory] points: expected consecutive points to differ",
)
SCRATCH = tempfile.TemporaryDirectory(prefix="anglestate-hostile-")


def _mutate(data, mutation):
    kind = mutation[0]
    if kind in ("delete", "set", "negate"):
        section, key = mutation[1]
        table = data if section is None else data[section]
        if kind == "delete":
            table.pop(key, None)
        elif kind == "set":
            table[key] = mutation[2]
        else:
            value = table.get(key, 1.0)
            table[key] = -value if isinstance(value, (int, float)) and not isinstance(value, bool) else [value, -1]
        return (section, key)
    if kind == "unknown":
        section, key = mutation[1], mutation[2]
        (data if section is None else data[section])[key] = 1
        return (section, key)
    data[mutation[1]] = mutation[2]
    return (None, mutation[1])


def check_scenario(mutation, counter):
    data = default_data()
    section, key = _mutate(data, mutation)
    try:
        text = dump_toml(data)
    except TypeError:
        counter["not writable as TOML"] += 1
        return
    path = pathlib.Path(SCRATCH.name) / "hostile.toml"
    path.write_text(text, encoding="utf-8")
    try:
        load_scenario(path)
    except ScenarioError as error:
        message = str(error)
        assert "\n" not in message and "\r" not in message, repr(message)
        assert message.startswith(f"{path}: "), message
        assert "expected" in message or "missing table" in message or "not valid TOML" in message, message
        shown = key if isinstance(key, str) and key.isprintable() and key.strip() == key else repr(key)
        named = shown in message or (section is not None and f"[{section}]" in message)
        assert named or any(c in message for c in CROSS_KEY), (mutation, message)
        counter["ScenarioError"] += 1
        return
    counter["loaded"] += 1


def test_scenario_mutations_give_one_line_errors():
    counter = run_property("scenarios", MUTATION, check_scenario)
    assert counter["ScenarioError"] > 0.5 * counter["cases"] and counter["loaded"] > 0


def _write(tmp_path, text, name="scenario.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _replaced(old, new):
    text = DEFAULT_TOML.read_text()
    assert old in text, old
    return text.replace(old, new)


# Every required key missing, with what was expected.
REQUIRED = [
    ("name = ", "name", "a string"),
    ("positions = ", "[landmarks] positions", "three points"),
    ("wheel_radius = ", "[robot] wheel_radius", "a positive number"),
    ("base_radius = ", "[robot] base_radius", "a positive number"),
    ("rate = 100.0", "[odometry] rate", "a positive number (Hz)"),
    ("noise_gain = 1e-5", "[odometry] noise_gain", "a non-negative number"),
    ("noise_floor = ", "[odometry] noise_floor", "a non-negative number"),
    ("rate = 8.0", "[sensor] rate", "a positive number (Hz)"),
    ("sigma = 1e-4", "[sensor] sigma", "a positive number (rad)"),
    ('type = "line"', "[trajectory] type", "one of line"),
    ("speed = 0.5", "[trajectory] speed", "a positive number"),
    ("start = [-2.5, -1.0]", "[trajectory] start", "a point [x, y]"),
    ("end = [2.5, 1.5]", "[trajectory] end", "a point [x, y]"),
    ("initial_sigma = ", "[filter] initial_sigma", "a list of 3 positive numbers"),
]


def _drop_line(starting):
    """The default scenario without its first line starting with ``starting``."""
    lines = DEFAULT_TOML.read_text().splitlines()
    matches = [i for i, line in enumerate(lines) if line.startswith(starting)]
    assert matches, starting
    del lines[matches[0]]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("line, key, expected", REQUIRED, ids=[r[1] for r in REQUIRED])
def test_missing_key_names_file_key_and_expectation(tmp_path, line, key, expected):
    path = _write(tmp_path, _drop_line(line))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: missing key, expected "), message
    assert expected in message and "\n" not in message


WRONG_VALUES = [
    ("rate = 100.0", "rate = -100.0", "[odometry] rate: expected a positive number, got -100.0"),
    ("rate = 8.0", "rate = -8.0", "[sensor] rate: expected a positive number, got -8.0"),
    ("rate = 8.0", "rate = 0", "[sensor] rate: expected a positive number, got 0"),
    ("speed = 0.5", "speed = -0.5", "[trajectory] speed: expected a positive number, got -0.5"),
    ("noise_gain = 1e-5", "noise_gain = -1e-5", "[odometry] noise_gain: expected a non-negative number"),
    ("sigma = 1e-4", "sigma = nan", "[sensor] sigma: expected a finite number, got nan"),
    ("sigma = 1e-4", "sigma = inf", "[sensor] sigma: expected a finite number, got inf"),
    ("sigma = 1e-4", 'sigma = "small"', "[sensor] sigma: expected a number, got 'small'"),
    ("sigma = 1e-4", "sigma = true", "[sensor] sigma: expected a number, got True"),
    ("sigma = 1e-4", "sigma = [1e-4]", "[sensor] sigma: expected a number, got [0.0001]"),
    ("sigma = 1e-4", "sigma = 1979-05-27", "[sensor] sigma: expected a number, got datetime.date(1979, 5, 27)"),
    ("seed = 1", "seed = -1", "seed: expected a non-negative number, got -1"),
    ("seed = 1", 'seed = "one"', "seed: expected a number, got 'one'"),
    ('name = "paper-room"', "name = 3", "name: expected a string, got 3"),
    ("start = [-2.5, -1.0]", "start = [-2.5]", "[trajectory] start: expected a point [x, y], got [-2.5]"),
    ("start = [-2.5, -1.0]", 'start = ["a", 1]', "[trajectory] start[0]: expected a number, got 'a'"),
    (
        "initial_sigma = [0.01, 0.01, 0.005]",
        "initial_sigma = [0.01, -0.01, 0.005]",
        "[filter] initial_sigma[1]: expected a positive number, got -0.01",
    ),
    (
        "wheel_radius_error = [0.0, 0.005, 0.0]",
        "wheel_radius_error = [0.0, -1.0, 0.0]",
        "[robot] wheel_radius_error: expected relative errors above -1",
    ),
    ('heading = "tangent"', 'heading = "north"', "[trajectory] heading: expected one of tangent, fixed"),
    ("seed = 1", "seed = 1\nduration = -5.0", "duration: expected a positive number, got -5.0"),
    ("seed = 1", "seed = 1\nduration = 1e9", "duration: expected a run of at most 1e+07 odometry ticks"),
    ("speed = 0.5", "speed = 1e-9", "[trajectory] speed: expected a run of at most 1e+07 odometry ticks"),
    (
        "seed = 1",
        "seed = 1\nduration = 99999999999999999999",
        "duration: expected a run of at most 1e+07 odometry ticks",
    ),
    ("sigma = 1e-4", "sigma = 1" + "0" * 400, "[sensor] sigma: expected a finite number, got 1000"),
    ("[robot]", '[robot]\n"bad\\nkey" = 1', "[robot] 'bad\\nkey': unknown key (expected one of: "),
    (
        "[sensor]",
        "[sensor]\nsigmaa = 2",
        "[sensor] sigmaa: unknown key (expected one of: field_of_view, initial_angle, mount, range, rate, "
        "reflector_radius, sigma, type)",
    ),
    ("[landmarks]", "landmarks = 3\n[other]", "[landmarks]: expected a table, got 3"),
    (
        "positions = [[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]]",
        "positions = [" + ", ".join(["[0.0, 1.0]"] * 500) + "]",
        "[landmarks] positions[1]: expected distinct landmarks, got [0.0, 1.0] twice (also [0])",
    ),
]


@pytest.mark.parametrize("old, new, message", WRONG_VALUES, ids=[w[2][:40] for w in WRONG_VALUES])
def test_wrong_values_name_file_key_and_expectation(tmp_path, old, new, message):
    path = _write(tmp_path, _replaced(old, new))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and message in text, text
    assert "\n" not in text and len(text) < 400, text


def test_files_that_are_not_toml_text(tmp_path):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b'name = "x"\n\xff\xfe\x00garbage')
    with pytest.raises(ScenarioError, match=r"binary.toml: not a UTF-8 text file \(byte 11\)"):
        load_scenario(binary)
    with pytest.raises(ScenarioError, match="cannot read the scenario"):
        load_scenario(tmp_path)  # a folder
    empty = _write(tmp_path, "", "empty.toml")
    with pytest.raises(ScenarioError, match=r"empty.toml: name: missing key, expected a string"):
        load_scenario(empty)
    broken = _write(tmp_path, 'name = "x\n[landmarks', "broken.toml")
    with pytest.raises(ScenarioError, match="broken.toml: not valid TOML") as info:
        load_scenario(broken)
    assert "\n" not in str(info.value)


def _simulate(args, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "anglestate.cli", "simulate", "--no-progress", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize("where", ["file", "under_file", "proc"])
def test_unwritable_output_folder_fails_before_any_work(tmp_path, where):
    blocker = tmp_path / "file"
    blocker.write_text("")
    output = {"file": blocker, "under_file": blocker / "a" / "b", "proc": pathlib.Path("/proc/anglestate-out")}[where]
    result = _simulate(["--runs", "500", "--output", str(output)], timeout=60)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"anglestate: cannot write to the output folder {output}: "), (
        result.stderr
    )
    assert result.stdout == ""  # no table: nothing ran


def test_cli_reports_a_too_long_run_in_one_line(tmp_path):
    path = _write(tmp_path, _replaced("seed = 1", "seed = 1\nduration = 1e12"))
    result = _simulate([str(path), "--output", str(tmp_path / "out")], timeout=60)
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "duration: expected a run of at most 1e+07 odometry ticks" in result.stderr


# ---- triangulation issues found by this suite, fixed -----------------------------------
# Each was a finite, wrong pose (or a wrong error) where the documentation promises a NaN
# row, a pose that reproduces the bearings, or a ValueError naming the argument; each was
# a strict xfail until fixed (the consistency flag and landmark clearance in
# derive/triangulation.py, the relative epsilon in runtime/triangulation.py).


def _acceptable(pose, values, landmarks, truth=None, tolerance=1e-6):
    """NaN, or a pose that reproduces the bearings (and the truth, if given)."""
    if np.isnan(pose).all():
        return True
    if not (np.isfinite(pose).all() and -np.pi < pose[2] <= np.pi):
        return False
    if truth is not None and np.abs(hc.pose_error_wrapped(pose, truth)).max() > tolerance:
        return False
    return np.abs(wrap_angle(bearings_from_pose(pose, landmarks) - values)).max() <= tolerance


def test_inconsistent_bearings_are_nan():
    """Fixed by the bearing-consistency flag of the generated triangulation (reliability +inf
    where a difference is reproduced only modulo pi): was a finite pose reproducing the
    bearings only modulo pi."""
    values = np.array([1.3, 0.2, -1.1])  # no pose sees LANDMARKS so; the result is inside the room
    pose = triangulate(values, LANDMARKS)
    assert _acceptable(pose, values, LANDMARKS), pose


def test_robot_on_a_large_flat_circle_is_nan():
    """Fixed with the consistency flag: was landmark 2's position (~100 m off) for a robot
    on the circle through a flat layout, |D| = 1.1e-9 > epsilon."""
    landmarks = np.array(
        [
            [-0.15526665519057659, -3.616679642089329],
            [-7.330623267227761, 1.5498990595904125],
            [-8.850373432615552, 2.6488222599017774],
        ]
    )
    truth = np.array([77.3740843624164, -57.20100563577216, 0.0])
    values = bearings_from_pose(truth, landmarks)
    pose = triangulate(values, landmarks)
    assert _acceptable(pose, values, landmarks, truth), pose


def test_robot_near_the_circle_of_a_huge_layout_is_nan():
    """Fixed by the relative epsilon (|D| <= epsilon·ℓ²): |D| scales with the layout's size
    squared, and with an absolute threshold a robot 1e-12 (relative) off the circle through
    a 1e6 m layout (|D| = 1.5e-4) got landmark 2's position, 8.5e5 m off."""
    landmarks = np.array(
        [
            [124081.6337645716, -809983.2318738182],
            [122522.8618673455, -148468.24597907803],
            [-409863.4423961762, -960852.909468114],
        ]
    )
    truth = np.array([-7.291864430109448e05, -3.018806719723691e05, 8.202515811895057e-01])
    values = bearings_from_pose(truth, landmarks)
    pose = triangulate(values, landmarks)
    assert _acceptable(pose, values, landmarks, truth, tolerance=1.0), pose


def test_known_heading_near_landmark_1_is_accurate():
    worst = 0.0
    rng = np.random.default_rng(3)
    for _ in range(200):
        angle = rng.uniform(0, 2 * np.pi)
        truth = np.array([*(LANDMARKS[0] + 1e-7 * np.array([np.cos(angle), np.sin(angle)])), 0.4])
        pose = triangulate(bearings_from_pose(truth, LANDMARKS), LANDMARKS)
        worst = max(worst, abs(float(wrap_angle(pose[2] - truth[2]))))
    assert worst < 1e-6, worst


def test_known_huge_bearing_is_nan():
    values = bearings_from_pose([0.1, 0.2, 0.3], LANDMARKS)
    values[0] += 1e17
    pose = triangulate(values, LANDMARKS)
    assert np.isnan(pose).all(), pose


def test_robot_on_the_line_of_collinear_landmarks_is_nan():
    """Fixed with the consistency flag: was a pose 1e16 m away for a robot on the line
    through (nearly) collinear landmarks, |D| ~ 10."""
    landmarks = np.array(
        [
            [3.108692506825181, -4.0421311298041225],
            [3.7526313773387567, -2.6439097709940134],
            [7.212345683781637, 4.868366098905273],
        ]
    )
    values = np.array([-2.1844806403253973, 0.9571120132643958, 0.9571120132643955])
    pose = triangulate(values, landmarks)
    assert _acceptable(
        pose, values, landmarks, np.array([3.465785403013673, -3.2667548675637392, 0.182098788959149]), tolerance=1.0
    ), pose


def test_broadcast_mismatch_names_the_arguments():
    with pytest.raises(ValueError) as info:
        triangulate(np.zeros((2, 3)), np.zeros((3, 3, 2)))
    assert "bearings" in str(info.value) and "landmarks" in str(info.value), str(info.value)


def test_sigma_none_is_a_value_error():
    values = bearings_from_pose([0.1, 0.2, 0.3], LANDMARKS)
    for function in (pose_covariance, pose_bias):
        with pytest.raises(ValueError, match="sigma"):
            function(values, LANDMARKS, None)


def test_known_wrap_angle_stays_in_the_documented_interval():
    angles = np.pi + 2 * np.pi * np.arange(1, 200)
    wrapped = wrap_angle(angles)
    assert ((wrapped > -np.pi) & (wrapped <= np.pi)).all(), wrapped[wrapped > np.pi][:3] - np.pi


def test_tangent_circles_do_not_give_a_landmark():
    """Fixed with the landmark clearance of the consistency terms: bearings whose two
    circles through a landmark are tangent (two equal, or π apart, with the third from
    elsewhere) gave that landmark's position to rounding, where its bearing is undefined."""
    snapped = []
    for layout, robot, mode in itertools.product(hc.LAYOUTS, hc.ROBOTS, ("exact_zero_diffs", "exact_pi_diff")):
        for seed in range(4):
            with np.errstate(all="ignore"):
                landmarks, values, truth, _ = hc.make_case(layout, robot, mode, seed)
            pose = triangulate(values, landmarks)
            if truth is None and np.isfinite(pose).all():
                gap = np.hypot(*(landmarks - pose[:2]).T).min() / np.sqrt(layout_scale(landmarks))
                if gap <= 1e-12:
                    snapped.append((layout, robot, mode, seed, float(gap)))
    assert not snapped, snapped
