"""The in-place NumPy kernels (derive/in_place.py): bit-identical to the expression
kernels on hostile rows, the lowering keeps Python's evaluation order, and the runtime
gives the same numbers whichever kernel it picks."""

import importlib

import numpy as np
import pytest
import sympy as sp

from anglestate.derive import in_place, metrics
from anglestate.derive.codegen import Argument, Compared, PrintedFunction, Spec, output
from anglestate.generated.py import registry
from anglestate.runtime import triangulation as rt
from anglestate.verify import spec_checks

KERNELS = sorted(name for name, f in registry.FUNCTIONS.items() if f.in_place is not None)
"""Every function whose spec declares an in-place kernel (the registry)."""

TRIANGULATION = [name for name in KERNELS if registry.FUNCTIONS[name].module == "triangulation"]
"""Those of the triangulation module: bearings and landmarks first, then noise σs."""


def _bits(a):
    """The bit patterns, with every NaN made one NaN."""
    a = np.where(np.isnan(a), np.nan, a)
    return a.view(np.int64)


def _hostile_rows(rng, n):
    bearings = rng.uniform(-7, 7, (n, 3))
    bearings[1::97, 1] = 3e6  # a large difference
    bearings[2::101, 0] = np.inf
    bearings[3::7] = bearings[3::7].round(1)  # repeated values: exact 0 differences
    bearings[4::11, 1] = bearings[4::11, 0] + np.pi  # differences of π: the tangent's pole
    bearings[5::13] = [np.pi, -np.pi, np.pi]  # headings on the wrap's boundary
    bearings[::50] = np.nan
    return bearings


@pytest.mark.parametrize("name", TRIANGULATION)
@pytest.mark.parametrize("per_row", [False, True], ids=["shared landmarks", "per-row landmarks"])
def test_in_place_kernel_is_bit_identical_to_the_expression_kernel(name, per_row):
    rng = np.random.default_rng(5)
    n = 3000
    bearings = _hostile_rows(rng, n)
    landmarks = rng.uniform(-5, 5, (n, 6) if per_row else (6,))
    # every input after the bearings and the landmarks is a noise σ
    extra = tuple(rng.uniform(0.001, 0.02, (n, a.size)) for a in registry.FUNCTIONS[name].inputs[2:])
    with np.errstate(all="ignore"):
        expected = registry.kernel(name)(bearings, landmarks, *extra)
        into, workspace = registry.in_place_kernel(name)
        out = tuple(np.full(e.shape, 7.0) for e in expected)
        work = workspace(n + 10)  # views of a larger workspace
        got = into(bearings, landmarks, *extra, out=out, work=tuple(w[:n] for w in work))
    assert got is out
    for e, g in zip(expected, got):
        assert np.array_equal(_bits(e), _bits(g))
    assert np.isnan(got[0][::50]).all() and np.isfinite(got[0][6::50]).any()


@pytest.mark.parametrize("name", sorted(set(KERNELS) - set(TRIANGULATION)))
def test_in_place_kernel_is_bit_identical_on_its_domain(name):
    """The other in-place kernels (one bearing's normal-equation terms) on their spec's
    domain, with NaN rows and rows whose landmark sits on the sensor (0/0), against the
    expression kernel; its row input as rows, the others per row."""
    spec = spec_checks.specs()[name]
    inputs = spec_checks.sample(spec, np.random.default_rng(3), 3000)
    row = [a.name for a in spec.inputs].index(spec.in_place)
    inputs[row][::50] = np.nan
    if spec.inputs[0].name == "sensor_pose":  # no offset: the landmark on the sensor
        inputs[1][7::61] = inputs[0][7::61, :2]
    with np.errstate(all="ignore"):
        expected = registry.kernel(name)(*inputs)
        into, workspace = registry.in_place_kernel(name)
        out = tuple(np.full(e.shape, 7.0) for e in expected)
        got = into(*inputs, out=out, work=tuple(w[:3000] for w in workspace(3010)))
    assert got is out
    for e, g in zip(expected, got):
        assert np.array_equal(_bits(e), _bits(g))
    assert np.isnan(got[0][::50]).all() and np.isfinite(got[0][1::50]).all()


def test_workspace_counts_and_calls_are_published():
    for name in KERNELS:
        module = importlib.import_module(f"anglestate.generated.py.{registry.FUNCTIONS[name].module}")
        floats, bools = module.WORKSPACE[name]
        assert len(registry.in_place_kernel(name)[1](4)) == floats + bools
        assert 0 < floats < 60  # reused buffers, far fewer than the operations


def test_runtime_in_place_batches_match_row_by_row(monkeypatch):
    """Batches of IN_PLACE_ROWS rows and more take the in-place kernels, single rows the
    expression kernels: the same bits, across chunk boundaries and a short last chunk."""
    monkeypatch.setattr(rt, "CHUNK", 96)
    rng = np.random.default_rng(2)
    n = 3 * 96 + 17
    assert n >= rt.IN_PLACE_ROWS
    bearings = _hostile_rows(rng, n)
    landmarks = [[0.0, 0.0], [4.0, 0.5], [1.0, 3.0]]
    for function, extra in (
        (rt.triangulate, ()),
        (rt.triangulate_with_jacobian, ()),
        (rt.pose_covariance, (0.01,)),
        (rt.pose_bias, ([0.01, 0.02, 0.005],)),
    ):
        batched = function(bearings, landmarks, *extra)
        batched = batched if isinstance(batched, tuple) else (batched,)
        for k in range(0, n, 7):
            single = function(bearings[k], landmarks, *extra)
            for b, s in zip(batched, single if isinstance(single, tuple) else (single,)):
                assert np.array_equal(_bits(b[k]), _bits(s)), (function.__name__, k)


def test_shared_bearings_with_per_row_landmarks_use_the_in_place_kernel():
    rng = np.random.default_rng(4)
    landmarks = rng.uniform(-5, 5, (200, 3, 2))
    bearings = np.array([0.3, 2.0, -2.1])
    batched = rt.triangulate(bearings, landmarks)
    assert batched.shape == (200, 3)
    for k in (0, 99, 199):
        assert np.array_equal(_bits(batched[k]), _bits(rt.triangulate(bearings, landmarks[k])))


def _printed(statements, codes):
    """A PrintedFunction of hand-written NumPy statements over the row input a (3,) and the
    shared input c (2,), with one output y (len(codes),)."""
    a, c = Argument("a", (3,), "rows"), Argument("c", (2,), "shared")
    y = output("y", (len(codes),), "result", sp.Matrix([0] * len(codes)))
    # the lowering reads the inputs only; every spec declares its verification, this one
    # (never generated, never verified) a zero reference for its zero output
    spec = Spec(
        "f",
        "test",
        (a, c),
        (y,),
        reference=lambda a, c: {"y": np.zeros(len(codes))},
        compared=(Compared("y", "zero", metrics.ABSOLUTE, 1e-15),),
        domain=lambda rng, n: {"a": rng.uniform(0.1, 3, (n, 3)), "c": rng.uniform(0.1, 3, (n, 2))},
    )
    used = [(a, [(0, "a_0"), (1, "a_1"), (2, "a_2")]), (c, [(0, "c_0"), (1, "c_1")])]
    return PrintedFunction(spec, statements, [(y.argument, codes)], used, 0, 0)


def _run(lowered, a, c, size):
    """Execute the lowered body as the template would; returns y (rows, size)."""
    rows = len(a)
    work = [np.empty(rows) for _ in range(lowered.buffers["float"])] + [
        np.empty(rows, dtype=bool) for _ in range(lowered.buffers["bool"])
    ]
    y = np.empty((rows, size))
    namespace = {"np": np, "a": a, "c": c, "out_y": y, **dict(zip(lowered.names, work))}
    for line in [f"{name} = {code}" for name, code in lowered.plain] + lowered.calls:
        exec(line, namespace)  # noqa: S102 (the code under test)
    return y


def test_lowering_keeps_the_evaluation_order_and_reuses_buffers():
    """a*b*c and a*(b*c) round differently; the lowered code must round as Python does."""
    statements = [
        ("t0", "a_0*a_1*a_2"),
        ("t1", "a_0*(a_1*a_2)"),
        ("t2", "c_0 + c_1*2.0"),
        ("t3", "-t0 + t1/t2 - np.abs(a_2 - t2)"),
    ]
    lowered = in_place.lower(_printed(statements, ["t0", "t1", "t3", "t2", "t0 - t1"]), "a")
    rng = np.random.default_rng(0)
    a, c = rng.uniform(0.1, 3, (1000, 3)), np.array([0.3, 0.7])
    y = _run(lowered, a, c, 5)
    a_0, a_1, a_2 = a[:, 0], a[:, 1], a[:, 2]
    t0, t1, t2 = a_0 * a_1 * a_2, a_0 * (a_1 * a_2), c[0] + c[1] * 2.0
    t3 = -t0 + t1 / t2 - np.abs(a_2 - t2)
    for k, expected in enumerate([t0, t1, t3, np.broadcast_to(t2, (1000,)), t0 - t1]):
        assert np.array_equal(y[:, k], expected), k
    assert (y[:, 4] != 0).any()  # the two orders do round differently here
    assert ("t2", "c_0 + c_1*2.0") in lowered.plain  # row-independent: evaluated once
    assert lowered.buffers["float"] < 8


def test_lowering_refuses_what_it_does_not_know():
    with pytest.raises(NotImplementedError, match="no rule for np.exp"):
        in_place.lower(_printed([("t0", "np.exp(a_0)")], ["t0"]), "a")


def test_bearings_beyond_max_angle_make_only_their_rows_nan(monkeypatch):
    """The MAX_ANGLE refusal runs per chunk: a huge bearing in one chunk leaves the others'
    rows alone, and shared huge bearings make every row NaN."""
    monkeypatch.setattr(rt, "CHUNK", 16)
    landmarks = np.array([[0.0, 0.0], [4.0, 0.5], [1.0, 3.0]])
    rng = np.random.default_rng(8)
    poses = np.column_stack([rng.uniform(0.5, 2.5, 40), rng.uniform(0.5, 2.0, 40), rng.uniform(-3, 3, 40)])
    bearings = rt.bearings_from_pose(poses, np.broadcast_to(landmarks, (40, 3, 2)))
    bearings[[3, 20], 1] = [2 * rt.MAX_ANGLE, -2 * rt.MAX_ANGLE]
    result = rt.triangulate(bearings, landmarks)
    assert np.isnan(result[[3, 20]]).all()
    good = np.setdiff1d(np.arange(40), [3, 20])
    np.testing.assert_allclose(result[good], poses[good], atol=1e-9)
    assert np.isnan(rt.triangulate(bearings[3], np.broadcast_to(landmarks, (40, 3, 2)))).all()
    assert np.isnan(rt.reliability(bearings[20], landmarks))


def test_kept_reliability_has_the_batch_shape():
    """_evaluate(..., keep_reliability=True) (the errormap's pass): the kernel's reliability
    per row, shaped like the batch, next to the NaN-marked poses."""
    landmarks = np.array([[0.0, 0.0], [4.0, 0.5], [1.0, 3.0]])
    rng = np.random.default_rng(9)
    poses = np.stack([rng.uniform(0.5, 2.5, (3, 4)), rng.uniform(0.5, 2.0, (3, 4)), rng.uniform(-3, 3, (3, 4))], -1)
    bearings = rt.bearings_from_pose(poses, np.broadcast_to(landmarks, (3, 4, 3, 2)))
    rows, batch, epsilon = rt._prepare(
        "triangulate", {"bearings": bearings, "landmarks": landmarks}, rt.DEFAULT_EPSILON
    )
    pose, reliability = rt._evaluate("triangulate", rows, batch, epsilon, keep_reliability=True)
    assert pose.shape == (3, 4, 3) and reliability.shape == (3, 4)
    assert np.array_equal(_bits(pose), _bits(rt.triangulate(bearings, landmarks)))
    assert np.array_equal(_bits(reliability), _bits(rt.reliability(bearings, landmarks)))
