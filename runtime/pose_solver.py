"""The maximum-likelihood pose from bearings: the one batched solver (NumPy).

Rows i of k bearings z_ij (rad, wrapped), weights w_ij >= 0 (0: not used; any scale, 1/σ²
say), landmarks L_ij and, optionally, offsets F_ij: bearing j of row i was measured from
the sensor at p_i ⊕ F_ij (the start-up of runtime.association: the odometry since, and the
mount); without offsets the pose solved for is the sensor's (runtime.triangulation). p_i
minimizes Σ_j w_ij·r_ij², r = wrap(z − θ(p)): under independent Gaussian bearing noise of
variances 1/w, the maximum-likelihood pose. One bearing's terms of the normal equations
(θ, r, H = ∂θ/∂p, w·r², w·HᵀH, w·Hᵀr, w·r·∇²θ) are the generated bearing_normal_terms and
detection_normal_terms (derive/bearing_fit.py); this module sums them and steps.

The iteration runs in scaled coordinates (position/ℓ, heading; ℓ² = ``scale``: N becomes
D·N·D, g D·g, D = diag(ℓ, ℓ, 1)) with the weights divided by each row's largest, so that
neither det N nor the weights over- or underflow, whatever the layout's size; neither
changes the pose.

The stopping rule, the same for every caller (and for runtime/c/anglestate_triangulate_n.c):

* **converged** when the Gauss–Newton step Δ = N⁻¹g moves the predicted bearings by at
  most STEP_TOLERANCE rad, weighted RMS: |Δᵀg|/Σw <= STEP_TOLERANCE² with det N > 0. The
  pose returned is the one at which that step was evaluated, with its H, r and N;
* **damped**: a trial pose whose cost Σw·r² exceeds the last accepted one's by more than
  its rounding (COST_SLACK, COST_ROUNDING, COST_FLOOR) is rejected and the step from the
  last accepted pose halved; after an acceptance the step fraction doubles, up to 1. The
  start is always accepted;
* **Newton's last steps**: once the Gauss–Newton step is below NEWTON_BELOW rad, the Newton
  step (N − S)⁻¹g, S = Σw·r·∇²θ, is taken wherever N − S is positive definite;
* **failed** (NaN) after MAX_ITERATIONS evaluations without converging, when the fraction
  falls below MIN_FRACTION, or when an accepted pose has a cost or step that is not finite
  or det N <= 0.

A converged pose is refused (NaN) where its relative squared position GDOP G²/ℓ² (the
geometry alone: equal weights) times epsilon is >= 1, and where a sensor is within
LANDMARK_CLEARANCE·ℓ of a landmark it has a bearing to (that bearing is undefined there).
docs/triangulation-n.md has the derivation and the measurements.
"""

from typing import NamedTuple

import numpy as np

from ..generated.py import registry
from ..generated.py._helpers import _wrap_angle

MAX_ITERATIONS = 50
"""Evaluations per row at most; a row that has not converged by then is NaN."""

STEP_TOLERANCE = 1e-12
"""A row has converged when its Gauss–Newton step changes the predicted bearings by at most
this much (rad, weighted RMS over the row's bearings): sqrt(|Δᵀg|/Σw) = sqrt(Δᵀ N Δ/Σw)."""

NEWTON_BELOW = 1e-3
"""Below this Gauss–Newton step (rad, predicted bearing change) the Newton matrix N − S is
used where it is positive definite, for quadratic convergence."""

COST_SLACK = 1e-10
COST_ROUNDING = 1e-14
COST_FLOOR = 1e-28
"""A trial pose is accepted when its cost C' = Σ w r² is at most C·(1 + COST_SLACK) +
COST_ROUNDING·sqrt(C·Σw) + COST_FLOOR·Σw, C the last accepted cost: residuals carry
rounding of ~1e-16 rad each, so C carries ~2·sqrt(C·Σw)·1e-16, which is not an increase."""

MIN_FRACTION = 2.0**-30
"""A row whose step has been halved below this fraction without lowering the cost fails."""

LANDMARK_CLEARANCE = 1e-9
"""A pose with a sensor within LANDMARK_CLEARANCE × ℓ of a landmark it has a bearing to is
refused: that bearing is undefined there (the three-landmark form's clearance, ρ)."""

CHUNK = 1 << 14
"""Bearings (rows × bearings per row) solved per pass at most: bounds the workspace and
keeps it in cache."""

_KERNELS = {offsets: registry.in_place_kernel(name) for offsets, name in ((False, "bearing_normal_terms"),
            (True, "detection_normal_terms"))}  # fmt: skip
"""The generated terms, in place, per flat bearing: without offsets (the sensor pose
solved for) and with them (the sensor at pose ⊕ offset)."""

_POWERS = np.array([2.0, 2.0, 1.0, 2.0, 1.0, 0.0])
"""ℓ's power in each entry (00 01 02 11 12 22) of D·N·D, D = diag(ℓ, ℓ, 1)."""


class Fit(NamedTuple):
    """The solver's rows: ``pose`` (m, 3), heading wrapped to (−π, π], NaN where failed or
    refused; at it ``jacobian`` H = ∂θ/∂p (m, k, 3) and ``residual`` r (m, k), zero for the
    bearings not used; ``covariance`` (Σ w HᵀH)⁻¹ (m, 3, 3) and ``information`` Σ w HᵀH,
    in the units of the weights given (1/σ²: the pose covariance); ``reliability`` G²/ℓ⁴
    (m,) where it converged, +inf elsewhere; ``pose_jacobian`` ∂p/∂z = (Σ w HᵀH)⁻¹HᵀW
    (m, 3, k) when asked for, else None."""

    pose: np.ndarray
    jacobian: np.ndarray
    residual: np.ndarray
    covariance: np.ndarray
    information: np.ndarray
    reliability: np.ndarray
    pose_jacobian: object


def _solve_3x3(entries, rhs):
    """(x, det) with x = A⁻¹ rhs for symmetric A given by its entries, by the adjugate."""
    n00, n01, n02, n11, n12, n22 = entries
    g0, g1, g2 = rhs
    c00, c01, c02 = n11 * n22 - n12 * n12, n02 * n12 - n01 * n22, n01 * n12 - n02 * n11
    c11, c12, c22 = n00 * n22 - n02 * n02, n01 * n02 - n00 * n12, n00 * n11 - n01 * n01
    det = n00 * c00 + n01 * c01 + n02 * c02
    return ((c00 * g0 + c01 * g1 + c02 * g2) / det, (c01 * g0 + c11 * g1 + c12 * g2) / det,
            (c02 * g0 + c12 * g1 + c22 * g2) / det), det  # fmt: skip


def inverse_entries(entries):
    """(inverse entries (rows, 6) in the same order, det) of symmetric 3×3 matrices given by
    their entries (rows, 6) n00 n01 n02 n11 n12 n22, by the adjugate."""
    n00, n01, n02, n11, n12, n22 = entries.T
    c00, c01, c02 = n11 * n22 - n12 * n12, n02 * n12 - n01 * n22, n01 * n12 - n02 * n11
    c11, c12, c22 = n00 * n22 - n02 * n02, n01 * n02 - n00 * n12, n00 * n11 - n01 * n01
    det = n00 * c00 + n01 * c01 + n02 * c02
    return np.stack([c00, c01, c02, c11, c12, c22], -1) / det[:, None], det


_FULL = np.array([0, 1, 2, 1, 3, 4, 2, 4, 5])
"""The entry (00 01 02 11 12 22) of each element of a symmetric 3×3, row-major."""

_UPPER = np.array([0, 1, 2, 4, 5, 8])
"""The row-major elements of a 3×3 that are its entries 00 01 02 11 12 22."""


def full_matrix(entries):
    """Symmetric (..., 3, 3) from entries (..., 6)."""
    return entries[..., _FULL].reshape(entries.shape[:-1] + (3, 3))


def _cost_bound(cost, weight):
    """The largest cost accepted after ``cost`` (Σw = weight): its rounding is no increase."""
    with np.errstate(invalid="ignore"):
        return cost * (1.0 + COST_SLACK) + COST_ROUNDING * np.sqrt(cost * weight) + COST_FLOOR * weight


def _summed(terms):
    """The sums over a row's bearings of terms (rows, k) or (rows, k, entries): einsum, whose
    loop over k is several times faster than NumPy's reduction along a middle or a short axis."""
    return np.einsum("rk->r", terms) if terms.ndim == 2 else np.einsum("rke->re", terms)


class _Problem:
    """The inputs of one pass as the in-place kernels take them, one flat row per bearing
    (row-major over the rows and their k bearings), and buffers for every row's bearings.
    ``select(active)`` takes the rows still iterating (kept until the next select)."""

    def __init__(self, bearings, weights, landmarks, offsets, total, six):
        m, k = bearings.shape
        self.k, self.bearings, self.weights, self.total, self.six = k, bearings, weights, total, six
        self.landmarks = landmarks if landmarks.ndim == 3 else np.tile(landmarks, (m, 1))
        self.offsets = offsets if offsets is None or offsets.ndim == 3 else np.tile(offsets, (m, 1))
        kernel, workspace = _KERNELS[offsets is not None]
        self.kernel, self.work = kernel, workspace(m * k)
        shapes = ((), (), (1, 3), (), (6,), (3,), (6,))  # θ, r, H, cost, N, g, S
        self.out = tuple(np.empty((m * k,) + shape) for shape in shapes)

    def select(self, active):
        """Take the rows ``active``: their flat inputs, buffers, Σw and the ℓ powers."""
        k, count = self.k, active.size * self.k
        inputs = []
        if self.offsets is not None:
            inputs.append(self.offsets[:count] if self.offsets.ndim == 2 else self.offsets[active].reshape(count, 3))
        inputs.append(self.landmarks[:count] if self.landmarks.ndim == 2 else self.landmarks[active].reshape(count, 2))
        self.inputs = inputs + [self.bearings[active].reshape(count, 1), self.weights[active].reshape(count, 1)]
        self.buffers = tuple(o[:count] for o in self.out), tuple(w[:count] for w in self.work)
        self.shaped = tuple(o.reshape((-1, k) + o.shape[1:]) for o in self.buffers[0])
        self.weight, self.stretch6 = self.total[active], self.six[active]
        self.stretch3 = self.stretch6[:, [2, 4, 5]]  # D = diag(ℓ, ℓ, 1)

    def terms(self, pose):
        """(residual, H, cost, N, g, S) of the selected rows (a, k, ...) at their poses (a, 3)."""
        out, work = self.buffers
        self.kernel(np.repeat(pose, self.k, axis=0), *self.inputs, out=out, work=work)
        _, residual, rows, cost, normal, gradient, curvature = self.shaped
        return residual, rows.reshape(-1, self.k, 3), cost, normal, gradient, curvature


def solve(bearings, weights, landmarks, start, scale, *, offsets=None, epsilon, pose_jacobian=False):
    """The ML poses of m rows of k bearings (module docs): bearings (m, k) wrapped, weights
    (m, k) >= 0 (0: not used; each row's largest > 0), landmarks (k, 2) or (m, k, 2), start
    (m, 3) (a NaN row is not solved), scale ℓ² () or (m,), offsets None, (k, 3) or (m, k, 3);
    epsilon the relative singular threshold. Returns a Fit. No checking. Rows are solved
    CHUNK bearings at a time (each row alone: a row gives the same bits in any batch)."""
    m, k = bearings.shape
    step = max(1, CHUNK // k)
    if m <= step:
        return _solve(bearings, weights, landmarks, start, scale, offsets, epsilon, pose_jacobian)
    parts = []
    for first in range(0, m, step):
        rows = slice(first, first + step)
        parts.append(
            _solve(
                bearings[rows],
                weights[rows],
                landmarks if landmarks.ndim == 2 else landmarks[rows],
                start[rows],
                scale if np.ndim(scale) == 0 else scale[rows],
                offsets if offsets is None or offsets.ndim == 2 else offsets[rows],
                epsilon,
                pose_jacobian,
            )
        )
    fields = zip(*parts)
    return Fit(*(None if values[0] is None else np.concatenate(values) for values in fields))


def _solve(bearings, weights, landmarks, start, scale, offsets, epsilon, pose_jacobian):
    """solve of one pass: the state of the rows still iterating kept compact, in their order."""
    m, k = bearings.shape
    bearings, weights = np.broadcast_to(bearings, (m, k)), np.broadcast_to(weights, (m, k))
    reference = weights.max(-1)
    with np.errstate(all="ignore"):
        relative = weights / reference[:, None]
    present = relative > 0
    some_unused = not present.all()
    total = relative.sum(-1)
    ell = np.broadcast_to(np.sqrt(scale), (m,))
    six_all = ell[:, None] ** _POWERS  # D·N·D entry by entry; its columns 2, 4, 5 are D = (ℓ, ℓ, 1)
    problem = _Problem(bearings, relative, landmarks, offsets, total, six_all)
    rows_out, residual_out = np.zeros((m, k, 3)), np.zeros((m, k))
    normal_out = np.full((m, 6), np.nan)
    pose_out = np.full((m, 3), np.nan)
    active = np.flatnonzero(np.isfinite(start).all(-1))
    pose = np.array(start, dtype=float)[active]
    base, step = pose.copy(), np.zeros_like(pose)  # the last accepted pose, the step from it (scaled)
    base_cost, fraction = np.full(active.size, np.inf), np.ones(active.size)
    problem.select(active)
    with np.errstate(all="ignore"):
        for _ in range(MAX_ITERATIONS):
            if not active.size:
                break
            residual, rows, cost, normal, gradient, curvature = problem.terms(pose)
            if some_unused:  # their terms are 0 (w = 0) but where they are not finite
                used = present[active]
                cost = np.where(used, cost, 0.0)
                normal, gradient = np.where(used[..., None], normal, 0.0), np.where(used[..., None], gradient, 0.0)
                curvature = np.where(used[..., None], curvature, 0.0)
            six, weight = problem.stretch6, problem.weight
            cost = _summed(cost)
            normal = _summed(normal) * six
            gradient = _summed(gradient) * problem.stretch3
            newton_matrix = normal - _summed(curvature) * six
            accepted = cost <= _cost_bound(base_cost, weight)
            g = gradient.T
            full, det = _solve_3x3(normal.T, g)
            moved = np.abs(full[0] * g[0] + full[1] * g[1] + full[2] * g[2]) / weight
            e00, e01, e11 = newton_matrix[:, 0], newton_matrix[:, 1], newton_matrix[:, 3]
            use_newton = (moved <= NEWTON_BELOW * NEWTON_BELOW) & (e00 > 0) & (e00 * e11 - e01 * e01 > 0)
            chosen = np.array(full)
            if use_newton.any():
                newton, newton_det = _solve_3x3(newton_matrix.T, g)
                use_newton &= newton_det > 0
                chosen = np.where(use_newton, newton, chosen)
            # stationary to the tolerance converges, whatever the cost's rounding said
            converged = (moved <= STEP_TOLERANCE * STEP_TOLERANCE) & (det > 0)
            rejected = ~accepted & np.isfinite(cost)
            fraction[rejected] *= 0.5
            failed = (accepted & ~((det > 0) & np.isfinite(moved))) | ~(accepted | rejected)
            failed |= rejected & (fraction < MIN_FRACTION)
            base[accepted], base_cost[accepted] = pose[accepted], cost[accepted]
            step[accepted] = chosen.T[accepted]
            fraction[accepted] = np.minimum(1.0, 2.0 * fraction[accepted])
            if converged.any():
                finished = active[converged]
                used = present[finished]
                pose_out[finished] = pose[converged]
                rows_out[finished] = np.where(used[..., None], rows[converged], 0.0)
                residual_out[finished] = np.where(used, residual[converged], 0.0)
                normal_out[finished] = normal[converged]
            going = ~(converged | failed)
            if not going.all():
                active, base, step, base_cost, fraction = (v[going] for v in (active, base, step, base_cost, fraction))
                problem.select(active)
            pose = base + fraction[:, None] * step * problem.stretch3
        return _accepted(pose_out, rows_out, residual_out, normal_out, relative, present, reference, scale, epsilon,
                         pose_jacobian)  # fmt: skip


def _accepted(pose, rows, residual, normal, relative, present, reference, scale, epsilon, pose_jacobian):
    """The Fit of the converged rows: the GDOP and clearance refusals, the heading wrapped,
    the covariance and information in the weights' units."""
    m = len(pose)
    ell = np.broadcast_to(np.sqrt(scale), (m,))
    stretch = np.stack([ell, ell, np.ones(m)], -1)  # D = diag(ℓ, ℓ, 1)
    scaled = rows * stretch[:, None, :]  # H·D, zero where unused
    # geometry alone (equal weights): the relative position GDOP² and the singular test
    plain = np.einsum("rki,rkj->rij", scaled, scaled).reshape(m, 9)[:, _UPPER]
    plain_inverse, plain_det = inverse_entries(plain)
    value = np.where(plain_det > 0, (plain_inverse[:, 0] + plain_inverse[:, 3]) / scale, np.inf)
    closeness = np.where(present, rows[..., 0] ** 2 + rows[..., 1] ** 2, 0.0).max(-1)  # 1/d² of the nearest
    clear = closeness * ((LANDMARK_CLEARANCE * LANDMARK_CLEARANCE) * scale) < 1.0
    converged = np.isfinite(pose).all(-1)
    good = converged & (value * scale * epsilon < 1.0) & clear
    inverse, det = inverse_entries(normal)
    good &= (det > 0) & np.isfinite(inverse).all(-1)
    outer = stretch[:, :, None] * stretch[:, None, :]
    covariance = full_matrix(inverse) * outer  # (Σ w̃ HᵀH)⁻¹ = D (D Σ w̃ HᵀH D)⁻¹ D, w̃ relative
    information = full_matrix(normal) / outer
    jacobian = covariance @ np.swapaxes(rows * relative[..., None], -1, -2) if pose_jacobian else None
    covariance /= reference[:, None, None]
    information *= reference[:, None, None]
    pose[:, 2] = _wrap_angle(pose[:, 2])
    pose[~good] = np.nan
    for array in (covariance, information) + ((jacobian,) if pose_jacobian else ()):
        array[~good] = np.nan
    return Fit(pose, rows, residual, covariance, information, np.where(converged, value, np.inf), jacobian)
