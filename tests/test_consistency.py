"""Consistency tools: χ² distribution against scipy, NEES/NIS against explicit formulas."""

import numpy as np
import pytest
from scipy import stats

from anglestate.runtime import consistency as cs

DOFS = (1, 2, 3, 10, 300, 3000)
PROBABILITIES = (1e-9, 1e-6, 1e-3, 0.025, 0.05, 0.3, 0.5, 0.7, 0.95, 0.975, 0.999, 1 - 1e-6, 1 - 1e-9)
RTOL = 1e-10


def _spd(rng, shape, n):
    a = rng.normal(size=shape + (n, n))
    return a @ np.swapaxes(a, -1, -2) + 0.1 * np.eye(n)


@pytest.mark.parametrize("dof", DOFS)
def test_chi2_quantile_and_cdf_match_scipy(dof):
    for p in PROBABILITIES:
        x = cs.chi2_quantile(p, dof)
        reference = stats.chi2.ppf(p, dof)
        assert abs(x - reference) <= RTOL * reference, (dof, p, x, reference)
        # The cdf and the sf at scipy's quantile, each relative to itself (tails included).
        assert abs(cs.chi2_cdf(reference, dof) - stats.chi2.cdf(reference, dof)) <= RTOL * stats.chi2.cdf(
            reference, dof
        )
        assert abs(cs.chi2_sf(reference, dof) - stats.chi2.sf(reference, dof)) <= RTOL * stats.chi2.sf(reference, dof)


@pytest.mark.parametrize("dof", [3000, 10000])
def test_chi2_large_dof_keeps_full_precision(dof):
    # The prefactor xᵃe⁻ˣ/Γ(a) is formed around x = a; the naive a·ln x − x − lnΓ(a)
    # cancels ~1e4-sized terms and loses ~1e-11 here (it would fail this tolerance).
    x = stats.chi2.ppf(PROBABILITIES, dof)
    np.testing.assert_allclose(cs.chi2_cdf(x, dof), stats.chi2.cdf(x, dof), rtol=5e-13, atol=0)
    np.testing.assert_allclose(cs.chi2_sf(x, dof), stats.chi2.sf(x, dof), rtol=5e-13, atol=0)


def test_chi2_random_grid_and_broadcasting():
    rng = np.random.default_rng(7)
    dof = np.exp(rng.uniform(np.log(0.5), np.log(10000), 300))
    p = np.exp(rng.uniform(np.log(1e-9), np.log(0.5), 300))
    p = np.where(rng.random(300) < 0.5, p, 1 - p)
    x = cs.chi2_quantile(p, dof)
    assert x.shape == (300,)
    np.testing.assert_allclose(x, stats.chi2.ppf(p, dof), rtol=RTOL, atol=0)
    xs = stats.chi2.ppf(p, dof) * np.exp(rng.normal(0, 0.2, 300))
    np.testing.assert_allclose(cs.chi2_cdf(xs, dof), stats.chi2.cdf(xs, dof), rtol=RTOL, atol=0)
    np.testing.assert_allclose(cs.chi2_sf(xs, dof), stats.chi2.sf(xs, dof), rtol=RTOL, atol=0)
    grid = cs.chi2_cdf(np.array([[1.0], [2.0]]), np.array([1, 2, 3]))
    assert grid.shape == (2, 3)
    np.testing.assert_allclose(grid, stats.chi2.cdf([[1.0], [2.0]], [1, 2, 3]), rtol=RTOL)


def test_chi2_special_values():
    assert cs.chi2_cdf(0.0, 3) == 0.0
    assert cs.chi2_cdf(-1.0, 3) == 0.0
    assert cs.chi2_cdf(np.inf, 3) == 1.0
    assert cs.chi2_sf(np.inf, 3) == 0.0
    assert np.isnan(cs.chi2_cdf(np.nan, 3))
    assert isinstance(cs.chi2_cdf(1.0, 1), float)
    # Closed forms: k = 2 is exponential, k = 1 is erf.
    assert cs.chi2_cdf(3.0, 2) == pytest.approx(1 - np.exp(-1.5), rel=1e-14)
    assert cs.chi2_quantile(0.5, 2) == pytest.approx(2 * np.log(2), rel=1e-14)


@pytest.mark.parametrize("p", [0.0, 1.0, -0.1, 1.5, np.nan, np.inf])
def test_chi2_quantile_refuses_bad_probability(p):
    with pytest.raises(ValueError, match="probability"):
        cs.chi2_quantile(p, 3)
    with pytest.raises(ValueError, match="probability"):
        cs.nees_bounds(10, 3, p)


@pytest.mark.parametrize("dof", [0, -1, np.nan, np.inf, "three"])
def test_chi2_refuses_bad_dof(dof):
    for function, first in ((cs.chi2_quantile, 0.5), (cs.chi2_cdf, 1.0), (cs.chi2_sf, 1.0)):
        with pytest.raises(ValueError, match="dof"):
            function(first, dof)
    with pytest.raises(ValueError, match="dof"):
        cs.nees_bounds(10, dof)


def test_nees_matches_explicit_formula():
    rng = np.random.default_rng(1)
    for n in (1, 3, 5):
        covariance = _spd(rng, (4, 6), n)
        error = rng.normal(size=(4, 6, n))
        expected = np.array([[e @ np.linalg.inv(p) @ e for e, p in zip(er, pr)] for er, pr in zip(error, covariance)])
        np.testing.assert_allclose(cs.nees(error, covariance), expected, rtol=1e-12)
    # One covariance shared by a batch, and a single row giving a float.
    p = _spd(rng, (), 3)
    e = rng.normal(size=(10, 3))
    np.testing.assert_allclose(cs.nees(e, p), np.einsum("bi,ij,bj->b", e, np.linalg.inv(p), e), rtol=1e-12)
    single = cs.nees(e[0], p)
    assert isinstance(single, float)
    assert single == pytest.approx(e[0] @ np.linalg.solve(p, e[0]), rel=1e-12)


def test_nees_is_chi2_distributed():
    rng = np.random.default_rng(2)
    p = _spd(rng, (), 3)
    errors = rng.multivariate_normal(np.zeros(3), p, size=20000)
    values = cs.nees(errors, p)
    assert values.mean() == pytest.approx(3.0, abs=0.1)
    single = (cs.chi2_quantile(0.025, 3), cs.chi2_quantile(0.975, 3))
    assert cs.fraction_inside(values, single) == pytest.approx(0.95, abs=0.01)
    # Averages over 25 runs fall inside the Monte Carlo bounds ~95% of the time.
    averages = values.reshape(800, 25).mean(axis=1)
    assert cs.fraction_inside(averages, cs.nees_bounds(25, 3)) == pytest.approx(0.95, abs=0.03)
    # An overconfident filter (covariance halved) fails them.
    assert cs.fraction_inside(cs.nees(errors, p / 2).reshape(800, 25).mean(axis=1), cs.nees_bounds(25, 3)) < 0.05


def test_pose_nees_wraps_the_heading():
    p = np.diag([0.01, 0.01, 0.001])
    truth = np.array([1.0, 2.0, np.pi - 5e-4])
    estimate = np.array([1.0, 2.0, -np.pi + 5e-4])  # 1e-3 rad away across ±π
    assert estimate[2] - truth[2] == pytest.approx(-(2 * np.pi - 1e-3))
    wrapped = cs.pose_nees(estimate, truth, p)
    assert wrapped == pytest.approx(1e-6 / 0.001, rel=1e-6)  # (1e-3)²/σ² = 1e-3
    assert cs.nees(estimate - truth, p) > 3e4  # the unwrapped NEES filterpy would report
    # Batch: 2π-shifted headings give the same NEES; x, y are never wrapped.
    rng = np.random.default_rng(3)
    truths = rng.normal(size=(50, 3))
    estimates = truths + rng.normal(scale=0.1, size=(50, 3))
    shifted = estimates + np.array([0, 0, 2 * np.pi]) * rng.integers(-3, 4, size=(50, 1))
    np.testing.assert_allclose(cs.pose_nees(shifted, truths, p), cs.nees(estimates - truths, p), rtol=1e-9)
    far = np.array([1.0 + 2 * np.pi, 2.0, truth[2]])
    assert cs.pose_nees(far, truth, p) == pytest.approx((2 * np.pi) ** 2 / 0.01)


def test_nis_vector_and_scalar():
    rng = np.random.default_rng(4)
    s = _spd(rng, (7,), 2)
    nu = rng.normal(size=(7, 2))
    np.testing.assert_allclose(cs.nis(nu, s), cs.nees(nu, s), rtol=1e-14)
    np.testing.assert_allclose(cs.nis(nu, s), [v @ np.linalg.solve(m, v) for v, m in zip(nu, s)], rtol=1e-12)
    assert cs.nis(0.3, 0.04) == pytest.approx(2.25)
    assert isinstance(cs.nis(0.3, 0.04), float)
    np.testing.assert_allclose(cs.nis([0.1, -0.2, 0.3], [0.01, 0.04, 0.09]), [1.0, 1.0, 1.0])
    np.testing.assert_allclose(cs.nis([0.1, -0.2], 0.01), [1.0, 4.0])
    with pytest.raises(ValueError, match="innovation_covariance"):
        cs.nis(0.3, 0.0)
    with pytest.raises(ValueError, match="innovation_covariance"):
        cs.nis(0.3, -1.0)
    with pytest.raises(ValueError, match="innovation"):
        cs.nis(np.nan, 1.0)


def test_nis_of_one_innovation_vector_is_the_vector_form():
    """A single innovation (m,) with its (m, m) covariance is the vector form νᵀS⁻¹ν, a
    float like the scalar form's ν²/S (by hand: 1²/2 + 2²/4 = 1.5; 0.3²/0.04 = 2.25)."""
    value = cs.nis([1.0, 2.0], [[2.0, 0.0], [0.0, 4.0]])
    assert value == pytest.approx(1.5) and type(value) is float
    correlated = np.array([[2.0, 1.0], [1.0, 2.0]])  # S⁻¹ = [[2, -1], [-1, 2]] / 3: (2 - 2 - 2 + 8) / 3
    assert cs.nis([1.0, 2.0], correlated) == pytest.approx(2.0)
    assert type(cs.nis(0.3, 0.04)) is float
    np.testing.assert_allclose(cs.nis([[1.0, 2.0]], [[2.0, 0.0], [0.0, 4.0]]), [1.5])


@pytest.mark.parametrize(
    "innovation, covariance, message",
    [
        ("a", 1.0, r"^innovation must hold real numbers"),
        (1.0, "a", r"^innovation_covariance must hold real numbers"),
        ([np.nan, 1.0], np.eye(2), r"^innovation must be finite"),  # the vector form
        ([1.0, 1.0], [[1.0, 2.0], [0.0, 1.0]], r"^innovation_covariance must be symmetric"),
        ([1.0, 1.0], [[1.0, np.inf], [np.inf, 1.0]], r"^innovation_covariance must be finite"),
        (np.nan, 1.0, r"^innovation must be finite"),  # the scalar form
        (1.0, np.inf, r"^innovation_covariance must be finite"),
        (1.0, [2.0, 0.5, -3.0, 0.0], r"^innovation_covariance must be positive, got \S*-3\.0"),  # the first one
        ([1.0, 2.0, 3.0], [1.0, 2.0], r"^innovation \(3,\) and innovation_covariance \(2,\) do not broadcast"),
    ],
)
def test_nis_refusals_name_the_argument(innovation, covariance, message):
    with pytest.raises(ValueError, match=message):
        cs.nis(innovation, covariance)


def test_nees_bounds_match_scipy():
    for runs, dof, p in ((1, 3, 0.95), (50, 3, 0.95), (100, 2, 0.99), (1000, 1, 0.9), (30, 10, 0.95)):
        low, high = cs.nees_bounds(runs, dof, p)
        assert low == pytest.approx(stats.chi2.ppf((1 - p) / 2, runs * dof) / runs, rel=RTOL)
        assert high == pytest.approx(stats.chi2.ppf((1 + p) / 2, runs * dof) / runs, rel=RTOL)
        assert low < dof < high
    for runs in (0, -3, 2.5, True, "10"):
        with pytest.raises(ValueError, match="runs"):
            cs.nees_bounds(runs, 3)


def test_fraction_inside():
    assert cs.fraction_inside([1, 2, 3, 4], (2, 3)) == 0.5
    assert cs.fraction_inside([1.0, np.nan, np.inf, 2.5], (0, 3)) == 0.5
    assert cs.fraction_inside(np.ones((3, 4)), (1, 1)) == 1.0
    for bounds in ((3, 2), (np.nan, 1), (1,), "ab", None):
        with pytest.raises(ValueError, match="bounds"):
            cs.fraction_inside([1.0], bounds)
    with pytest.raises(ValueError, match="values"):
        cs.fraction_inside([], (0, 1))
    with pytest.raises(ValueError, match="values"):
        cs.fraction_inside(["a"], (0, 1))


def test_nees_refuses_bad_inputs():
    good = np.eye(3)
    cases = [
        (([1.0, 2.0, np.nan], good), "error"),
        (([1.0, 2.0], good), "covariance"),
        (([1.0, 2.0, 3.0], np.ones((3, 2))), "covariance"),
        (([1.0, 2.0, 3.0], np.triu(np.ones((3, 3)))), "covariance"),  # not symmetric
        (([1.0, 2.0, 3.0], -good), "covariance"),  # not positive definite
        (([1.0, 2.0, 3.0], np.full((3, 3), np.inf)), "covariance"),
        ((3.0, good), "error"),
        ((np.ones((4, 3)), np.broadcast_to(good, (5, 3, 3))), "error"),  # batch mismatch
        ((["a", "b", "c"], good), "error"),
    ]
    for args, name in cases:
        with pytest.raises(ValueError, match=name):
            cs.nees(*args)
    with pytest.raises(ValueError, match="estimate"):
        cs.pose_nees([0.0, 0.0], [0.0, 0.0, 0.0], good)
    with pytest.raises(ValueError, match="truth"):
        cs.pose_nees([0.0, 0.0, 0.0], [0.0, np.inf, 0.0], good)
    with pytest.raises(ValueError, match="covariance"):
        cs.pose_nees([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], np.eye(2))


def test_consistency_module_imports_numpy_only():
    import subprocess
    import sys

    code = (
        "import sys, anglestate.runtime.consistency, anglestate.runtime.odometry; "
        "bad = [m for m in ('scipy', 'sympy', 'casadi', 'jinja2') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
