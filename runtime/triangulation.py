"""Vectorized triangulation from bearings: pose, Jacobian, covariance and bias.

Every function takes bearings of shape (..., 3) (rad, robot frame, CCW positive; they may
be unwrapped) and landmarks of shape (3, 2) or (..., 3, 2) (m), broadcast against each
other. The heading comes out wrapped to (−π, π].

Singular rows are NaN, never an exception: a row is NaN when a bearing is NaN or
infinite, when |D| <= epsilon·ℓ² (the robot is on or near the circle through the three
landmarks; D is Pierlot's determinant, 1/|D| the reliability, ℓ the largest distance
between two landmarks, see layout_scale), when two landmarks coincide (see COINCIDENT;
D does not see that), when the bearings admit no consistent pose (reliability +inf: the
circle construction reproduces their differences only modulo π, or returns a position
within about 1e-9 ℓ of a landmark, where that landmark's bearing is undefined), or when a
result overflows. A robot in line with two landmarks (a bearing difference of
0 or π) is *not* singular and is triangulated exactly. Wrong shapes or types, and
non-finite landmarks or sigma, raise ValueError naming the argument.
"""

import functools

import numpy as np

from ..generated.py import registry
from ..generated.py._helpers import _wrap_angle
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


def triangulate(bearings, landmarks, *, epsilon=DEFAULT_EPSILON):
    """Poses (..., 3) = (x, y, ψ) from bearings (..., 3) and landmarks (3, 2): the two-circle
    homogeneous form of ToTal (docs/mathematics.md, "Triangulation")."""
    (pose,) = _run("triangulate", epsilon, bearings=bearings, landmarks=landmarks)
    return pose


def triangulate_with_jacobian(bearings, landmarks, *, epsilon=DEFAULT_EPSILON):
    """Poses (..., 3) and J = ∂(x, y, ψ)/∂(θ1, θ2, θ3) = H⁻¹ at the pose, shape (..., 3, 3)
    (docs/mathematics.md, "J = H⁻¹ by the inverse function theorem")."""
    pose, jacobian = _run("triangulate_with_jacobian", epsilon, bearings=bearings, landmarks=landmarks)
    return pose, jacobian


def pose_covariance(bearings, landmarks, sigma, *, epsilon=DEFAULT_EPSILON):
    """First-order covariance J diag(σ²) Jᵀ, shape (..., 3, 3); sigma scalar or (..., 3) rad
    (Font-Llagunes & Batlle 2009, Section 3)."""
    (covariance,) = _run("pose_covariance", epsilon, bearings=bearings, landmarks=landmarks, sigma=sigma)
    return covariance


def pose_bias(bearings, landmarks, sigma, *, epsilon=DEFAULT_EPSILON):
    """Second-order bias E[pose estimate − pose] ≈ ½ Σk ∂²pose/∂θk² σk², shape (..., 3)
    (Font-Llagunes & Batlle 2009, Section 3)."""
    (bias,) = _run("pose_bias", epsilon, bearings=bearings, landmarks=landmarks, sigma=sigma)
    return bias


def reliability(bearings, landmarks):
    """Pierlot's reliability 1/|D| (1/m²), shape (...), +inf where the bearings admit no
    consistent pose or two landmarks coincide; on the singular circle infinite,
    NaN, or finite but far above any threshold (|D| is then rounding, a few ulps of ℓ²);
    NaN where a bearing is not finite."""
    rows, batch, _ = _prepare("triangulate", {"bearings": bearings, "landmarks": landmarks}, DEFAULT_EPSILON)
    rows[0] = _without_huge(rows[0])
    _, value = _evaluate("triangulate", rows, batch, DEFAULT_EPSILON, keep_reliability=True)
    with np.errstate(all="ignore"):
        value = np.where(np.isfinite(rows[0]).all(axis=-1), value.reshape(-1), np.nan)
        value = np.where(distinct_landmarks(rows[1]), value, np.inf)
    return np.broadcast_to(value, (int(np.prod(batch, dtype=np.int64)),)).reshape(batch)


def bearings_from_pose(pose, landmarks):
    """Bearings (..., n), wrapped to (−π, π], seen from poses (..., 3) to n landmarks
    (..., n, 2): θi = atan2(yi − y, xi − x) − ψ."""
    pose = real_array("pose", pose, (3,))
    landmarks = finite_array("landmarks", real_array("landmarks", landmarks, (2,)))
    if landmarks.ndim < 2:
        raise ValueError(f"landmarks must have shape (..., n, 2), got {landmarks.shape}")
    dx = landmarks[..., 0] - pose[..., None, 0]
    dy = landmarks[..., 1] - pose[..., None, 1]
    return wrap_angle(np.arctan2(dy, dx) - pose[..., None, 2])


def wrap_angle(angle):
    """Angles wrapped onto (−π, π] by floor-mod: a − 2π·ceil((a − π)/2π), the quotient's
    rounding folded back (the generated kernels' own wrap, _helpers._wrap_angle)."""
    return _wrap_angle(np.asarray(angle, dtype=float))
