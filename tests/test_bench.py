"""Smoke test of the benchmark suite (bench/): the quick run on tiny sizes produces every
group's rows and a JSON file with the documented schema. No timing is asserted: speed is
measured by `anglestate bench`, never in unit tests."""

import argparse
import json
import math

import numpy as np
import pytest

from anglestate import bench
from anglestate.bench import c_bench, inputs, numpy_total
from anglestate.bench.timing import REQUIRED_KEYS

TINY = dict(
    c_n=500,
    c_passes=1,
    c_flags=("O2",),
    numpy_n=500,
    numpy_rounds=1,
    py_steps=4,
    py_rounds=1,
    cfilter_steps=100,
    cfilter_passes=1,
    generate_rounds=1,
    generate_baseline=False,  # the generate rows without the baseline's cold run (bench/generate_bench.py)
    memory_n=500,
    localize_seconds=3.0,
    localize_rounds=1,
    simulate_rounds=1,
    simulate_arguments=["--runs", "1"],
    plan_site="room",
    plan_rounds=1,
)


@pytest.fixture(scope="module")
def document(tmp_path_factory):
    path = tmp_path_factory.mktemp("bench") / "bench.json"
    parser = bench.add_arguments(argparse.ArgumentParser())
    args = parser.parse_args(["--quick", "--output", str(path)])
    args.sizes = TINY
    assert bench.run(args) == 0
    return json.loads(path.read_text())


def test_json_schema(document):
    assert set(document) == {"meta", "rows"}
    assert document["meta"]["quick"] is True
    names = [row["name"] for row in document["rows"]]
    assert len(names) == len(set(names))
    for row in document["rows"]:
        for key in REQUIRED_KEYS:
            assert key in row, (row["name"], key)
        assert isinstance(row["name"], str) and isinstance(row["unit"], str)
        for key in ("median", "min", "max"):
            assert isinstance(row[key], float)
        if not math.isnan(row["median"]):
            assert row["min"] <= row["median"] <= row["max"], row["name"]
        assert row["ratio"] is None or isinstance(row["ratio"], float)
        assert row["goal_met"] in (None, True, False)


def test_every_group_reports(document):
    names = [row["name"] for row in document["rows"]]
    expected = [
        "numpy total_numpy",
        "numpy total_numpy_chunked",
        "numpy triangulate",
        "numpy triangulate_with_jacobian",
        "numpy pose_covariance",
        "numpy triangulate peak memory",
        "python PoseEKF predict+update",
        "python AngularStateEKF predict+update",
        "localize pose (python)",
        "localize angular (python) anchor: the filter alone",
        "smooth: RTS pass",
        "smooth: position RMSE, RTS",
        "smooth: GTSAM LM batch (same steps)",
        "simulate (all cores)",
        "simulate --jobs 1",
        "plan room, 1 worker",
        "plan room, 2 workers",
        "generate (in process)",
        "ops triangulation.triangulate after CSE",
        "ops model pose: anglestate",
        "ops model pose: casadi",
        "ops model pose: symforce",
    ]
    for name in expected:
        assert name in names, name
    try:
        c_bench.compiler()
    except c_bench.Unavailable:
        from cbuild import missing

        missing("no C compiler: the C rows of the benchmark are not checked")
    for name in (
        "C O2 total_reference",
        "C O2 total_reference_anglestate_trig",
        "C O2 anglestate_triangulate",
        "C O2 anglestate_triangulate_kernel",
        "C O2 anglestate_triangulate_with_jacobian",
        "C O2 angular_ekf_predict_update",
    ):
        assert name in names, name
    rows = {row["name"]: row for row in document["rows"]}
    assert rows["C O2 total_reference_anglestate_trig"]["ratio"] == 1.0
    assert rows["C O2 anglestate_triangulate"]["baseline"] == "C O2 total_reference_anglestate_trig"
    assert rows["numpy total_numpy_chunked"]["ratio"] == 1.0
    assert rows["plan room, 1 worker"]["ratio"] == 1.0 and rows["plan room, 2 workers"]["median"] > 0


def test_plain_numpy_total_matches_the_runtime():
    from anglestate import runtime

    bearings, landmarks, poses = inputs.pierlot_inputs(2000, seed=3)
    total = numpy_total.total_numpy(bearings, landmarks)
    chunked = numpy_total.total_numpy_chunked(bearings, landmarks, chunk=300)  # a short last chunk too
    assert np.array_equal(chunked, total, equal_nan=True)  # the same operations, the same bits
    ours = runtime.triangulate(bearings, landmarks)
    good = inputs.np.isfinite(ours).all(axis=1) & (runtime.reliability(bearings, landmarks) < 1e3)
    assert good.mean() > 0.9
    error = runtime.wrap_angle(total[good] - ours[good])
    assert float(inputs.np.abs(error).max()) < 1e-6


def test_total_with_anglestate_trigonometry_is_the_same_total(tmp_path):
    """The C anchor with the generated trigonometry (bench/c/total_reference_trig.c) is the
    libm ToTal to rounding: only the sin, cos and atan2 differ (each within 4.5e-16 of exact)."""
    import ctypes

    from cbuild import BENCH_C, build_shared, compiler, missing

    if compiler() is None:
        missing("no C compiler: the C ToTal anchors are not compared")
    lib = build_shared([BENCH_C / "total_reference.c", BENCH_C / "total_reference_trig.c"], tmp_path)
    bearings, landmarks, _ = inputs.pierlot_inputs(2000, seed=5)
    lm = (ctypes.c_double * 6)(*landmarks.ravel())
    worst = 0.0
    for row in bearings:
        b = (ctypes.c_double * 3)(*row)
        libm, trig = (ctypes.c_double * 3)(), (ctypes.c_double * 3)()
        assert lib.total_reference(b, lm, libm) == lib.total_reference_anglestate_trig(b, lm, trig)
        a, c = np.array(libm[:]), np.array(trig[:])
        if np.isfinite(a).all() and np.hypot(*a[:2]) < 10:  # away from the clamped cot's far poses
            worst = max(worst, float(np.max(np.abs(a - c) / np.maximum(1.0, np.abs(a)))))
    assert worst < 1e-12, worst  # 8.9e-14 measured: the trigonometry's 4.5e-16 times the conditioning


def test_filterpy_anchors_run_the_same_filters():
    """The filterpy anchors (bench/filter_anchors.py) are like for like: on the bench's run
    they end where the Python filters end, pose and covariance to rounding, so the same
    models, inputs and noise are timed."""
    pytest.importorskip("filterpy")
    from anglestate.bench import filter_anchors
    from anglestate.runtime import AngularStateEKF, PoseEKF

    run = inputs.FilterRun(200)
    pose = filter_anchors.pose_ekf(run)()
    angular = filter_anchors.angular_ekf(run)()
    ours = run.run(lambda *a, **k: PoseEKF(*a, **k, backend="python"))
    theirs = run.run(lambda *a, **k: AngularStateEKF(*a, **k, backend="python"))
    for state, covariance, ekf in (
        (pose.x[:, 0], pose.P, ours),
        (angular.pose, np.reshape(angular.pose_covariance, (3, 3)), theirs),
    ):
        assert np.abs(np.asarray(state) - ekf.pose).max() < 1e-12
        scale = np.abs(ekf.pose_covariance).max()
        assert np.abs(covariance - ekf.pose_covariance).max() < 1e-12 * scale
