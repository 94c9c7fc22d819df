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

import numpy as np

from ..generated.py import triangulation as generated
from ..generated.py._helpers import _wrap_angle
from .validation import finite_array, positive_scalar, real_array, sigma_array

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


_NO_SIGMA = object()


def _prepare(bearings, landmarks, epsilon, sigma=_NO_SIGMA):
    """Validated inputs as (n, k) row arrays, or (k,) when shared by every row."""
    bearings = real_array("bearings", bearings, (3,))
    landmarks = finite_array("landmarks", real_array("landmarks", landmarks, (3, 2)))
    epsilon = positive_scalar("epsilon", epsilon)
    inputs = [bearings, landmarks.reshape(landmarks.shape[:-2] + (6,))]
    names = ["bearings", "landmarks"]
    if sigma is not _NO_SIGMA:
        if sigma is None:
            raise ValueError("sigma must be a scalar or have shape (..., 3), got None")
        inputs.append(sigma_array(sigma))
        names.append("sigma")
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


def _squared_gaps(landmarks):
    """The three squared distances between the landmarks (..., 6), as the C computes
    them, and the coordinates."""
    landmarks = np.asarray(landmarks)
    columns = [landmarks[..., k] for k in range(6)]
    gaps = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        dx, dy = columns[2 * i] - columns[2 * j], columns[2 * i + 1] - columns[2 * j + 1]
        gaps.append(dx * dx + dy * dy)
    return gaps, columns


def _layout(landmarks):
    """(distinct_landmarks, layout_scale) of landmarks (..., 6), from one set of gaps."""
    with np.errstate(over="ignore", invalid="ignore"):
        gaps, columns = _squared_gaps(landmarks)
        size = np.abs(columns[0])
        for column in columns[1:]:
            size = np.maximum(size, np.abs(column))
        size = COINCIDENT * np.maximum(1.0, size)
        distinct = np.minimum(np.minimum(gaps[0], gaps[1]), gaps[2]) > size * size
        return distinct, np.maximum(np.maximum(gaps[0], gaps[1]), gaps[2])


def distinct_landmarks(landmarks):
    """True where no two of the three landmarks (..., 6) coincide (see COINCIDENT)."""
    return _layout(landmarks)[0]


def layout_scale(landmarks):
    """ℓ² (m²), the largest squared distance between two of the landmarks, (..., 6) or
    (..., 3, 2): the scale of D that epsilon is relative to (+inf when it overflows)."""
    landmarks = np.asarray(landmarks, dtype=float)
    if landmarks.shape[-2:] == (3, 2):
        landmarks = landmarks.reshape(landmarks.shape[:-2] + (6,))
    return _layout(landmarks)[1]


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


def _evaluate(name, rows, batch, epsilon, shapes, keep_reliability=False):
    """Run the generated kernel ``name`` chunk by chunk, straight into the result arrays;
    NaN rows where singular or non-finite. With ``keep_reliability`` the reliability of
    every row (batch shape) comes last in the results, as the kernel computed it.

    A row is good when reliability·ℓ²·epsilon < 1 (false for NaN: a NaN or infinite
    bearing makes every sine, hence the reliability, NaN), its landmarks are distinct and
    every output entry is finite. Only chunks with a bad row pay for the per-row masks.
    """
    n = int(np.prod(batch, dtype=np.int64))
    results = [np.empty((n,) + shape) for shape in shapes]
    reliability = np.empty(n if keep_reliability else min(n, CHUNK))
    bearings, landmarks = rows[0], rows[1]
    if n >= IN_PLACE_ROWS:
        kernel, work = getattr(generated, name + "_into"), getattr(generated, name + "_workspace")(min(n, CHUNK))
    else:
        kernel, work = getattr(generated, name), None
    with np.errstate(all="ignore"):
        shared = landmarks.ndim == 1
        if shared:  # one layout test and threshold for every chunk
            distinct, scale = _layout(landmarks)
            distinct, threshold = bool(distinct), float(scale) * epsilon
        for start in range(0, n, CHUNK):
            stop = min(start + CHUNK, n)
            count = stop - start
            inputs = [a if a.ndim == 1 else a[start:stop] for a in rows]
            inputs[0] = _without_huge(inputs[0])  # per chunk, while the chunk is in cache
            values = [r[start:stop] for r in results]
            chunk_reliability = reliability[start:stop] if keep_reliability else reliability[:count]
            out = (*values, chunk_reliability)
            if work is None:
                kernel(*inputs, out=out)
            else:
                if bearings.ndim == 1:  # the in-place kernels take the bearings as rows
                    inputs[0] = np.broadcast_to(inputs[0], (count, 3))
                kernel(*inputs, out=out, work=work if count == CHUNK else tuple(w[:count] for w in work))
            if shared and distinct and _all_good(chunk_reliability, threshold, values):
                continue  # the usual case: no per-row masks
            if not shared:
                distinct, scale = _layout(inputs[1])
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


def _run(name, shapes, bearings, landmarks, epsilon, sigma=_NO_SIGMA):
    rows, batch, epsilon = _prepare(bearings, landmarks, epsilon, sigma)
    return _evaluate(name, rows, batch, epsilon, shapes)


def triangulate(bearings, landmarks, *, epsilon=DEFAULT_EPSILON):
    """Poses (..., 3) = (x, y, ψ) from bearings (..., 3) and landmarks (3, 2): the two-circle
    homogeneous form of ToTal (docs/mathematics.md, "Triangulation")."""
    (pose,) = _run("triangulate", [(3,)], bearings, landmarks, epsilon)
    return pose


def triangulate_with_jacobian(bearings, landmarks, *, epsilon=DEFAULT_EPSILON):
    """Poses (..., 3) and J = ∂(x, y, ψ)/∂(θ1, θ2, θ3) = H⁻¹ at the pose, shape (..., 3, 3)
    (docs/mathematics.md, "J = H⁻¹ by the inverse function theorem")."""
    pose, jacobian = _run("triangulate_with_jacobian", [(3,), (3, 3)], bearings, landmarks, epsilon)
    return pose, jacobian


def pose_covariance(bearings, landmarks, sigma, *, epsilon=DEFAULT_EPSILON):
    """First-order covariance J diag(σ²) Jᵀ, shape (..., 3, 3); sigma scalar or (..., 3) rad
    (Font-Llagunes & Batlle 2009, Section 3)."""
    (covariance,) = _run("pose_covariance", [(3, 3)], bearings, landmarks, epsilon, sigma)
    return covariance


def pose_bias(bearings, landmarks, sigma, *, epsilon=DEFAULT_EPSILON):
    """Second-order bias E[pose estimate − pose] ≈ ½ Σk ∂²pose/∂θk² σk², shape (..., 3)
    (Font-Llagunes & Batlle 2009, Section 3)."""
    (bias,) = _run("pose_bias", [(3,)], bearings, landmarks, epsilon, sigma)
    return bias


def reliability(bearings, landmarks):
    """Pierlot's reliability 1/|D| (1/m²), shape (...), +inf where the bearings admit no
    consistent pose or two landmarks coincide; on the singular circle infinite,
    NaN, or finite but far above any threshold (|D| is then rounding, a few ulps of ℓ²);
    NaN where a bearing is not finite."""
    rows, batch, _ = _prepare(bearings, landmarks, DEFAULT_EPSILON)
    rows[0] = _without_huge(rows[0])
    _, value = _evaluate("triangulate", rows, batch, DEFAULT_EPSILON, [(3,)], keep_reliability=True)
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
