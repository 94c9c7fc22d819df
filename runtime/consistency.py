"""Filter consistency tools: chi-square distribution, NEES, NIS and their Monte Carlo bounds.

NumPy and the Python standard library only (no scipy). A consistent filter's normalized
estimation error squared NEES = eᵀP⁻¹e (e = estimate − truth) is χ²-distributed with n
degrees of freedom; the average over N independent Monte Carlo runs, times N, is
χ²(N·n). The normalized innovation squared NIS = νᵀS⁻¹ν is χ²(m) for an m-dimensional
innovation ν with covariance S.

The χ² functions evaluate the regularized incomplete gamma functions P(a, x), Q(a, x)
with a = dof/2 at x/2: the power series below x = a + 1 and the Lentz continued fraction
above (as in Numerical Recipes, gammp/gammq), with the prefactor xᵃe⁻ˣ/Γ(a) computed
through Stirling's remainder so that it stays accurate for large a. The quantile is a
bracketing Brent root find on P (lower half) or Q (upper half), bounded in iterations.
"""

import math

import numpy as np

from .triangulation import wrap_angle
from .validation import finite_array, real_array

_EPS = 2.220446049250313e-16
_TINY = 1e-300
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


# --------------------------------------------------------------------------------------
# Regularized incomplete gamma function
# --------------------------------------------------------------------------------------


def _stirling_remainder(a):
    """lnΓ(a) − [(a − ½)·ln a − a + ½·ln 2π]: asymptotic series from a = 10, else direct."""
    if a >= 10.0:
        r = 1.0 / (a * a)
        return (
            1.0 / 12.0
            + r
            * (
                -1.0 / 360.0
                + r * (1.0 / 1260.0 + r * (-1.0 / 1680.0 + r * (1.0 / 1188.0 + r * (-691.0 / 360360.0 + r / 156.0))))
            )
        ) / a
    return math.lgamma(a) - ((a - 0.5) * math.log(a) - a + _HALF_LOG_2PI)


def _log_prefactor(a, x):
    """ln(xᵃ·e⁻ˣ/Γ(a)) = a·(ln(1 + t) − t) + ½·ln(a/2π) − stirling(a), t = (x − a)/a.

    Written around x = a so the large terms a·ln x, x and lnΓ(a) cancel analytically,
    not in floating point (they are ~1e5 for a = 5000 where the answer is ~1)."""
    t = (x - a) / a
    if abs(t) < 0.5:
        log_term = math.log1p(t) - t
    else:
        log_term = math.log(x / a) - t
    return a * log_term + 0.5 * math.log(a) - _HALF_LOG_2PI - _stirling_remainder(a)


def _max_iterations(a):
    """Both expansions converge in O(√a) terms near x ≈ a; this is a generous cap."""
    return 1000 + int(100.0 * math.sqrt(a))


def _series(a, x):
    """P(a, x) = xᵃe⁻ˣ/Γ(a) · Σₙ xⁿ/(a(a+1)…(a+n)), for x < a + 1."""
    term = 1.0 / a
    total = term
    denominator = a
    for _ in range(_max_iterations(a)):
        denominator += 1.0
        term *= x / denominator
        total += term
        if abs(term) < abs(total) * _EPS:
            break
    return total * math.exp(_log_prefactor(a, x))


def _continued_fraction(a, x):
    """Q(a, x) = xᵃe⁻ˣ/Γ(a) · 1/(x+1−a− 1·(1−a)/(x+3−a− 2·(2−a)/(x+5−a− …))), x ≥ a + 1,
    by the modified Lentz method."""
    b = x + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, _max_iterations(a) + 1):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        if abs(d) < _TINY:
            d = _TINY
        c = b + an / c
        if abs(c) < _TINY:
            c = _TINY
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return h * math.exp(_log_prefactor(a, x))


def _gamma_pq(a, x):
    """(P(a, x), Q(a, x)), each computed directly where it is the smaller one."""
    if math.isnan(x):
        return math.nan, math.nan
    if x <= 0.0:
        return 0.0, 1.0
    if math.isinf(x):
        return 1.0, 0.0
    if x < a + 1.0:
        p = _series(a, x)
        return p, 1.0 - p
    q = _continued_fraction(a, x)
    return 1.0 - q, q


# --------------------------------------------------------------------------------------
# Chi-square distribution
# --------------------------------------------------------------------------------------


def _dof_value(dof):
    try:
        value = float(dof)
    except (TypeError, ValueError):
        raise ValueError(f"dof must be a positive number, got {dof!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"dof must be a positive finite number, got {dof!r}")
    return value


def _dof_array(dof):
    array = real_array("dof", dof, ())
    bad = ~(np.isfinite(array) & (array > 0))
    if bad.any():
        raise ValueError(f"dof must be positive and finite, got {array[bad].flat[0]!r}")
    return array


def _elementwise(function, first, dof):
    """Apply a scalar function over broadcast (first, dof); a float for scalar inputs."""
    first, dof = np.broadcast_arrays(first, dof)
    out = np.empty(first.shape)
    for index in np.ndindex(first.shape):
        out[index] = function(float(first[index]), float(dof[index]))
    return float(out) if out.ndim == 0 else out


def _cdf(x, dof):
    return _gamma_pq(0.5 * dof, 0.5 * x)[0]


def _sf(x, dof):
    return _gamma_pq(0.5 * dof, 0.5 * x)[1]


def chi2_cdf(x, dof):
    """F(x; k) = P(k/2, x/2), the regularized lower incomplete gamma function.

    0 for x <= 0, 1 at +inf, NaN for NaN x. Broadcasts x against dof (> 0)."""
    return _elementwise(_cdf, real_array("x", x, ()), _dof_array(dof))


def chi2_sf(x, dof):
    """1 − F(x; k) = Q(k/2, x/2), computed directly (accurate far in the upper tail)."""
    return _elementwise(_sf, real_array("x", x, ()), _dof_array(dof))


def brent_root(f, lo, hi, f_lo, f_hi, max_iterations=200):
    """Root of f in [lo, hi] with f(lo)·f(hi) <= 0 (Brent 1973, 'zeroin'), to ~2 ulp of x."""
    a, b, fa, fb = lo, hi, f_lo, f_hi
    c, fc = b, fb
    d = e = b - a
    for _ in range(max_iterations):
        if (fb > 0.0) == (fc > 0.0):
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 2.0 * _EPS * abs(b) + _TINY
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:  # secant
                p, q = 2.0 * m * s, 1.0 - s
            else:  # inverse quadratic interpolation
                q, r = fa / fc, fb / fc
                p = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0.0:
                q = -q
            else:
                p = -p
            if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q
            else:
                d = e = m
        else:
            d = e = m
        a, fa = b, fb
        b += d if abs(d) > tol else math.copysign(tol, m)
        fb = f(b)
    return b


def _quantile(probability, dof):
    """x with F(x; k) = probability: Brent on P below the median, on Q above it."""
    if probability <= 0.5:
        target = probability

        def f(x):  # increasing in x
            return _cdf(x, dof) - target
    else:
        target = 1.0 - probability

        def f(x):  # increasing in x
            return target - _sf(x, dof)

    # Bracket by halving/doubling from the mean; bounded (x stays within float range).
    lo = hi = dof
    f_lo = f_hi = f(dof)
    for _ in range(1100):
        if f_lo <= 0.0:
            break
        hi, f_hi = lo, f_lo
        lo *= 0.5
        f_lo = f(lo)
    for _ in range(1100):
        if f_hi >= 0.0:
            break
        lo, f_lo = hi, f_hi
        hi *= 2.0
        f_hi = f(hi)
    if f_lo == 0.0:
        return lo
    if f_hi == 0.0:
        return hi
    return brent_root(f, lo, hi, f_lo, f_hi)


def chi2_quantile(probability, dof):
    """x with F(x; k) = probability for probability in (0, 1), dof > 0 (the χ² ppf).

    Accurate to about 1e-10 relative for dof 1..10000 and probabilities 1e-9..1 − 1e-9
    (above 1/2 the root is found on Q = 1 − p, so the upper tail keeps its accuracy)."""
    probability = real_array("probability", probability, ())
    inside = (probability > 0.0) & (probability < 1.0)  # False for NaN
    if not inside.all():
        bad = probability[~inside].flat[0]
        raise ValueError(f"probability must be in the open interval (0, 1), got {bad!r}")
    return _elementwise(_quantile, probability, _dof_array(dof))


# --------------------------------------------------------------------------------------
# NEES and NIS
# --------------------------------------------------------------------------------------


def _quadratic_form(name_vector, vector, name_matrix, matrix):
    """vᵀM⁻¹v per row for v (..., n), symmetric positive definite M (..., n, n): |L⁻¹v|²
    with M = LLᵀ (Cholesky), which refuses a matrix that is not positive definite."""
    vector = finite_array(name_vector, real_array(name_vector, vector, ()))
    if vector.ndim < 1:
        raise ValueError(f"{name_vector} must have shape (..., n), got a scalar")
    n = vector.shape[-1]
    matrix = finite_array(name_matrix, real_array(name_matrix, matrix, (n, n)))
    scale = np.abs(matrix).max(initial=0.0)
    asymmetry = np.abs(matrix - np.swapaxes(matrix, -1, -2)).max(initial=0.0)
    if asymmetry > 1e-9 * scale:
        raise ValueError(f"{name_matrix} must be symmetric, got an asymmetry of {asymmetry:.3g}")
    try:
        lower = np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name_matrix} must be positive definite") from None
    try:
        whitened = np.linalg.solve(lower, vector[..., None])[..., 0]
    except ValueError as error:  # batch shapes that do not broadcast
        raise ValueError(
            f"{name_vector} {vector.shape} and {name_matrix} {matrix.shape} do not broadcast: {error}"
        ) from None
    result = np.sum(whitened * whitened, axis=-1)
    return float(result) if result.ndim == 0 else result


def nees(error, covariance):
    """NEES = eᵀP⁻¹e per row: error (..., n), covariance (..., n, n) symmetric positive
    definite. No angle wrapping: use pose_nees for (x, y, ψ) errors."""
    return _quadratic_form("error", error, "covariance", covariance)


def pose_nees(estimate, truth, covariance):
    """NEES of a pose (x, y, ψ) estimate: e = estimate − truth with e₂ wrapped onto (−π, π]
    (filterpy's NEES does not wrap, which is wrong for headings near ±π). estimate and
    truth (..., 3), covariance (..., 3, 3)."""
    estimate = finite_array("estimate", real_array("estimate", estimate, (3,)))
    truth = finite_array("truth", real_array("truth", truth, (3,)))
    try:
        error = estimate - truth
    except ValueError as e:
        raise ValueError(f"estimate {estimate.shape} and truth {truth.shape} do not broadcast: {e}") from None
    error = error.copy()
    error[..., 2] = wrap_angle(error[..., 2])
    return _quadratic_form("error", error, "covariance", covariance)


def nis(innovation, innovation_covariance):
    """NIS = νᵀS⁻¹ν per row.

    Vector form: innovation (..., m) with innovation_covariance (..., m, m). Scalar form
    (used whenever innovation_covariance does not end in (m, m)): ν²/S element-wise,
    innovation and innovation_covariance (> 0) broadcast against each other."""
    innovation = real_array("innovation", innovation, ())
    covariance = real_array("innovation_covariance", innovation_covariance, ())
    vector = innovation.ndim >= 1 and covariance.ndim >= 2 and covariance.shape[-2:] == (innovation.shape[-1],) * 2
    if vector:
        return _quadratic_form("innovation", innovation, "innovation_covariance", covariance)
    finite_array("innovation", innovation)
    finite_array("innovation_covariance", covariance)
    if (covariance <= 0).any():
        raise ValueError(f"innovation_covariance must be positive, got {covariance[covariance <= 0].flat[0]!r}")
    try:
        result = innovation * innovation / covariance
    except ValueError as error:
        raise ValueError(
            f"innovation {innovation.shape} and innovation_covariance {covariance.shape} do not broadcast: {error}"
        ) from None
    return float(result) if result.ndim == 0 else result


# --------------------------------------------------------------------------------------
# Monte Carlo bounds
# --------------------------------------------------------------------------------------


def nees_bounds(runs, dof, probability=0.95):
    """Two-sided acceptance interval of the NEES averaged over N runs:
    (χ²⁻¹((1 − p)/2; N·n)/N, χ²⁻¹((1 + p)/2; N·n)/N). Also for NIS (n = its dimension)."""
    if isinstance(runs, (bool, np.bool_)) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise ValueError(f"runs must be a positive integer, got {runs!r}")
    dof = _dof_value(dof)
    try:
        p = float(probability)
    except (TypeError, ValueError):
        raise ValueError(f"probability must be a number in (0, 1), got {probability!r}") from None
    if not (0.0 < p < 1.0):
        raise ValueError(f"probability must be in the open interval (0, 1), got {probability!r}")
    total = int(runs) * dof
    low = _quantile(0.5 * (1.0 - p), total) / runs
    high = _quantile(0.5 * (1.0 + p), total) / runs
    return low, high


def fraction_inside(values, bounds):
    """Fraction of values v with low <= v <= high, bounds = (low, high); NaN counts as
    outside (a diverged run is not consistent)."""
    values = real_array("values", values, ())
    try:
        low, high = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be a pair (low, high) of numbers, got {bounds!r}") from None
    if math.isnan(low) or math.isnan(high) or low > high:
        raise ValueError(f"bounds must satisfy low <= high, got {bounds!r}")
    if values.size == 0:
        raise ValueError("values must not be empty")
    return float(np.mean((values >= low) & (values <= high)))
