"""Vectorized triangulation from bearings: pose, Jacobian, covariance and bias.

Every function takes bearings of shape (..., n), n >= 3 (rad, sensor frame, CCW positive;
they may be unwrapped) and landmarks of shape (n, 2) or (..., n, 2) (m), broadcast against
each other. The heading comes out wrapped to (−π, π]. Three bearings are the closed form
(the generated kernels, unchanged); more are the maximum-likelihood pose under independent
Gaussian bearing noise, by damped Gauss–Newton from a closed-form start (NaN bearings are
missing: fewer than three finite is a NaN row, exactly three the closed form on them;
docs/triangulation-n.md). With a mount (runtime.mount) the bearings are the sensor's and
the robot pose comes out. pose_bias is three bearings only.

Singular rows are NaN, never an exception: a row is NaN when a bearing is NaN or
infinite, when |D| <= epsilon·ℓ² (the robot is on or near the circle through the three
landmarks; D is Pierlot's determinant, 1/|D| the reliability, ℓ the largest distance
between two landmarks, see layout_scale), when two landmarks coincide (see COINCIDENT;
D does not see that), when the bearings admit no consistent pose (reliability +inf: the
circle construction reproduces their differences only modulo π, or returns a position
within about 1e-9 ℓ of a landmark, where that landmark's bearing is undefined), or when a
result overflows. A robot in line with two landmarks (a bearing difference of
0 or π) is *not* singular and is triangulated exactly. For n > 3 a row with more than
three finite bearings is NaN when Gauss–Newton does not converge within MAX_ITERATIONS,
when the relative squared position GDOP·epsilon >= 1 (reliability), or when the pose is
within LANDMARK_CLEARANCE·ℓ of a landmark it sees. Wrong shapes or types, non-finite
landmarks or sigma, negative sigma (zero too for n > 3, where 1/σ² weights), a bad mount
and a non-positive epsilon raise ValueError naming the argument.
"""

import functools
import math

import numpy as np

from ..generated.py import registry
from ..generated.py._helpers import _wrap_angle, _wrap_angle_float
from .validation import finite_array, nonnegative_array, positive_scalar, real_array

DEFAULT_EPSILON = 1e-9
"""Default singular threshold, relative: a row is singular when |D| <= epsilon·ℓ², i.e.
reliability·ℓ²·epsilon >= 1 (ℓ² from layout_scale). D scales with the layout's size
squared, so the threshold means the same for landmarks 1 cm or 1000 km apart."""

MAX_ANGLE = 1e9
"""Bearings beyond ±MAX_ANGLE rad are refused (NaN rows): at that size a float64 keeps
no useful angle (its spacing at 1e9 is 1.2e-7 rad, at 1e17 it exceeds 2π)."""

COINCIDENT = 1e-9
"""Landmarks closer than COINCIDENT × max(1 m, largest |coordinate|) count as coincident:
the layout is degenerate (ToTal's D does not see it) and the row is NaN."""

CHUNK = 1 << 13
"""Rows evaluated per pass: bounds the temporaries' memory and keeps them in cache."""


def _prepare(name, values, epsilon):
    """The validated inputs of the generated function ``name`` (registry.FUNCTIONS) from
    values {input name: array}, each flattened to its size k as (n, k) rows or, when one
    value serves every row, (k,); the batch shape; epsilon. Its checked contract says
    which input holds points (finite, else ValueError) and which must be non-negative (a
    scalar is then broadcast to every entry)."""
    function = registry.FUNCTIONS[name]
    checked = function.checked
    inputs = []
    for argument in function.inputs:
        value = values[argument.name]
        if argument.name in checked.nonnegative:
            array = nonnegative_array(argument.name, value, argument.size)
        else:
            array = real_array(argument.name, value, argument.shape)
            if argument.name == checked.points:
                array = finite_array(argument.name, array)
            array = array.reshape(array.shape[: array.ndim - len(argument.shape)] + (argument.size,))
        inputs.append(array)
    epsilon = positive_scalar("epsilon", epsilon)
    names = [a.name for a in function.inputs]
    shapes = [a.shape[:-1] for a in inputs]
    try:
        batch = np.broadcast_shapes(*shapes)
    except ValueError:
        described = ", ".join(f"{n} {s}" for n, s in zip(names, shapes))
        raise ValueError(f"the batch shapes of {', '.join(names)} do not broadcast: {described}") from None
    rows = [a if a.ndim == 1 else np.broadcast_to(a, batch + a.shape[-1:]).reshape(-1, a.shape[-1]) for a in inputs]
    return rows, batch, epsilon


def _without_huge(bearings):
    """bearings with every entry beyond ±MAX_ANGLE made NaN (their rows come out NaN), the
    input itself when there is none: two NaN-ignoring reductions find one without a
    temporary of the bearings' size."""
    if bearings.size and not (
        np.fmax.reduce(bearings, axis=None) <= MAX_ANGLE and np.fmin.reduce(bearings, axis=None) >= -MAX_ANGLE
    ):
        with np.errstate(invalid="ignore"):
            return np.where(np.abs(bearings) > MAX_ANGLE, np.nan, bearings)
    return bearings


def _squared_gaps(points):
    """The squared distances between every two of the points (..., 2n) (x, y pairs), as the
    C computes them, and the coordinates."""
    points = np.asarray(points)
    columns = [points[..., k] for k in range(points.shape[-1])]
    count = len(columns) // 2
    gaps = []
    for i in range(count):
        for j in range(i + 1, count):
            dx, dy = columns[2 * i] - columns[2 * j], columns[2 * i + 1] - columns[2 * j + 1]
            gaps.append(dx * dx + dy * dy)
    return gaps, columns


def _layout(points):
    """(distinct, ℓ²) of points (..., 2n), from one set of gaps: no two closer than
    COINCIDENT × max(1 m, largest |coordinate|), and the largest squared gap."""
    with np.errstate(over="ignore", invalid="ignore"):
        gaps, columns = _squared_gaps(points)
        size = np.abs(columns[0])
        for column in columns[1:]:
            size = np.maximum(size, np.abs(column))
        size = COINCIDENT * np.maximum(1.0, size)
        distinct = functools.reduce(np.minimum, gaps) > size * size
        return distinct, functools.reduce(np.maximum, gaps)


def _flat_points(points):
    """Points (..., n, 2) as (..., 2n); (..., 2n) as they are."""
    points = np.asarray(points, dtype=float)
    if points.ndim >= 2 and points.shape[-1] == 2:
        points = points.reshape(points.shape[:-2] + (2 * points.shape[-2],))
    return points


def distinct_landmarks(landmarks):
    """True where no two of the landmarks, (..., n, 2) or (..., 2n), coincide (see COINCIDENT)."""
    return _layout(_flat_points(landmarks))[0]


def layout_scale(landmarks):
    """ℓ² (m²), the largest squared distance between two of the landmarks, (..., n, 2) or
    (..., 2n): the scale of D that epsilon is relative to (+inf when it overflows)."""
    return _layout(_flat_points(landmarks))[1]


def _finite_rows(value, count):
    """True per row where every entry of value (count, ...) is finite."""
    return np.isfinite(value.reshape(count, -1)).all(axis=-1)


def _all_good(reliability, threshold, values):
    """True when every row of the chunk is good, tested without per-row masks: the sum of
    finite entries is finite (an infinity or NaN makes it non-finite; an overflow of the
    sum itself only sends the chunk to the exact per-row test), and max reliability ·
    threshold < 1 (false for NaN), threshold = ε·ℓ² shared by the chunk."""
    if not reliability.size:
        return True
    if not float(np.max(reliability)) * threshold < 1.0:
        return False
    return all(np.isfinite(np.add.reduce(value, axis=None)) for value in values)


IN_PLACE_ROWS = 2
"""From this many rows on, the generated in-place kernels (``<name>_into``, one ufunc call
per operation into a workspace reused for every chunk) are evaluated instead of the
expression kernels; a single row uses the expression kernel, which needs no workspace.
Both give bit-identical results (docs/mathematics.md, "The in-place lowering"; the timings
behind the threshold are in docs/measurements.md, "Speed")."""


def _evaluate(name, rows, batch, epsilon, keep_reliability=False):
    """Run the generated kernel ``name`` chunk by chunk, straight into the result arrays
    (its outputs but the reliability, in order); NaN rows where its checked contract
    (registry.Checked) refuses them. With ``keep_reliability`` the reliability of every row
    (batch shape) comes last in the results, as the kernel computed it.

    A row is good when reliability·ℓ²·epsilon < 1 (false for NaN: a NaN or infinite
    bearing makes every sine, hence the reliability, NaN), its points are distinct and
    every output entry is finite; angles beyond ±MAX_ANGLE make it NaN. Only chunks with
    a bad row pay for the per-row masks.
    """
    function = registry.FUNCTIONS[name]
    checked = function.checked
    index = {a.name: k for k, a in enumerate(function.inputs)}
    points, angles = index[checked.points], [index[a] for a in checked.angles]
    position = function.output_index(checked.reliability)
    n = int(np.prod(batch, dtype=np.int64))
    results = [np.empty((n,) + a.shape) for a in function.outputs if a.name != checked.reliability]
    reliability = np.empty(n if keep_reliability else min(n, CHUNK))
    if n >= IN_PLACE_ROWS and function.in_place is not None:
        kernel, workspace = registry.in_place_kernel(name)
        work, row_input = workspace(min(n, CHUNK)), index[function.in_place]
    else:
        kernel, work = registry.kernel(name), None
    with np.errstate(all="ignore"):
        shared = rows[points].ndim == 1
        if shared:  # one layout test and threshold for every chunk
            distinct, scale = _layout(rows[points])
            distinct, threshold = bool(distinct), float(scale) * epsilon
        for start in range(0, n, CHUNK):
            stop = min(start + CHUNK, n)
            count = stop - start
            inputs = [a if a.ndim == 1 else a[start:stop] for a in rows]
            for k in angles:  # per chunk, while the chunk is in cache
                inputs[k] = _without_huge(inputs[k])
            values = [r[start:stop] for r in results]
            chunk_reliability = reliability[start:stop] if keep_reliability else reliability[:count]
            out = (*values[:position], chunk_reliability, *values[position:])
            if work is None:
                kernel(*inputs, out=out)
            else:
                if inputs[row_input].ndim == 1:  # the in-place kernels take their row input as rows
                    inputs[row_input] = np.broadcast_to(inputs[row_input], (count, inputs[row_input].size))
                kernel(*inputs, out=out, work=work if count == CHUNK else tuple(w[:count] for w in work))
            if shared and distinct and _all_good(chunk_reliability, threshold, values):
                continue  # the usual case: no per-row masks
            if not shared:
                distinct, scale = _layout(inputs[points])
                threshold = scale * epsilon
            good = np.array(np.broadcast_to(chunk_reliability * threshold < 1.0, (count,)))
            good &= distinct
            for value in values:
                good &= _finite_rows(value, count)
            if not good.all():
                bad = ~good
                for value in values:
                    value[bad] = np.nan
    results += [reliability] if keep_reliability else []
    return [r.reshape(batch + r.shape[1:]) for r in results]


def _run(name, epsilon, **values):
    rows, batch, epsilon = _prepare(name, values, epsilon)
    return _evaluate(name, rows, batch, epsilon)


# ---- n bearings: validation ------------------------------------------------------------

MAX_ITERATIONS = 50
"""Gauss–Newton iterations per row at most (n > 3 bearings); a row that has not converged
by then is NaN."""

STEP_TOLERANCE = 1e-12
"""A row has converged when its Gauss–Newton step changes the predicted bearings by at most
this much (rad, weighted RMS over the row's bearings): sqrt(Δᵀ HᵀWH Δ / Σw)."""

START_CANDIDATES = 4
"""Triplets of bearings tried for the closed-form start of an n > 3 row (spread around the
robot in angle; the one with the smallest relative 1/|D| starts Gauss–Newton)."""

NEWTON_BELOW = 1e-3
"""Below this Gauss–Newton step (rad, predicted bearing change) a positive definite Newton
matrix (the residual curvature added) is used instead, for quadratic convergence."""

COST_SLACK = 1e-10
COST_ROUNDING = 1e-14
COST_FLOOR = 1e-28
"""A trial pose is accepted when its cost C' = Σ w r² is at most C·(1 + COST_SLACK) +
COST_ROUNDING·sqrt(C·Σw) + COST_FLOOR·Σw, C the last accepted cost: residuals carry
rounding of ~1e-16 rad each, so C carries ~2·sqrt(C·Σw)·1e-16, which is not an increase.
A pose whose Gauss–Newton step is within STEP_TOLERANCE has converged whatever its cost."""

MIN_FRACTION = 2.0**-30
"""A row whose step has been halved below this fraction without lowering the cost fails."""

LANDMARK_CLEARANCE = 1e-9
"""An n > 3 row whose pose is within LANDMARK_CLEARANCE × ℓ of a landmark it has a bearing
to is NaN: that bearing is undefined there (the three-landmark form's clearance, ρ)."""

_bearing_to_landmark = registry.kernel("bearing_to_landmark")
_bearing_to_landmark_scalar = registry.scalar_kernel("bearing_to_landmark")
_triangulate_scalar = registry.scalar_kernel("triangulate")
_triangulate_with_jacobian_scalar = registry.scalar_kernel("triangulate_with_jacobian")


def _mount(mount):
    """The checked mount as a tuple, or None for no mount or the zero mount (nothing to do)."""
    from .mount import checked_mount, is_zero  # here: runtime.mount imports this module

    checked = checked_mount(mount)
    return None if is_zero(checked) else checked


def _landmark_count(landmarks):
    """n of landmarks shaped (..., n, 2) with n >= 3, else None (for a message only)."""
    try:
        shape = np.shape(landmarks)
    except Exception:  # ragged lists: the landmarks' own check says so later
        return None
    return shape[-2] if len(shape) >= 2 and shape[-1] == 2 and shape[-2] >= 3 else None


def _bearing_array(bearings, landmarks):
    """(bearings as float64 (..., n), n) for n >= 3, else ValueError naming the bearings
    (their count taken from the landmarks for the message when those have one)."""
    array = real_array("bearings", bearings, ())
    if array.ndim >= 1 and array.shape[-1] >= 3:
        return array, array.shape[-1]
    count = _landmark_count(landmarks)
    expected = f"(..., {count})" if count else "(..., n) with n >= 3"
    raise ValueError(f"bearings must have shape {expected}, got {array.shape}")


def _sigma_array(sigma, n, positive):
    """sigma as (..., n) float64, non-negative; positive too when it weights (n > 3)."""
    array = nonnegative_array("sigma", sigma, n)
    if positive and not (array > 0).all():
        raise ValueError(
            f"sigma must be positive for more than 3 bearings (the weights are 1/σ²), got {array[array <= 0].flat[0]}"
        )
    return array


def _batch_of(named):
    """The broadcast batch shape of {name: batch shape}, or ValueError naming them all."""
    try:
        return np.broadcast_shapes(*named.values())
    except ValueError:
        described = ", ".join(f"{n} {s}" for n, s in named.items())
        raise ValueError(f"the batch shapes of {', '.join(named)} do not broadcast: {described}") from None


def _rows(array, batch, size):
    """array (..., size) as (rows, size), or (size,) when one value serves every row."""
    if array.ndim == 1:
        return array
    return np.broadcast_to(array, batch + (size,)).reshape(-1, size)


# ---- n bearings: the solver ------------------------------------------------------------


def _three_rows(theta, finite, points, sigma, epsilon, n, want):
    """Rows with exactly three finite bearings, by the generated three-landmark kernels on
    those three: {output: (rows, ...)} for the outputs in ``want``."""
    m = theta.shape[0]
    order = np.argsort(~finite, axis=-1, kind="stable")[:, :3]  # the finite three, in order
    bearings = np.take_along_axis(theta, order, -1)
    grid = np.broadcast_to(points.reshape(-1, n, 2), (m, n, 2))
    picked = np.take_along_axis(grid, order[..., None], -2).reshape(m, 6)
    out = {}
    if "jacobian" in want:
        pose, jacobian = _evaluate("triangulate_with_jacobian", [bearings, picked], (m,), epsilon)
        full = np.zeros((m, 3, n))
        np.put_along_axis(full, np.broadcast_to(order[:, None, :], (m, 3, 3)), jacobian, -1)
        full[np.isnan(pose).any(-1)] = np.nan
        out["pose"], out["jacobian"] = pose, full
    if "covariance" in want:
        chosen = np.take_along_axis(np.broadcast_to(sigma, (m, n)), order, -1)
        (out["covariance"],) = _evaluate("pose_covariance", [bearings, picked, chosen], (m,), epsilon)
    if "reliability" in want or "pose" not in out:
        pose, value = _evaluate("triangulate", [bearings, picked], (m,), epsilon, keep_reliability=True)
        out.setdefault("pose", pose)
        with np.errstate(invalid="ignore"):
            out["reliability"] = np.where(distinct_landmarks(picked), value, np.inf)
    return out


def _start(theta, finite, count, points, epsilon, n):
    """Closed-form starts (rows, 3) for rows of more than three finite (wrapped) bearings:
    START_CANDIDATES triplets spread around the robot (the bearings sorted by angle, taken
    about a third of the way round from each other), each triangulated by the generated
    kernel; the one with the smallest relative reliability 1/|D|·ℓ² wins. NaN where none
    is regular."""
    m, k = theta.shape[0], START_CANDIDATES
    order = np.argsort(np.where(finite, theta, np.inf), axis=-1, kind="stable")
    first = (np.arange(k)[None, :] * count[:, None]) // k
    spread = np.stack([first, first + ((count + 1) // 3)[:, None], first + ((2 * count + 1) // 3)[:, None]], -1)
    spread %= count[:, None, None]
    picks = np.take_along_axis(np.broadcast_to(order[:, None, :], (m, k, n)), spread, -1)  # (m, k, 3)
    bearings = np.take_along_axis(np.broadcast_to(theta[:, None, :], (m, k, n)), picks, -1).reshape(m * k, 3)
    grid = np.broadcast_to(points.reshape(-1, 1, n, 2), (m, k, n, 2))
    picked = np.take_along_axis(grid, picks[..., None], -2).reshape(m * k, 6)
    pose, value = _evaluate("triangulate", [bearings, picked], (m * k,), epsilon, keep_reliability=True)
    with np.errstate(invalid="ignore", over="ignore"):
        score = np.where(np.isfinite(pose).all(-1), value * _layout(picked)[1], np.inf).reshape(m, k)
    best = np.argmin(score, axis=-1)
    start = pose.reshape(m, k, 3)[np.arange(m), best]
    start[~np.isfinite(score[np.arange(m), best])] = np.nan
    return start


def _normal_equations(theta, weights, points, pose, ell):
    """At poses (rows, 3): the scaled Jacobian columns H̃x, H̃y (rows, n) (zero for missing
    bearings), the weighted cost Σ w r², the entries of Ñ = H̃ᵀWH̃ (n00 n01 n02 n11 n12 n22)
    and of g = H̃ᵀW r, r = wrap(θ − h(pose)), and the residual curvature s00, s01 of
    Σ w r ∇²h (position block: ∇²h = [[−2hx·hy, hx² − hy²], [hx² − hy², 2hx·hy]], scaled)."""
    h, rows = _bearing_to_landmark(pose[:, None, :], points)
    present = weights > 0
    hx = np.where(present, rows[..., 0, 0] * ell, 0.0)
    hy = np.where(present, rows[..., 0, 1] * ell, 0.0)
    r = np.where(present, _wrap_angle(np.where(present, theta - h, 0.0)), 0.0)
    wx, wy, wr = weights * hx, weights * hy, weights * r
    normal = ((wx * hx).sum(-1), (wx * hy).sum(-1), -wx.sum(-1), (wy * hy).sum(-1), -wy.sum(-1), weights.sum(-1))
    gradient = ((wx * r).sum(-1), (wy * r).sum(-1), -wr.sum(-1))
    curvature = ((wr * (-2.0 * hx * hy)).sum(-1), (wr * (hx * hx - hy * hy)).sum(-1))
    return hx, hy, (wr * r).sum(-1), normal, gradient, curvature


def _solve_3x3(entries, rhs):
    """(x, det) with x = A⁻¹ rhs for symmetric A given by its entries, by the adjugate."""
    n00, n01, n02, n11, n12, n22 = entries
    g0, g1, g2 = rhs
    c00, c01, c02 = n11 * n22 - n12 * n12, n02 * n12 - n01 * n22, n01 * n12 - n02 * n11
    c11, c12, c22 = n00 * n22 - n02 * n02, n01 * n02 - n00 * n12, n00 * n11 - n01 * n01
    det = n00 * c00 + n01 * c01 + n02 * c02
    return ((c00 * g0 + c01 * g1 + c02 * g2) / det, (c01 * g0 + c11 * g1 + c12 * g2) / det,
            (c02 * g0 + c12 * g1 + c22 * g2) / det), det  # fmt: skip


def _cost_bound(cost, weight):
    """The largest cost accepted after ``cost`` (Σw = weight): its rounding is no increase."""
    with np.errstate(invalid="ignore"):
        return cost * (1.0 + COST_SLACK) + COST_ROUNDING * np.sqrt(cost * weight) + COST_FLOOR * weight


def _gauss_newton(theta, weights, points, scale, start, n):
    """Damped Gauss–Newton on r_i = wrap(θi − h_i(s)) weighted by w_i (0: missing), per
    row, in coordinates scaled by ℓ (position/ℓ, heading): H̃ = H·diag(ℓ, ℓ, 1). A step that
    raises the cost is halved (from the last accepted pose); once the Gauss–Newton step is
    below NEWTON_BELOW (rad, predicted bearing change) the residual curvature is added (a
    Newton step) while that keeps the matrix positive definite, so that the last digits
    converge quadratically. Returns (pose (rows, 3), NaN where it failed; H̃x, H̃y (rows,
    n) and the entries of Ñ (rows, 6) at the converged pose)."""
    m = theta.shape[0]
    pose = start.copy()
    hx_out, hy_out = np.full((m, n), np.nan), np.full((m, n), np.nan)
    normal_out = np.full((m, 6), np.nan)
    done = np.zeros(m, dtype=bool)
    shared_points = points.ndim == 1
    grid = points.reshape(-1, n, 2)
    per_row_scale = np.ndim(scale) != 0
    base = start.copy()  # the last accepted pose
    base_cost = np.full(m, np.inf)
    step = np.zeros((m, 3))  # the step from the base, in scaled coordinates
    fraction = np.ones(m)
    active = np.flatnonzero(np.isfinite(start).all(-1))
    for _ in range(MAX_ITERATIONS):
        if not active.size:
            break
        ell = scale[active] if per_row_scale else scale
        w = weights[active]
        hx, hy, cost, normal, gradient, curvature = _normal_equations(
            theta[active],
            w,
            grid if shared_points else grid[active],
            pose[active],
            ell if not per_row_scale else ell[:, None],
        )
        accepted = cost <= _cost_bound(base_cost[active], normal[5])
        rejected = ~accepted & np.isfinite(cost)
        # accepted: the new base, and its step
        full, det = _solve_3x3(normal, gradient)
        moved = np.abs(full[0] * gradient[0] + full[1] * gradient[1] + full[2] * gradient[2]) / normal[5]
        n00, n01, n02, n11, n12, n22 = normal
        e00, e01, e11 = n00 - curvature[0], n01 - curvature[1], n11 + curvature[0]
        newton, newton_det = _solve_3x3((e00, e01, n02, e11, n12, n22), gradient)
        use_newton = (moved <= NEWTON_BELOW * NEWTON_BELOW) & (e00 > 0) & (e00 * e11 - e01 * e01 > 0) & (newton_det > 0)
        chosen = np.stack([np.where(use_newton, newton[k], full[k]) for k in range(3)], -1)
        # stationary to the tolerance converges, whatever the cost's rounding said
        converged = (moved <= STEP_TOLERANCE * STEP_TOLERANCE) & (det > 0)
        failed = (accepted & (~(det > 0) | ~np.isfinite(moved))) | ~(accepted | rejected)
        fraction[active[rejected]] *= 0.5
        failed |= rejected & (fraction[active] < MIN_FRACTION)
        took = active[accepted]
        base[took], base_cost[took] = pose[took], cost[accepted]
        step[took], fraction[took] = chosen[accepted], np.minimum(1.0, 2.0 * fraction[took])
        if converged.any():
            finished = active[converged]
            hx_out[finished], hy_out[finished] = hx[converged], hy[converged]
            normal_out[finished] = np.stack(normal, -1)[converged]
            done[finished] = True
        active = active[~converged & ~failed]
        ell_rows = scale[active] if per_row_scale else scale
        stretch = np.stack([ell_rows * np.ones(active.size), ell_rows * np.ones(active.size), np.ones(active.size)], -1)
        pose[active] = base[active] + fraction[active, None] * step[active] * stretch
    pose[~done] = np.nan
    return pose, hx_out, hy_out, normal_out


def _inverse_entries(entries):
    """(inverse entries (..., 6) in the same order, det) of symmetric 3×3 matrices given by
    their entries n00 n01 n02 n11 n12 n22, by the adjugate."""
    n00, n01, n02, n11, n12, n22 = np.moveaxis(entries, -1, 0)
    c00, c01, c02 = n11 * n22 - n12 * n12, n02 * n12 - n01 * n22, n01 * n12 - n02 * n11
    c11, c12, c22 = n00 * n22 - n02 * n02, n01 * n02 - n00 * n12, n00 * n11 - n01 * n01
    det = n00 * c00 + n01 * c01 + n02 * c02
    return np.stack([c00, c01, c02, c11, c12, c22], -1) / det[..., None], det


def _full(entries):
    """Symmetric (..., 3, 3) from entries (..., 6)."""
    e = [entries[..., k] for k in range(6)]
    return np.stack([e[0], e[1], e[2], e[1], e[3], e[4], e[2], e[4], e[5]], -1).reshape(entries.shape[:-1] + (3, 3))


def _many_rows(theta, finite, count, points, sigma, scale, epsilon, n, want):
    """Rows with more than three finite bearings: the maximum-likelihood pose by Gauss–Newton
    from the closed-form start, {output: (rows, ...)} for ``want``."""
    m = theta.shape[0]
    wrapped = _wrap_angle(np.where(finite, theta, 0.0))
    if sigma is None:
        weights, reference = finite.astype(float), np.ones(m)
    else:
        spread = np.broadcast_to(sigma, (m, n))
        reference = np.where(finite, spread, np.inf).min(-1)
        with np.errstate(under="ignore"):
            weights = np.where(finite, (reference[:, None] / spread) ** 2, 0.0)
    with np.errstate(all="ignore"):
        start = _start(wrapped, finite, count, points, epsilon, n)
        pose, hx, hy, normal = _gauss_newton(wrapped, weights, points, np.sqrt(scale), start, n)
        # geometry alone (equal weights): the relative position GDOP² and the singular test
        present = finite.astype(float)
        plain = np.stack(
            [(hx * hx).sum(-1), (hx * hy).sum(-1), -hx.sum(-1), (hy * hy).sum(-1), -hy.sum(-1), present.sum(-1)], -1
        )
        plain_inverse, plain_det = _inverse_entries(plain if sigma is not None else normal)
        gdop2 = plain_inverse[:, 0] + plain_inverse[:, 3]  # trace of the position block of (H̃ᵀH̃)⁻¹
        value = np.where(plain_det > 0, gdop2 / scale, np.inf)
        grid = points.reshape(-1, n, 2)
        gaps = (grid[..., 0] - pose[:, None, 0]) ** 2 + (grid[..., 1] - pose[:, None, 1]) ** 2
        clear = (
            np.where(finite, gaps, np.inf).min(-1) > (LANDMARK_CLEARANCE * LANDMARK_CLEARANCE) * scale
        ) | ~finite.any(-1)
        good = np.isfinite(pose).all(-1) & (value * scale * epsilon < 1.0) & clear
        inverse, det = _inverse_entries(normal)
        good &= (det > 0) & np.isfinite(inverse).all(-1)
        ell = np.broadcast_to(np.sqrt(scale), (m,))
        out = {}
        pose[:, 2] = _wrap_angle(pose[:, 2])
        out["pose"] = pose
        if "reliability" in want:
            out["reliability"] = np.where(np.isfinite(pose).all(-1), value, np.inf)
        stretch = np.stack([ell, ell, np.ones(m)], -1)  # diag(ℓ, ℓ, 1)
        inverse_full = _full(inverse) * stretch[:, :, None] * stretch[:, None, :]  # (HᵀWH)⁻¹, unscaled
        if "jacobian" in want:
            rows = np.stack([hx / ell[:, None], hy / ell[:, None], -present], -2)  # H (m, 3, n)
            out["jacobian"] = inverse_full @ (rows * weights[:, None, :])
        if "covariance" in want:
            out["covariance"] = inverse_full * (reference * reference)[:, None, None]
        for name in ("jacobian", "covariance"):
            if name in out:
                good &= np.isfinite(out[name].reshape(m, -1)).all(-1)
        for name, array in out.items():
            if name != "reliability":
                array[~good] = np.nan
    return out


# ---- n bearings: one row in Python floats (for a filter's per-step call) ----------------


def _layout_floats(flat):
    """(distinct, ℓ²) of flat landmark floats (x1, y1, ...), as _layout computes them."""
    count = len(flat) // 2
    size = max(1.0, max(abs(v) for v in flat)) * COINCIDENT
    closest, largest = math.inf, 0.0
    for i in range(count):
        xi, yi = flat[2 * i], flat[2 * i + 1]
        for j in range(i + 1, count):
            dx, dy = xi - flat[2 * j], yi - flat[2 * j + 1]
            gap = dx * dx + dy * dy
            closest, largest = min(closest, gap), max(largest, gap)
    return closest > size * size, largest


def _triplet_floats(bearings, flat, epsilon, jacobian):
    """The generated three-landmark kernel on three bearings and landmarks (flat 6), with
    the runtime's row test (_evaluate): (pose, J flat 9 or None, relative 1/|D|·ℓ²), or None."""
    try:
        if jacobian:
            pose, jac, value = _triangulate_with_jacobian_scalar(bearings, flat)
        else:
            (pose, value), jac = _triangulate_scalar(bearings, flat), ()
    except (ValueError, OverflowError, ZeroDivisionError):
        return None
    distinct, scale = _layout_floats(flat)
    relative = value * scale
    if not (distinct and relative * epsilon < 1.0 and all(map(math.isfinite, pose)) and all(map(math.isfinite, jac))):
        return None
    return pose, jac, relative


def _start_floats(theta, flat, epsilon):
    """_start of one row: theta the wrapped finite bearings, flat their landmarks."""
    k = len(theta)
    order = sorted(range(k), key=theta.__getitem__)
    a, b = (k + 1) // 3, (2 * k + 1) // 3
    best, best_score = None, math.inf
    for j in range(START_CANDIDATES):
        first = (j * k) // START_CANDIDATES
        picks = [order[first % k], order[(first + a) % k], order[(first + b) % k]]
        points = [c for i in picks for c in (flat[2 * i], flat[2 * i + 1])]
        found = _triplet_floats([theta[i] for i in picks], points, epsilon, False)
        if found is not None and found[2] < best_score:  # the first of equal scores, as argmin
            best, best_score = found[0], found[2]
    return best


def _normal_floats(theta, weights, flat, pose, ell):
    """_normal_equations of one row in floats: (H̃x, H̃y lists, cost, Ñ entries, g, curvature)."""
    hxs, hys = [], []
    n00 = n01 = n02 = n11 = n12 = n22 = g0 = g1 = g2 = s00 = s01 = cost = 0.0
    for i, t in enumerate(theta):
        w = weights[i]
        h, row = _bearing_to_landmark_scalar(pose, (flat[2 * i], flat[2 * i + 1]))
        hx, hy = row[0] * ell, row[1] * ell
        r = _wrap_angle_float(t - h)
        wx, wy, wr = w * hx, w * hy, w * r
        n00 += wx * hx
        n01 += wx * hy
        n02 -= wx
        n11 += wy * hy
        n12 -= wy
        n22 += w
        g0 += wx * r
        g1 += wy * r
        g2 -= wr
        s00 += wr * (-2.0 * hx * hy)
        s01 += wr * (hx * hx - hy * hy)
        cost += wr * r
        hxs.append(hx)
        hys.append(hy)
    return hxs, hys, cost, (n00, n01, n02, n11, n12, n22), (g0, g1, g2), (s00, s01)


def _solve_3x3_floats(entries, rhs):
    n00, n01, n02, n11, n12, n22 = entries
    g0, g1, g2 = rhs
    c00, c01, c02 = n11 * n22 - n12 * n12, n02 * n12 - n01 * n22, n01 * n12 - n02 * n11
    c11, c12, c22 = n00 * n22 - n02 * n02, n01 * n02 - n00 * n12, n00 * n11 - n01 * n01
    det = n00 * c00 + n01 * c01 + n02 * c02
    if not det > 0 or not math.isfinite(det):
        return None, (c00, c01, c02, c11, c12, c22), det
    return ((c00 * g0 + c01 * g1 + c02 * g2) / det, (c01 * g0 + c11 * g1 + c12 * g2) / det,
            (c02 * g0 + c12 * g1 + c22 * g2) / det), (c00, c01, c02, c11, c12, c22), det  # fmt: skip


def _gauss_newton_floats(theta, weights, flat, ell, start):
    """_gauss_newton of one row in floats: (pose, H̃x, H̃y, Ñ entries) or None."""
    pose = base = tuple(start)
    base_cost, step, fraction = math.inf, (0.0, 0.0, 0.0), 1.0
    for _ in range(MAX_ITERATIONS):
        hx, hy, cost, normal, gradient, curvature = _normal_floats(theta, weights, flat, pose, ell)
        if not math.isfinite(cost):
            return None
        full, _, _ = _solve_3x3_floats(normal, gradient)
        moved = math.inf if full is None else abs(full[0] * gradient[0] + full[1] * gradient[1] + full[2] * gradient[2])
        if moved / normal[5] <= STEP_TOLERANCE * STEP_TOLERANCE:
            return pose, hx, hy, normal
        bound = (
            math.inf
            if base_cost == math.inf
            else base_cost * (1.0 + COST_SLACK)
            + COST_ROUNDING * math.sqrt(base_cost * normal[5])
            + COST_FLOOR * normal[5]
        )
        if cost <= bound:
            if full is None or not math.isfinite(moved):
                return None
            moved /= normal[5]
            chosen = full
            if moved <= NEWTON_BELOW * NEWTON_BELOW:
                n00, n01, n02, n11, n12, n22 = normal
                e00, e01, e11 = n00 - curvature[0], n01 - curvature[1], n11 + curvature[0]
                if e00 > 0 and e00 * e11 - e01 * e01 > 0:
                    newton, _, _ = _solve_3x3_floats((e00, e01, n02, e11, n12, n22), gradient)
                    chosen = newton if newton is not None else full
            base, base_cost, step, fraction = pose, cost, chosen, min(1.0, 2.0 * fraction)
        else:
            fraction *= 0.5
            if fraction < MIN_FRACTION:
                return None
        pose = (base[0] + fraction * step[0] * ell, base[1] + fraction * step[1] * ell, base[2] + fraction * step[2])
    return None


def _ml_pose_floats(bearings, landmarks_flat, weights=None, start=None, scale=None, epsilon=DEFAULT_EPSILON):
    """One row of n bearings in plain Python floats, for a filter's per-step call: (sensor
    pose (x, y, ψ), ∂pose/∂θ flat row-major 3×n (zero columns for missing bearings), the
    information HᵀWH flat 3×3) or None where the row is NaN for triangulate. No checking.

    bearings: n floats, NaN (or beyond ±MAX_ANGLE) for a missing bearing; landmarks_flat:
    2n floats; weights: n floats 1/σi² (None: equal weights 1; 0: missing); start: a pose
    to start Gauss–Newton from (the filter's last one, say; None or a failure: the
    closed-form start); scale: ℓ² of all n landmarks (layout_scale, computed when None);
    epsilon: the singular threshold. No mount: compose with runtime.mount.robot_pose_floats.
    The same algorithm as the batch functions, in floats (its sums in plain order, so it
    agrees with them to rounding, not to the bit)."""
    n = len(bearings)
    used, theta, raw, chosen_weights, flat = [], [], [], [], []
    for i in range(n):
        value = bearings[i]
        w = 1.0 if weights is None else weights[i]
        if -MAX_ANGLE <= value <= MAX_ANGLE and w > 0:
            used.append(i)
            raw.append(value)
            theta.append(_wrap_angle_float(value))
            chosen_weights.append(w)
            flat += (landmarks_flat[2 * i], landmarks_flat[2 * i + 1])
    k = len(used)
    if k < 3:
        return None
    if scale is None:
        scale = _layout_floats(landmarks_flat)[1]
    jacobian = [0.0] * (3 * n)
    if k == 3:
        found = _triplet_floats(raw, flat, epsilon, True)
        if found is None:
            return None
        pose, jac, _ = found
        for r in range(3):
            for c, i in enumerate(used):
                jacobian[r * n + i] = jac[3 * r + c]
        information = [0.0] * 9
        for c in range(3):
            _, (hx, hy, hp) = _bearing_to_landmark_scalar(pose, (flat[2 * c], flat[2 * c + 1]))
            row = (hx, hy, hp)
            for a in range(3):
                for b in range(3):
                    information[3 * a + b] += chosen_weights[c] * row[a] * row[b]
        return tuple(pose), jacobian, information
    ell = math.sqrt(scale)
    reference = max(chosen_weights)
    relative = [w / reference for w in chosen_weights]
    solved = None
    if start is not None:
        solved = _gauss_newton_floats(theta, relative, flat, ell, start)
    if solved is None:
        closed = _start_floats(theta, flat, epsilon)
        if closed is None:
            return None
        solved = _gauss_newton_floats(theta, relative, flat, ell, closed)
        if solved is None:
            return None
    pose, hx, hy, normal = solved
    # the singular tests of _many_rows
    plain = (sum(a * a for a in hx), sum(a * b for a, b in zip(hx, hy)), -sum(hx), sum(b * b for b in hy), -sum(hy),
             float(k))  # fmt: skip
    _, plain_adjugate, plain_det = _solve_3x3_floats(plain, (0.0, 0.0, 0.0))
    if not plain_det > 0 or not (plain_adjugate[0] + plain_adjugate[3]) / plain_det * epsilon < 1.0:
        return None
    clearance = LANDMARK_CLEARANCE * LANDMARK_CLEARANCE * scale
    for c in range(k):
        dx, dy = flat[2 * c] - pose[0], flat[2 * c + 1] - pose[1]
        if not dx * dx + dy * dy > clearance:
            return None
    _, adjugate, det = _solve_3x3_floats(normal, (0.0, 0.0, 0.0))
    if not det > 0:
        return None
    c00, c01, c02, c11, c12, c22 = (a / det for a in adjugate)
    inverse = (
        (c00 * ell * ell, c01 * ell * ell, c02 * ell),
        (c01 * ell * ell, c11 * ell * ell, c12 * ell),
        (c02 * ell, c12 * ell, c22),
    )  # fmt: skip  (H̃ᵀW̃H̃)⁻¹ unscaled
    for c, i in enumerate(used):
        w = relative[c]
        row = (hx[c] / ell * w, hy[c] / ell * w, -w)
        for r in range(3):
            jacobian[r * n + i] = inverse[r][0] * row[0] + inverse[r][1] * row[1] + inverse[r][2] * row[2]
    n00, n01, n02, n11, n12, n22 = (a * reference for a in normal)
    information = [n00 / (ell * ell), n01 / (ell * ell), n02 / ell, n01 / (ell * ell), n11 / (ell * ell), n12 / ell,
                   n02 / ell, n12 / ell, n22]  # fmt: skip
    if not (all(map(math.isfinite, jacobian)) and all(map(math.isfinite, information))):
        return None
    return (pose[0], pose[1], _wrap_angle_float(pose[2])), jacobian, information


def _solve(bearings, landmarks, sigma, epsilon, want, *, need_sigma=False):
    """The n > 3 entry: validate, then per row the closed form (3 finite bearings), the ML
    pose (more) or NaN (fewer); {output: batch + shape} for ``want``, and the batch."""
    theta, n = _bearing_array(bearings, landmarks)
    points = finite_array("landmarks", real_array("landmarks", landmarks, (n, 2)))
    points = points.reshape(points.shape[:-2] + (2 * n,))
    sigma = _sigma_array(sigma, n, positive=True) if (sigma is not None or need_sigma) else None
    epsilon = positive_scalar("epsilon", epsilon)
    named = {"bearings": theta.shape[:-1], "landmarks": points.shape[:-1]}
    if sigma is not None:
        named["sigma"] = sigma.shape[:-1]
    batch = _batch_of(named)
    m = int(np.prod(batch, dtype=np.int64))
    theta = np.broadcast_to(theta, batch + (n,)).reshape(m, n)
    points = _rows(points, batch, 2 * n)
    sigma = None if sigma is None else _rows(sigma, batch, n)
    shapes = {"pose": (3,), "jacobian": (3, n), "covariance": (3, 3), "reliability": ()}
    out = {name: np.full((m,) + shapes[name], np.nan) for name in ("pose",) + tuple(want)}
    with np.errstate(all="ignore"):
        theta = _without_huge(theta)
        finite = np.isfinite(theta)
        count = finite.sum(-1)
    for select, solver in ((count == 3, _three_rows), (count > 3, _many_rows)):
        index = np.flatnonzero(select)
        if not index.size:
            continue
        part_points = points if points.ndim == 1 else points[index]
        part_sigma = None if sigma is None else (sigma if sigma.ndim == 1 else sigma[index])
        if solver is _three_rows:
            part = solver(theta[index], finite[index], part_points, part_sigma, epsilon, n, want)
        else:
            scale = _layout(part_points)[1]
            part = solver(theta[index], finite[index], count[index], part_points, part_sigma, scale, epsilon, n, want)
        for name, array in out.items():
            array[index] = part[name]
    return {name: array.reshape(batch + array.shape[1:]) for name, array in out.items()}, batch


def _robot(pose, mount, jacobian=None, covariance=None):
    """The robot pose p = s ⊕ m⁻¹ of sensor poses s, with ∂p/∂θ = (∂p/∂s) J and (∂p/∂s) C
    (∂p/∂s)ᵀ (runtime.mount.robot_pose)."""
    from .mount import robot_pose

    with np.errstate(all="ignore"):
        robot, chain = robot_pose(pose, np.asarray(mount))
        if jacobian is not None:
            jacobian = chain @ jacobian
        if covariance is not None:
            covariance = chain @ covariance @ np.swapaxes(chain, -1, -2)
    return robot, jacobian, covariance


def _check_sigma_3(sigma, batch_of):
    """Validate an (unused) sigma given to a three-bearing triangulate: its pose and
    Jacobian do not depend on the weights."""
    if sigma is not None:
        array = nonnegative_array("sigma", sigma, 3)
        _batch_of({**batch_of, "sigma": array.shape[:-1]})


# ---- the public API ------------------------------------------------------------------


def triangulate(bearings, landmarks, *, sigma=None, mount=None, epsilon=DEFAULT_EPSILON):
    """Poses (..., 3) = (x, y, ψ) from bearings (..., n), n >= 3 (NaN: missing), and
    landmarks (n, 2) or (..., n, 2). Three bearings: the two-circle homogeneous form of
    ToTal (docs/mathematics.md, "Triangulation"). More: the maximum-likelihood pose under
    independent Gaussian bearing noise of standard deviations sigma (scalar or (..., n);
    None: equal), by Gauss–Newton from a closed-form start (docs/triangulation-n.md). A row
    with fewer than three finite bearings is NaN; with exactly three, the closed form on
    them. With a mount (the sensor's pose in the robot frame) the bearings are the
    sensor's and the robot pose is returned."""
    theta, n = _bearing_array(bearings, landmarks)
    if n == 3:
        (pose,) = _run("triangulate", epsilon, bearings=theta, landmarks=landmarks)
        _check_sigma_3(sigma, {"bearings": theta.shape[:-1]})
        checked = _mount(mount)
    else:
        checked = _mount(mount)
        pose = _solve(theta, landmarks, sigma, epsilon, ())[0]["pose"]
    return pose if checked is None else _robot(pose, checked)[0]


def triangulate_with_jacobian(bearings, landmarks, *, sigma=None, mount=None, epsilon=DEFAULT_EPSILON):
    """Poses (..., 3) and J = ∂(x, y, ψ)/∂θ, shape (..., 3, n): H⁻¹ for three bearings
    (docs/mathematics.md, "J = H⁻¹ by the inverse function theorem"), (HᵀWH)⁻¹HᵀW for more
    (W = diag 1/σ², zero columns for missing bearings), chained through the mount."""
    theta, n = _bearing_array(bearings, landmarks)
    if n == 3:
        pose, jacobian = _run("triangulate_with_jacobian", epsilon, bearings=theta, landmarks=landmarks)
        _check_sigma_3(sigma, {"bearings": theta.shape[:-1]})
        checked = _mount(mount)
    else:
        checked = _mount(mount)
        out = _solve(theta, landmarks, sigma, epsilon, ("jacobian",))[0]
        pose, jacobian = out["pose"], out["jacobian"]
    if checked is None:
        return pose, jacobian
    pose, jacobian, _ = _robot(pose, checked, jacobian=jacobian)
    return pose, jacobian


def pose_covariance(bearings, landmarks, sigma, *, mount=None, epsilon=DEFAULT_EPSILON):
    """First-order covariance, shape (..., 3, 3); sigma scalar or (..., n) rad. Three
    bearings: J diag(σ²) Jᵀ (Font-Llagunes & Batlle 2009, Section 3); more: (HᵀWH)⁻¹, W =
    diag 1/σ² over the finite bearings (sigma positive); chained through the mount."""
    theta, n = _bearing_array(bearings, landmarks)
    if n == 3:
        (covariance,) = _run("pose_covariance", epsilon, bearings=theta, landmarks=landmarks, sigma=sigma)
        checked = _mount(mount)
        if checked is None:
            return covariance
        pose = triangulate(theta, landmarks, epsilon=epsilon)
    else:
        checked = _mount(mount)
        out = _solve(theta, landmarks, sigma, epsilon, ("covariance",), need_sigma=True)[0]
        if checked is None:
            return out["covariance"]
        pose, covariance = out["pose"], out["covariance"]
    return _robot(pose, checked, covariance=covariance)[2]


def pose_bias(bearings, landmarks, sigma, *, epsilon=DEFAULT_EPSILON):
    """Second-order bias E[pose estimate − pose] ≈ ½ Σk ∂²pose/∂θk² σk², shape (..., 3)
    (Font-Llagunes & Batlle 2009, Section 3). Three bearings only."""
    (bias,) = _run("pose_bias", epsilon, bearings=bearings, landmarks=landmarks, sigma=sigma)
    return bias


def reliability(bearings, landmarks):
    """Three bearings: Pierlot's reliability 1/|D| (1/m²), shape (...), +inf where the
    bearings admit no consistent pose or two landmarks coincide; on the singular circle
    infinite, NaN, or finite but far above any threshold (|D| is then rounding, a few ulps
    of ℓ²); NaN where a bearing is not finite.

    n > 3 bearings (NaN: missing), per row: NaN with fewer than three finite bearings;
    with three, the 1/|D| of those; with more, G²/ℓ², G² = trace of the position block of
    (HᵀH)⁻¹ at the ML pose (the squared position GDOP, m² per rad²), ℓ² = layout_scale:
    the same units and the same singular rule (reliability·ℓ²·epsilon >= 1) as 1/|D|
    (docs/triangulation-n.md, "Reliability"); +inf where no pose is found."""
    theta, n = _bearing_array(bearings, landmarks)
    if n != 3:
        return _solve(theta, landmarks, None, DEFAULT_EPSILON, ("reliability",))[0]["reliability"]
    rows, batch, _ = _prepare("triangulate", {"bearings": theta, "landmarks": landmarks}, DEFAULT_EPSILON)
    rows[0] = _without_huge(rows[0])
    _, value = _evaluate("triangulate", rows, batch, DEFAULT_EPSILON, keep_reliability=True)
    with np.errstate(all="ignore"):
        value = np.where(np.isfinite(rows[0]).all(axis=-1), value.reshape(-1), np.nan)
        value = np.where(distinct_landmarks(rows[1]), value, np.inf)
    return np.broadcast_to(value, (int(np.prod(batch, dtype=np.int64)),)).reshape(batch)


def bearings_from_pose(pose, landmarks, *, mount=None):
    """Bearings (..., n), wrapped to (−π, π], seen from poses (..., 3) to n landmarks
    (..., n, 2): θi = atan2(yi − y, xi − x) − ψ; with a mount, from the sensor pose
    s = p ⊕ m, in the sensor frame."""
    pose = real_array("pose", pose, (3,))
    landmarks = finite_array("landmarks", real_array("landmarks", landmarks, (2,)))
    if landmarks.ndim < 2:
        raise ValueError(f"landmarks must have shape (..., n, 2), got {landmarks.shape}")
    checked = _mount(mount)
    if checked is not None:
        from .mount import sensor_pose

        pose = sensor_pose(pose, np.asarray(checked))[0]
    dx = landmarks[..., 0] - pose[..., None, 0]
    dy = landmarks[..., 1] - pose[..., None, 1]
    return wrap_angle(np.arctan2(dy, dx) - pose[..., None, 2])


def wrap_angle(angle):
    """Angles wrapped onto (−π, π] by floor-mod: a − 2π·ceil((a − π)/2π), the quotient's
    rounding folded back (the generated kernels' own wrap, _helpers._wrap_angle)."""
    return _wrap_angle(np.asarray(angle, dtype=float))
