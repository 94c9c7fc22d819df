"""Vectorized triangulation from bearings: pose, Jacobian, covariance and bias.

Every function takes bearings of shape (..., n), n >= 3 (rad, sensor frame, CCW positive;
they may be unwrapped) and landmarks of shape (n, 2) or (..., n, 2) (m), broadcast against
each other. The heading comes out wrapped to (−π, π]. Three bearings are the closed form
(the generated kernels, unchanged); more are the maximum-likelihood pose under independent
Gaussian bearing noise, by the solver of runtime.pose_solver from a closed-form start (NaN
bearings are missing: fewer than three finite is a NaN row, exactly three the closed form
on them; docs/triangulation-n.md). With a mount (runtime.mount) the bearings are the sensor's and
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
three finite bearings is NaN when the solver does not converge (pose_solver.MAX_ITERATIONS),
when the relative squared position GDOP·epsilon >= 1 (reliability), or when the pose is
within pose_solver.LANDMARK_CLEARANCE·ℓ of a landmark it sees. Wrong shapes or types, non-finite
landmarks or sigma, negative sigma (zero too for n > 3, where 1/σ² weights), a bad mount
and a non-positive epsilon raise ValueError naming the argument.
"""

import functools

import numpy as np

from ..generated.py import registry
from ..generated.py._helpers import _wrap_angle
from . import pose_solver
from .mount import ZERO_MOUNT, checked_mount, is_zero, robot_pose
from .validation import MAX_ANGLE, finite_array, nonnegative_array, positive_scalar, real_array

DEFAULT_EPSILON = 1e-9
"""Default singular threshold, relative: a row is singular when |D| <= epsilon·ℓ², i.e.
reliability·ℓ²·epsilon >= 1 (ℓ² from layout_scale). D scales with the layout's size
squared, so the threshold means the same for landmarks 1 cm or 1000 km apart."""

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

START_CANDIDATES = 4
"""Triplets of bearings tried for the closed-form start of an n > 3 row (spread around the
robot in angle; the one with the smallest relative 1/|D| starts the solver)."""

_bearing_terms = registry.kernel("bearing_normal_terms")
_detection_bearing = registry.kernel("detection_bearing")


def _mount(mount):
    """The checked mount as a tuple, or None for no mount or the zero mount (nothing to do)."""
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


# ---- n bearings: rows by their count of bearings ------------------------------------------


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


def _relative_weights(finite, sigma, weights):
    """(w (rows, n), unit (rows,)): the weights relative to each row's largest over its
    finite bearings (1) and zero for the others, and the variance of weight 1 (σ² of the
    smallest σ, or 1/the largest weight): from sigma (..., n), weights (1/σ²), or neither
    (equal)."""
    m, n = finite.shape
    if sigma is None and weights is None:
        return finite.astype(float), np.ones(m)
    with np.errstate(under="ignore", divide="ignore", invalid="ignore"):
        if sigma is not None:
            reference = np.where(finite, np.broadcast_to(sigma, (m, n)), np.inf).min(-1)
            return np.where(finite, (reference[:, None] / np.broadcast_to(sigma, (m, n))) ** 2, 0.0), reference**2
        weights = np.where(finite, np.broadcast_to(weights, (m, n)), 0.0)
        largest = weights.max(-1)
        return weights / largest[:, None], 1.0 / largest


def _many_rows(theta, finite, count, points, weights, unit, scale, epsilon, n, want, start=None):
    """Rows with more than three finite bearings: the maximum-likelihood pose by the solver
    (runtime.pose_solver) from ``start`` (rows, 3) where it converges, else from the
    closed-form start; weights relative (_relative_weights) with ``unit`` the variance of
    weight 1. {output: (rows, ...)} for ``want`` (and "information", Σ HᵀH/σ²)."""
    m = theta.shape[0]
    wrapped = _wrap_angle(np.where(finite, theta, 0.0))
    landmarks = points.reshape(n, 2) if points.ndim == 1 else points.reshape(m, n, 2)
    asked = "jacobian" in want

    def fit(rows, starts):
        part = landmarks if landmarks.ndim == 2 else landmarks[rows]
        scales = scale if np.ndim(scale) == 0 else scale[rows]
        return pose_solver.solve(
            wrapped[rows], weights[rows], part, starts, scales, epsilon=epsilon, pose_jacobian=asked
        )

    everything = np.arange(m)
    fits, pending = [], everything
    if start is not None:
        fits.append((everything, fit(everything, start)))
        pending = np.flatnonzero(np.isnan(fits[0][1].pose).any(-1))
    if pending.size:
        part_points = points if points.ndim == 1 else points[pending]
        with np.errstate(all="ignore"):
            closed = _start(wrapped[pending], finite[pending], count[pending], part_points, epsilon, n)
        fits.append((pending, fit(pending, closed)))
    out = {"pose": np.full((m, 3), np.nan)}
    for name, shape in (("jacobian", (3, n)), ("covariance", (3, 3)), ("information", (3, 3)), ("reliability", ())):
        if name in want:
            out[name] = np.full((m,) + shape, np.inf if name == "reliability" else np.nan)
    for rows, solved in fits:  # the retried rows last: they replace the first attempt's NaN
        out["pose"][rows] = solved.pose
        with np.errstate(all="ignore"):
            values = {
                "jacobian": solved.pose_jacobian,
                "covariance": solved.covariance * unit[rows, None, None],
                "information": solved.information / unit[rows, None, None],
                "reliability": solved.reliability,
            }
        for name in out.keys() - {"pose"}:
            out[name][rows] = values[name]
    good = np.isfinite(out["pose"]).all(-1)
    for name in ("jacobian", "covariance", "information"):
        if name in out:
            good &= np.isfinite(out[name].reshape(m, -1)).all(-1)
    for name, array in out.items():
        if name != "reliability":
            array[~good] = np.nan
    return out


def _information(theta, finite, points, weights, unit, pose, n):
    """Σ w HᵀH/unit (rows, 3, 3) at poses (rows, 3) of the finite bearings (the generated
    normal terms, summed): the closed form's information for fit_rows."""
    landmarks = points.reshape(-1, n, 2)
    with np.errstate(all="ignore"):
        normal = _bearing_terms(pose[:, None, :], landmarks, theta[..., None], weights[..., None])[4]
        normal = np.where(finite[..., None], normal, 0.0).sum(-2)
    return pose_solver.full_matrix(normal) / unit[:, None, None]


def _by_count(theta, points, sigma, weights, scale, epsilon, n, want, start=None):
    """Per row of bearings (rows, n) (NaN or beyond ±MAX_ANGLE: missing): NaN with fewer
    than three finite, the closed form on exactly three, the ML pose on more;
    {output: (rows, ...)} for ``want``. points (2n,) or (rows, 2n); sigma or weights (or
    neither: equal); scale ℓ² of the landmarks, computed when None; start (rows, 3) or None."""
    m = theta.shape[0]
    shapes = {"pose": (3,), "jacobian": (3, n), "covariance": (3, 3), "information": (3, 3), "reliability": ()}
    out = {name: np.full((m,) + shapes[name], np.nan) for name in ("pose",) + tuple(want)}
    with np.errstate(all="ignore"):
        theta = _without_huge(theta)
        finite = np.isfinite(theta)
        if weights is not None:
            finite &= np.broadcast_to(weights, (m, n)) > 0
        count = finite.sum(-1)
    for three, select in ((True, count == 3), (False, count > 3)):
        index = np.flatnonzero(select)
        if not index.size:
            continue
        part_points = points if points.ndim == 1 else points[index]
        part_sigma = None if sigma is None else (sigma if sigma.ndim == 1 else sigma[index])
        part_weights = None if weights is None else (weights if np.ndim(weights) == 1 else weights[index])
        relative, unit = _relative_weights(finite[index], part_sigma, part_weights)
        if three:
            part = _three_rows(theta[index], finite[index], part_points, part_sigma, epsilon, n, want)
            if "information" in want:
                part["information"] = _information(
                    _wrap_angle(np.where(finite[index], theta[index], 0.0)), finite[index], part_points, relative,
                    unit, part["pose"], n,
                )  # fmt: skip
        else:
            part_scale = _layout(part_points)[1] if scale is None else scale
            part_start = None if start is None else start[index]
            part = _many_rows(
                theta[index], finite[index], count[index], part_points, relative, unit, part_scale, epsilon, n, want,
                part_start,
            )  # fmt: skip
        for name, array in out.items():
            array[index] = part[name]
    return out


def fit_rows(bearings, landmarks, *, weights=None, start=None, scale=None, epsilon=DEFAULT_EPSILON):
    """The triangulation of rows of n bearings with explicit weights and a start, without
    checking: for a filter keeping all n bearings (runtime.all_bearings), warm-started at
    its last pose, and for the C's n-bearing triangulation to be held to.

    bearings (m, n) (NaN or beyond ±MAX_ANGLE: missing); landmarks (n, 2); weights None
    (equal) or (n,) or (m, n) 1/σi² (0: missing); start None or (m, 3): the solver starts
    there, and from the closed-form start where that fails; scale ℓ² (layout_scale of the
    landmarks, computed when None). Returns (sensor poses (m, 3), ∂pose/∂θ (m, 3, n), the
    information HᵀWH (m, 3, 3)), NaN rows where triangulate's are. No mount: compose with
    runtime.mount.robot_pose."""
    theta = np.asarray(bearings, dtype=float)
    n = theta.shape[-1]
    points = np.asarray(landmarks, dtype=float).reshape(2 * n)
    weights = None if weights is None else np.asarray(weights, dtype=float)
    start = None if start is None else np.asarray(start, dtype=float).reshape(-1, 3)
    out = _by_count(theta, points, None, weights, scale, epsilon, n, ("jacobian", "information"), start)
    return out["pose"], out["jacobian"], out["information"]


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
    out = _by_count(theta, points, sigma, None, None, epsilon, n, tuple(want))
    return {name: array.reshape(batch + array.shape[1:]) for name, array in out.items()}, batch


def _robot(pose, mount, jacobian=None, covariance=None):
    """The robot pose p = s ⊕ m⁻¹ of sensor poses s, with ∂p/∂θ = (∂p/∂s) J and (∂p/∂s) C
    (∂p/∂s)ᵀ (runtime.mount.robot_pose)."""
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
    s = p ⊕ m, in the sensor frame (the generated detection_bearing, offset m)."""
    pose = real_array("pose", pose, (3,))
    landmarks = finite_array("landmarks", real_array("landmarks", landmarks, (2,)))
    if landmarks.ndim < 2:
        raise ValueError(f"landmarks must have shape (..., n, 2), got {landmarks.shape}")
    checked = _mount(mount)
    offset = np.array(ZERO_MOUNT if checked is None else checked)
    with np.errstate(all="ignore"):
        bearings, _ = _detection_bearing(pose[..., None, :], offset, landmarks)
    return bearings


def wrap_angle(angle):
    """Angles wrapped onto (−π, π] by floor-mod: a − 2π·ceil((a − π)/2π), the quotient's
    rounding folded back (the generated kernels' own wrap, _helpers._wrap_angle)."""
    return _wrap_angle(np.asarray(angle, dtype=float))
