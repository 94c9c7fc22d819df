"""Smoke test of the benchmark suite (bench/): the quick run on tiny sizes produces every
group's rows and a JSON file with the documented schema. No timing is asserted: speed is
measured by `anglestate bench`, never in unit tests."""

import argparse
import json
import math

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
        "C O2 anglestate_triangulate",
        "C O2 anglestate_triangulate_kernel",
        "C O2 anglestate_triangulate_with_jacobian",
        "C O2 angular_ekf_predict_update",
    ):
        assert name in names, name
    rows = {row["name"]: row for row in document["rows"]}
    assert rows["C O2 total_reference"]["ratio"] == 1.0
    assert rows["numpy total_numpy"]["ratio"] == 1.0
    assert rows["plan room, 1 worker"]["ratio"] == 1.0 and rows["plan room, 2 workers"]["median"] > 0


def test_plain_numpy_total_matches_the_runtime():
    from anglestate import runtime

    bearings, landmarks, poses = inputs.pierlot_inputs(2000, seed=3)
    total = numpy_total.total_numpy(bearings, landmarks)
    ours = runtime.triangulate(bearings, landmarks)
    good = inputs.np.isfinite(ours).all(axis=1) & (runtime.reliability(bearings, landmarks) < 1e3)
    assert good.mean() > 0.9
    error = runtime.wrap_angle(total[good] - ours[good])
    assert float(inputs.np.abs(error).max()) < 1e-6
