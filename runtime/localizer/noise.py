"""The bearing noise estimated from the track's own innovations (issue 27: what the truth was
used for, from the log itself), with how far the filter's covariance agrees with them.

Each detection the track's filter fuses gives its innovation ν and predicted variance
S = a + r₀ (a = h P hᵀ, the prior's share; r₀ the configured bearing variance). Model: the
bearings' variance is r and the prior's share is k·a (k = 1: the filter's covariance is
right; k < 1: it is wider than its innovations show, as with generous odometry noise), so
ν ~ N(0, k a + r). The filter took ν only inside its gate, ν² ≤ γ S, so a fused ν has the
truncated density

    p(ν | fused) = N(ν; 0, k a + r) / erf(√(γ S / (2 (k a + r))))

and (r̂, k̂) maximize Σ log p over the fused detections (a grid over 10^±DECADES of r₀ and
of 1, refined by Newton steps in log r and log k); their standard deviations
are from the observed information (the log-likelihood's curvature at the maximum; where
one of them is at a bound, it is held there). The
reported σ̂ = √r̂, sd(σ̂) = sd(r̂) / (2σ̂), and σ₉₅, the σ above which the
profile log-likelihood (k at its best for each r) is more than 1.35 below its maximum (a one-sided 95 % bound: what
the innovations allow, also where r̂ is at the search's lower end). Beyond MAX_DETECTIONS fused detections an evenly
spaced subset of them is used. The estimate describes the innovations, not the bearings'
error against the truth: an error the detections share (a landmark's misplacement, a
clock offset) moves the filter's pose and does not show in them.
"""

import math
from array import array

import numpy as np

from ..consistency import brent_root, chi2_quantile

MIN_DETECTIONS = 10
"""Fewer fused detections than this give no estimate."""

MAX_DETECTIONS = 20000
"""At most this many fused detections (evenly spaced) enter the estimate."""

DECADES = 4.0
"""r̂ is sought within r₀·10^±DECADES, k̂ within 10^±DECADES."""

BOUND_DROP = 0.5 * chi2_quantile(0.90, 1)
"""The log-likelihood drop that bounds σ₉₅ (likelihood ratio, one-sided 95 %: 1.35)."""

_GRID = 25  # points per parameter of the coarse grid
_NEWTON_STEPS, _HALVINGS = 50, 30  # Newton steps at most, and halvings of a step
_DERIVATIVE_STEP, _TOLERANCE = 1e-4, 1e-10  # of the central differences, and the smallest move (log units)
_PROFILE_STEPS = 25  # golden-section steps of the profile's search over k
_EDGE = 1e-6  # a maximum this near a bound (relative to the range) is at the bound


class BearingNoise:
    """Collects (ν², a, S) of fused detections; gate the χ²₁ threshold γ (None: no gate),
    configured the filter's bearing variance r₀ (> 0)."""

    def __init__(self, gate, configured):
        self.gate = gate
        self.configured = configured
        self._squares = array("d")
        self._priors = array("d")
        self._variances = array("d")

    def add(self, nis, variance):
        """A fused detection: its ν²/S and S as the filter's last_innovation gives them
        (a non-finite or non-positive one is left out)."""
        if nis is None or variance is None or not (math.isfinite(nis) and math.isfinite(variance) and variance > 0.0):
            return
        self._squares.append(nis * variance)
        self._priors.append(max(variance - self.configured, 0.0))
        self._variances.append(variance)

    def __len__(self):
        return len(self._squares)

    def log_likelihood(self, r, k=1.0):
        """Σ log p(ν | fused) at bearing variance r > 0 and prior scale k > 0 (the constant
        −½ log 2π per detection left out)."""
        return float(self._log_likelihood(r, k, *self._arrays()))

    def estimate(self):
        """{"sigma", "sigma_sd", "sigma_upper_95", "prior_scale", "prior_scale_sd",
        "detections", "configured_sigma"} (rad), or None with fewer than MIN_DETECTIONS fused detections.
        "sigma" is 0 when r̂ is at the search's lower end (the innovations are explained by
        the prior's share alone); an sd is None when its estimate is at a bound or the
        curvature there is not negative (the other's is then taken with it held there)."""
        n = len(self)
        if n < MIN_DETECTIONS:
            return None
        arrays = self._arrays()
        if n > MAX_DETECTIONS:
            keep = np.linspace(0, n - 1, MAX_DETECTIONS).round().astype(int)
            arrays = tuple(x[keep] for x in arrays)
        spread = DECADES * math.log(10.0)
        centre = math.log(self.configured)
        bounds = ((centre - spread, centre + spread), (-spread, spread))

        def f(u, w):
            return self._log_likelihood(math.exp(u), math.exp(w), *arrays)

        (u, w), peak = _maximum(f, bounds)
        r, k = math.exp(u), math.exp(w)
        inside = [_EDGE * (hi - lo) < x - lo and _EDGE * (hi - lo) < hi - x for x, (lo, hi) in zip((u, w), bounds)]
        sd_r, sd_k = (
            None if v is None else math.sqrt(v)
            for v in _variances(lambda r, k: self._log_likelihood(r, k, *arrays), r, k, inside)
        )
        at_floor = not inside[0] and u < centre

        def profile(x):  # the log-likelihood at r = exp(x), k at its best for that r
            return f(x, _golden(lambda y: f(x, y), *bounds[1])) - (peak - BOUND_DROP)

        top = bounds[0][1]
        at_top = profile(top)
        # at r̂ the profile is the maximum itself: BOUND_DROP above the drop
        upper = top if at_top > 0.0 else brent_root(profile, u, top, BOUND_DROP, at_top)
        return {
            "sigma": 0.0 if at_floor else math.sqrt(r),
            "sigma_sd": None if sd_r is None else sd_r / (2.0 * math.sqrt(r)),
            "sigma_upper_95": math.exp(0.5 * upper),
            "prior_scale": k,
            "prior_scale_sd": sd_k,
            "detections": n,
            "configured_sigma": math.sqrt(self.configured),
        }

    def _log_likelihood(self, r, k, squares, priors, variances):
        total = k * priors + r
        value = -0.5 * np.sum(np.log(total) + squares / total)
        if self.gate is not None:
            value -= np.sum(np.log(_erf(np.sqrt(0.5 * self.gate * variances / total))))
        return value

    def _arrays(self):
        return np.array(self._squares), np.array(self._priors), np.array(self._variances)


def _erf(x):
    """erf(x) for x >= 0 (Abramowitz & Stegun 7.1.26, absolute error below 1.5e-7)."""
    t = 1.0 / (1.0 + 0.3275911 * x)
    poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))))
    return np.maximum(1.0 - poly * np.exp(-x * x), np.finfo(float).tiny)


def _maximum(f, bounds):
    """((u, w), f(u, w)) at the maximum of a smooth f within bounds: the best of a grid, then Newton
    steps (gradient and Hessian by central differences, halved until f rises, kept within
    the bounds); a step along the gradient where the Hessian is not negative definite."""
    grids = [np.linspace(lo, hi, _GRID) for lo, hi in bounds]
    values = np.array([[f(u, w) for w in grids[1]] for u in grids[0]])
    i, j = np.unravel_index(int(np.argmax(values)), values.shape)
    x, fx = np.array([grids[0][i], grids[1][j]]), float(values[i, j])
    lower, upper = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
    for _ in range(_NEWTON_STEPS):
        gradient, hessian = _derivatives(f, x, fx)
        if hessian[0, 0] < 0.0 and np.linalg.det(hessian) > 0.0:
            step = -np.linalg.solve(hessian, gradient)
        else:
            step = gradient / max(float(np.abs(gradient).max()), 1.0)
        moved = False
        for _ in range(_HALVINGS):
            candidate = np.clip(x + step, lower, upper)
            value = f(*candidate)
            if value > fx:
                moved = not np.allclose(candidate, x, rtol=0.0, atol=_TOLERANCE)
                x, fx = candidate, value
                break
            step = 0.5 * step
        if not moved:
            break
    return (float(x[0]), float(x[1])), fx


def _derivatives(f, x, fx, h=_DERIVATIVE_STEP):
    """(gradient (2,), Hessian (2, 2)) of f at x by central differences of step h."""
    e = np.eye(2) * h
    gradient = np.array([(f(*(x + e[k])) - f(*(x - e[k]))) / (2.0 * h) for k in range(2)])
    hessian = np.empty((2, 2))
    for k in range(2):
        hessian[k, k] = (f(*(x + e[k])) - 2.0 * fx + f(*(x - e[k]))) / (h * h)
    hessian[0, 1] = hessian[1, 0] = (
        f(*(x + e[0] + e[1])) - f(*(x + e[0] - e[1])) - f(*(x - e[0] + e[1])) + f(*(x - e[0] - e[1]))
    ) / (4.0 * h * h)
    return gradient, hessian


def _golden(f, a, b):
    """The maximizer of a unimodal f on [a, b] by golden-section search (_PROFILE_STEPS steps)."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(_PROFILE_STEPS):
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def _variances(f, r, k, inside):
    """(var r̂, var k̂) from f's curvature at (r, k) by central differences (steps 10⁻³ of
    each): the inverse of the 2 × 2 (negated) Hessian where both are inside their bounds; where
    one is at a bound it is held there and the other's variance is 1/its curvature alone;
    None for one at a bound, or where the curvature is not negative definite."""
    h, g = 1e-3 * r, 1e-3 * k
    f0 = f(r, k)
    a = -(f(r + h, k) - 2.0 * f0 + f(r - h, k)) / (h * h)
    c = -(f(r, k + g) - 2.0 * f0 + f(r, k - g)) / (g * g)
    if not (inside[0] and inside[1]):
        return (1.0 / a if inside[0] and a > 0.0 else None), (1.0 / c if inside[1] and c > 0.0 else None)
    b = -(f(r + h, k + g) - f(r + h, k - g) - f(r - h, k + g) + f(r - h, k - g)) / (4.0 * h * g)
    det = a * c - b * b
    if not (a > 0.0 and det > 0.0):
        return None, None
    return c / det, a / det
