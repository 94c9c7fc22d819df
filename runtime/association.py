"""Bearings to mapped landmarks from a pose, gating of unidentified detections, and the
pose from a window of detections (start-up and recovery). NumPy only.

A detection j seen at time tj is written relative to the pose P wanted at the current
time: the sensor was at Sj = P ⊕ Fj, with Fj = Ej ⊕ mount and Ej the dead-reckoned
displacement from now back to tj (O_now⁻¹ ⊕ O_j of the odometry). The bearing model is
βj = atan2(Ly − Sj,y, Lx − Sj,x) − (ψ + Fj,ψ), its Jacobian with respect to P in closed form
and its range (``bearings_and_jacobian``: the generated detection_bearing_jacobian,
derive/bearing_fit.py). Association uses it with Fj = mount (one instant); the start-up
solves for P from many detections (the ML pose of runtime.pose_solver, ``fit_pose``), with
ids or, without them, from hypotheses of which landmarks three detections saw, verified
against the others.
"""

import itertools
import math

import numpy as np

from ..generated.py import registry
from ..generated.py._helpers import _wrap_angle_float
from . import pose_solver, se2
from .landmark_grid import LandmarkGrid
from .triangulation import DEFAULT_EPSILON, layout_scale, triangulate, wrap_angle

_TWO_PI = 2.0 * math.pi

PRESCREEN = 12
"""The hypotheses are first scored on this many of the latest detections ..."""

KEEP = 64
"""... and this many of the best then on all of them."""

_detection_bearing = registry.kernel("detection_bearing")
_detection_bearing_jacobian, _detection_workspace = registry.in_place_kernel("detection_bearing_jacobian")


def bearings_and_jacobian(pose, offsets, points):
    """(β (...), H (..., 3), r (...)) of bearings from sensors at pose ⊕ offsets to points:
    the generated detection_bearing_jacobian (in place, a row per point). pose (..., 3)
    broadcast against offsets (..., 3) and points (..., 2); β wrapped, H = ∂β/∂pose, r the
    range."""
    pose, offsets, points = (np.asarray(v, dtype=float) for v in (pose, offsets, points))
    batch = np.broadcast_shapes(pose.shape[:-1], offsets.shape[:-1], points.shape[:-1])
    n = int(np.prod(batch, dtype=np.int64))

    def rows(value, size):  # one row per point, or the value every row shares
        return value if value.ndim == 1 else np.broadcast_to(value, batch + (size,)).reshape(n, size)

    out = (np.empty(n), np.empty((n, 1, 3)), np.empty(n))
    with np.errstate(all="ignore"):
        _detection_bearing_jacobian(
            rows(pose, 3),
            rows(offsets, 3),
            np.ascontiguousarray(rows(points, 2)),
            out=out,
            work=_detection_workspace(n),
        )
    beta, h, r = out
    return beta.reshape(batch), h.reshape(batch + (3,)), r.reshape(batch)


def fit_pose(starts, offsets, points, bearings, weights, scale=None):
    """The ML poses from detections of known landmarks by runtime.pose_solver, one per start
    (s, 3): offsets (m, 3), points (m, 2) or (s, m, 2), bearings (m,), weights 1/σ² (m,) or
    (s, m) (0: a detection left out); scale ℓ² of the landmarks (the largest squared distance
    between two of them, computed when None). A pose_solver.Fit, NaN rows where it fails."""
    starts = np.asarray(starts, dtype=float).reshape(-1, 3)
    bearings = np.broadcast_to(wrap_angle(bearings), (len(starts), len(bearings)))
    if scale is None:
        scale = layout_scale(points if points.ndim == 3 else np.unique(points, axis=0))
    return pose_solver.solve(
        bearings,
        np.broadcast_to(weights, bearings.shape),
        points,
        starts,
        scale,
        offsets=offsets,
        epsilon=DEFAULT_EPSILON,
    )


def _view(pose, covariance, landmarks, mount, sensor_range, field_of_view):
    """(β (n,), H (n, 3), h C hᵀ (n,), in view (n,)) of every mapped landmark from the
    sensor at pose ⊕ mount: the predicted bearing, its Jacobian and variance, and whether the
    landmark is in view (the predicted range within sensor_range widened by 3 standard
    deviations of the position, the predicted bearing within ±field_of_view/2 widened by 3
    standard deviations of the prediction: a landmark just outside may still have been seen)."""
    beta, h, r = bearings_and_jacobian(pose, mount, landmarks)
    predicted_variance = np.einsum("ni,ij,nj->n", h, covariance, h)
    position_sigma = _position_sigma(covariance)
    low, high = sensor_range
    in_view = (r >= low - 3.0 * position_sigma) & (r <= high + 3.0 * position_sigma)
    if field_of_view < _TWO_PI:
        in_view &= np.abs(beta) <= 0.5 * field_of_view + 3.0 * np.sqrt(predicted_variance)
    return beta, h, predicted_variance, in_view


def _position_sigma(covariance):
    """m: the larger standard deviation of the position's x and y (covariance (3, 3))."""
    return math.sqrt(max(float(covariance[0, 0]), float(covariance[1, 1]), 0.0))


def _gated(view, bearings, variance, gate):
    """(inside, nis) of measured bearings against a view (_view): ν = wrap(z − β), the NIS
    ν²/S with S = h C hᵀ + variance, and whether the landmark is in view with its NIS within
    the gate; bearings a scalar (n,) or a column (k, 1) (k, n)."""
    beta, _, predicted_variance, in_view = view
    innovation = wrap_angle(bearings - beta)
    nis = innovation * innovation / (predicted_variance + variance)
    return in_view & (nis <= gate), nis


def view_radius(pose, covariance, mount, sensor_range):
    """m: no landmark farther than this from the robot's position can be in view (_view):
    the range widened by 3 standard deviations of the position, plus the mount's distance
    from the robot's centre (and a rounding margin); inf when the pose is not finite."""
    radius = sensor_range[1] + 3.0 * _position_sigma(covariance) + math.hypot(mount[0], mount[1])
    radius += 1e-9 * radius + 1e-9
    return radius if math.isfinite(radius) and math.isfinite(pose[0]) and math.isfinite(pose[1]) else math.inf


def _predicted(pose, covariance, landmarks, mount, bearing, variance, sensor_range, field_of_view):
    """(ν (n,), S (n,), in view (n,)) of a measured bearing against every mapped landmark:
    the innovation, its variance S = h C hᵀ + variance, and whether the landmark is in view
    (_view)."""
    beta, _, predicted_variance, in_view = _view(pose, covariance, landmarks, mount, sensor_range, field_of_view)
    return wrap_angle(bearing - beta), predicted_variance + variance, in_view


def gate_candidates(pose, covariance, landmarks, mount, bearing, variance, gate, sensor_range, field_of_view):
    """(indices, nis) of the mapped landmarks in view (_view, _gated) whose predicted bearing
    (sensor frame, from the robot pose and its covariance) has the measured one inside its
    χ² gate."""
    view = _view(pose, covariance, landmarks, mount, sensor_range, field_of_view)
    inside, nis = _gated(view, bearing, variance, gate)
    inside = np.flatnonzero(inside)
    return inside, nis[inside]


def predictive_log_likelihood(
    pose, covariance, landmarks, mount, bearing, variance, clutter, sensor_range, field_of_view
):
    """log p(z | pose, covariance): the bearing z is one of the mapped landmarks in view
    (_predicted; each equally likely, N(ν; 0, S)) or, with probability ``clutter``, a
    spurious detection uniform over the field of view."""
    innovation, s, in_view = _predicted(
        pose, covariance, landmarks, mount, bearing, variance, sensor_range, field_of_view
    )
    density = clutter / min(field_of_view, _TWO_PI)
    if in_view.any():
        s, innovation = s[in_view], innovation[in_view]
        landmark = np.mean(np.exp(-0.5 * innovation * innovation / s) / np.sqrt(_TWO_PI * s))
        density += (1.0 - clutter) * float(landmark)
    return math.log(density)


def in_view_mask(beta, r, sensor_range, field_of_view, slack_angle=0.0, slack_range=0.0):
    low, high = sensor_range
    mask = (r >= low - slack_range) & (r <= high + slack_range)
    if field_of_view < _TWO_PI:
        mask &= np.abs(beta) <= 0.5 * field_of_view + slack_angle
    return mask


def _explained(poses, offsets, bearings, landmarks, tolerance, sensor_range, field_of_view, instants=None):
    """For hypotheses poses (H, 3) and detections (offsets (m, 3), bearings (m,)), each
    hypothesis with its own landmarks (H, K, 2) (NaN: none; those near it): the landmark
    column explaining each detection (H, m), the nearest in bearing among those in view
    within tolerance, −1 when none is; how far it missed, in tolerances (H, m); and the
    landmarks each hypothesis expects to have seen (H, K): well inside the view (range and
    field of view shrunk by EXPECTED_MARGIN) at the poses of at least half of the latest
    PRESCREEN detections.

    tolerance: (loose, tight), rad, scalars or one per detection: loose allows for the
    odometry's heading drift since the detection, tight only for its position drift. The
    detections of one instant (instants (m,) the same number, −1 for one alone) share
    their heading drift: once assigned with the loose tolerance, the instant's median
    residual is taken out and they are assigned again with the tight one, so that the
    spacing of reflectors seen together counts at the bearing noise's precision."""
    loose, tight = (np.broadcast_to(np.asarray(v, dtype=float), bearings.shape) for v in tolerance)
    with np.errstate(all="ignore"):  # (H, m, n), β wrapped
        beta, r = _detection_bearing(poses[:, None, None, :], offsets[None, :, None, :], landmarks[:, None, :, :])
    error = bearings[None, :, None] - beta
    error = error - 2.0 * np.pi * np.round(error / (2.0 * np.pi))
    usable = (r >= CLOSEST) & in_view_mask(beta, r, sensor_range, field_of_view, loose[None, :, None])
    index, residual = _nearest(error, usable, loose)
    width = np.broadcast_to(loose, index.shape).copy()
    if instants is not None:
        for instant in np.unique(instants[instants >= 0]):
            members = np.flatnonzero(instants == instant)
            if len(members) < 2:
                continue
            assigned = index[:, members] >= 0
            shift = np.zeros(len(poses))
            some = assigned.any(axis=1)
            shift[some] = np.nanmedian(np.where(assigned[some], residual[some][:, members], np.nan), axis=1)
            again, left = _nearest(error[:, members] - shift[:, None, None], usable[:, members], tight[members])
            index[:, members], residual[:, members] = again, left
            width[:, members] = tight[members]
    miss = np.abs(residual) / width
    recent = slice(max(len(bearings) - PRESCREEN, 0), len(bearings))
    low, high = sensor_range
    angle, distance = EXPECTED_MARGIN
    inside = in_view_mask(beta[:, recent], r[:, recent], (low + distance, high - distance), field_of_view, -angle)
    expected = inside.mean(axis=1) >= 0.5
    return index, miss, expected


def _nearest(error, usable, tolerance):
    """(index (H, m), residual (H, m)): the usable landmark nearest in bearing error (H, m, n)
    within tolerance (m,), −1 (residual NaN) when none."""
    distance = np.where(usable & (np.abs(error) <= tolerance[None, :, None]), np.abs(error), np.inf)
    nearest = np.argmin(distance, axis=2)
    found = np.isfinite(np.take_along_axis(distance, nearest[..., None], axis=2)[..., 0])
    residual = np.take_along_axis(error, nearest[..., None], axis=2)[..., 0]
    return np.where(found, nearest, -1), np.where(found, residual, np.nan)


CLOSEST = 0.5
"""A landmark nearer than this (m) explains nothing: its bearing turns with any small
change of the pose, and poses on top of a landmark would explain a fan of detections."""

EXPECTED_MARGIN = (0.1, 0.5)
"""How far (rad, m) inside the field of view and the range a landmark must be to be
expected in the detections (a landmark at the edge may be missed honestly)."""

UNSEEN_WEIGHT = 2
"""What a landmark a hypothesis expects but no detection explains costs its score, in
explained detections: a pose from which many landmarks crowd into a narrow cone explains
every detection, but would have seen landmarks that nobody saw."""


def pose_with_ids(offsets, landmark_xy, bearings, sigma, guess=None, gate=None):
    """The pose from detections of known landmarks: (pose, covariance, inliers) or None.

    The first guess triangulates the latest detection of every landmark seen, their
    bearings rotated to the current heading (translation of the odometry ignored; the
    n-bearing runtime.triangulate), triplets as fallbacks; then the ML pose over all of them
    from each guess (fit_pose), the detections beyond the χ² ``gate`` dropped once; the one
    with the most inliers, then the smallest χ², wins."""
    m = len(bearings)
    if m < 3:
        return None
    starts = [] if guess is None else [np.asarray(guess, dtype=float)]
    keys = [tuple(p) for p in landmark_xy.tolist()]
    chosen, seen = [], set()
    for j in range(m - 1, -1, -1):  # the latest of each landmark
        if keys[j] not in seen:
            seen.add(keys[j])
            chosen.append(j)
    if len(chosen) < 3:
        return None
    # the paper's idea over every landmark seen: the latest bearing of each, carried to the
    # current heading by the odometry, triangulated at once (n bearings, maximum likelihood)
    pose = triangulate(bearings[chosen] + offsets[chosen, 2], landmark_xy[chosen])
    if np.isfinite(pose).all():
        starts.append(pose)
    for triple in list(itertools.combinations(chosen, 3))[:20]:  # fallbacks: triplets
        if len(starts) >= 3:
            break
        triple = list(triple)
        pose = triangulate(bearings[triple] + offsets[triple, 2], landmark_xy[triple])
        if np.isfinite(pose).all():
            starts.append(pose)
    if not starts:
        return None
    sigma = np.broadcast_to(np.asarray(sigma, dtype=float), np.shape(bearings))
    weights = 1.0 / sigma**2
    fit = fit_pose(np.array(starts), offsets, landmark_xy, bearings, weights)
    pose, residual, covariance = fit.pose, fit.residual, fit.covariance
    inliers = np.ones((len(starts), m), dtype=bool)
    if gate is not None:
        inliers = (residual / sigma) ** 2 <= gate
        again = np.isfinite(pose).all(-1) & (inliers.sum(-1) >= 3) & ~inliers.all(-1)
        if again.any():  # without the detections beyond the gate, from where they were
            refit = fit_pose(pose[again], offsets, landmark_xy, bearings, weights * inliers[again])
            pose[again], residual[again], covariance[again] = refit.pose, refit.residual, refit.covariance
    best = None
    for k in np.flatnonzero(np.isfinite(pose).all(-1)):
        chi2 = float(np.sum(residual[k] ** 2 * weights))  # over the detections fitted (r = 0 for the others)
        count = inliers[k].sum()
        if best is None or count > best[2].sum() or (count == best[2].sum() and chi2 < best[3]):
            best = (pose[k], covariance[k], inliers[k], chi2)
    if best is None:
        return None
    return best[0], best[1], best[2]


def hypotheses_without_ids(
    offsets,
    bearings,
    landmarks,
    sigma,
    sensor_range,
    field_of_view,
    *,
    min_inliers=6,
    limit=8,
    tolerance=None,
    instants=None,
    grid=None,
):
    """Candidate poses from unidentified detections: hypotheses of which mapped landmarks
    three of them saw (for a few seed triples of detections, the ordered triples of
    landmarks that could have been seen together, ``covisible_triples``, whose triangulated
    pose has them in range), each scored against all the detections (_explained, _score) on
    the landmarks near it (``grid``, a LandmarkGrid over landmarks, built when None): a
    detection explained within its tolerance counts exp(−½ (miss/σ)²), an expected
    landmark nobody explains costs UNSEEN_WEIGHT.

    tolerance: (loose, tight) 3σ bounds, rad, scalars or one per detection (3σ of the
    bearing noise by default); instants: (m,) the instant of each detection, −1 alone.

    Returns up to ``limit`` of them, best first, each scoring at least ``min_inliers``
    with at least three distinct landmarks and farther than DISTINCT from every better
    one: [(pose, covariance, assignment (m,) landmark index or −1, score)], the pose
    refined by Gauss-Newton over the detections it explains. Which one is right is for
    the caller to decide (the localizer tracks each and lets the later detections
    choose)."""
    m, n = len(bearings), len(landmarks)
    if m < max(3, min_inliers) or n < 3:
        return []
    if tolerance is None:
        tolerance = (3.0 * sigma, 3.0 * sigma)
    loose, tight = (np.broadcast_to(np.asarray(v, dtype=float), (m,)) for v in tolerance)
    instants = np.full(m, -1) if instants is None else np.asarray(instants)
    grid = LandmarkGrid(landmarks, sensor_range[1]) if grid is None else grid
    # a landmark farther than this from a pose is out of range of every detection's sensor
    reach = sensor_range[1] + float(np.hypot(offsets[:, 0], offsets[:, 1]).max()) + 1e-6
    found, scores = [], []
    recent = slice(max(m - PRESCREEN, 0), m)

    def score_of(poses, part=slice(None)):
        near = grid.within_many(poses[:, :2], reach)
        rows = max(1, SCORE_ELEMENTS // (len(bearings[part]) * near.shape[1]))
        index, score = [], []
        for first in range(0, len(poses), rows):  # bounded temporaries: (rows, m, K)
            local = near[first : first + rows]
            xy = np.where(local[..., None] >= 0, landmarks[local], np.nan)
            column, miss, expected = _explained(
                poses[first : first + rows],
                offsets[part],
                bearings[part],
                xy,
                (loose[part], tight[part]),
                sensor_range,
                field_of_view,
                instants[part],
            )
            score.append(_score(column, miss, expected, local.shape[1]))
            index.append(np.where(column >= 0, np.take_along_axis(local, np.maximum(column, 0), axis=1), -1))
        return np.concatenate(index), np.concatenate(score)

    fine = grid.coarse(SUPPORT_CELL)
    nearby = fine.near_cells(reach + PRUNE_SLACK)
    tried = 0
    for seeds in _seed_triples(offsets, bearings, narrow_first=n * (n - 1) * (n - 2) > SEED_BUDGET):
        if tried >= SEED_BUDGET:
            break
        rays = bearings[seeds] + offsets[seeds, 2]
        sensors = offsets[seeds, :2]
        spread = max(math.dist(sensors[p], sensors[q]) for p, q in ((0, 1), (1, 2), (0, 2)))
        checks = [j for j in range(m - 1, -1, -1) if j not in seeds][:SUPPORT]
        support = (offsets[checks], bearings[checks], loose[checks])
        hypotheses, triples = [], []
        for chunk in covisible_triples(grid, rays, loose[seeds], spread, sensor_range, field_of_view):
            tried += len(chunk)
            poses = triangulate(np.broadcast_to(rays, (len(chunk), 3)), landmarks[chunk])
            distance = np.hypot(*np.moveaxis(landmarks[chunk] - poses[:, None, :2], -1, 0))
            good = np.isfinite(poses).all(axis=1) & (distance <= sensor_range[1] + spread + PRUNE_SLACK).all(axis=1)
            poses, chunk = _robot_poses(poses[good], sensors.mean(axis=0)), chunk[good]
            good = _supported(poses, *support, landmarks, nearby, fine, sensor_range)
            hypotheses.append(poses[good])
            triples.append(chunk[good])
        if not hypotheses or not sum(len(h) for h in hypotheses):
            continue
        hypotheses, triples = np.concatenate(hypotheses), np.concatenate(triples)
        hypotheses = fit_pose(hypotheses, offsets[seeds], landmarks[triples], bearings[seeds], 1.0).pose
        hypotheses = hypotheses[np.isfinite(hypotheses).all(axis=1)]
        if not len(hypotheses):
            continue
        # the seeds must be seen by their own landmarks in view: _explained counts them.
        # First on the latest detections only, then the best few on all of them.
        keep = np.argsort(-score_of(hypotheses, recent)[1], kind="stable")[:KEEP]
        hypotheses = hypotheses[keep]
        index, score = score_of(hypotheses)
        worthy = score >= min_inliers
        found.extend(zip(hypotheses[worthy], index[worthy]))
        scores.extend(score[worthy].tolist())
    chosen, refined = [], {}
    order = np.argsort(-np.asarray(scores, dtype=float), kind="stable")
    for position, k in enumerate(order):
        if any(near(found[k][0], other[0]) for other in chosen):
            continue
        if k not in refined:  # this one and the next few not yet near a chosen one, together
            batch = [j for j in order[position:] if not any(near(found[j][0], other[0]) for other in chosen)]
            refined.update(_refined(batch[:REFINE_BATCH], found, offsets, landmarks, bearings, sigma))
        pose, covariance = refined[k]
        if np.isnan(pose).any() or any(near(pose, other[0]) for other in chosen):
            continue
        index, score = score_of(pose[None])
        if score[0] >= min_inliers:
            chosen.append((pose, covariance, index[0], float(score[0])))
        if len(chosen) >= limit:
            break
    return chosen


SEED_BUDGET = 1 << 16
"""The seed triples of detections (up to six, the best first) are tried until this many
candidate triples of landmarks have been triangulated: every seed on a small map (15
landmarks: 2730 triples a seed), the first one on 300 landmarks over 100 × 60 m (about
7·10⁴ a seed), so that a start-up attempt costs a bounded time whatever the map (a seed
that fails is followed by new ones at the next attempt, ATTEMPT_EVERY detections on)."""

SUPPORT = 6
"""Before a triangulated hypothesis is refined and scored, this many of the latest other
detections are looked for from it (_supported): the cheap test that thins the co-visible
triples of a dense map (10⁵ a seed on 300 landmarks) to the few that a fourth and fifth
bearing agree with."""

SUPPORT_CELL = 2.0
"""m: the cells of the table of landmarks near a hypothesis (LandmarkGrid.near_cells): the
smaller, the fewer landmarks each hypothesis looks at beyond those in range (about 40 of
them within 15 m on 300 landmarks over 100 × 60 m) and the larger the table."""

SUPPORT_MISSES = 1
"""... of which at most this many may go unexplained (a spurious or mis-measured one)."""

SUPPORT_WIDEN = 5.0
"""... each explained within this many times its tolerance: the triangulated pose is not
yet refined (three bearings, the odometry's translation ignored)."""


def _unit(angles):
    """(cos, sin) of angles (...,), as the rotation of the x axis by each (the generated
    pose_compose kernel: the runtime evaluates no trigonometry of its own)."""
    angles = np.asarray(angles, dtype=float)
    turned = se2.compose(np.stack([np.zeros_like(angles), np.zeros_like(angles), angles], axis=-1), _X_AXIS)
    return turned[..., 0], turned[..., 1]


_X_AXIS = np.array([1.0, 0.0, 0.0])


def _robot_poses(poses, offset):
    """Robot poses (H, 3) from the sensor poses (H, 3) triangulated from rays in the robot
    frame (the heading is the robot's), the sensor at ``offset`` (x, y) of the robot:
    sensor ⊕ (−x, −y, 0)."""
    x, y = offset.tolist()
    return se2.compose(poses, np.array([-x, -y, 0.0]))


def _supported(poses, offsets, bearings, tolerance, landmarks, nearby, grid, sensor_range):
    """Which hypotheses (H, 3) explain all but SUPPORT_MISSES of the detections (offsets
    (v, 3), bearings (v,), tolerances (v,)): a landmark near the pose (``nearby``, the
    grid's LandmarkGrid.near_cells) within the range (widened by PRUNE_SLACK) whose
    direction from the sensor at pose ⊕ offset is within SUPPORT_WIDEN × the tolerance of
    the bearing. One detection at a time, on the hypotheses still standing: (H,) bool."""
    padded = np.vstack([landmarks, [[np.nan, np.nan]]])  # index −1: no landmark
    low, high = max(sensor_range[0] - PRUNE_SLACK, 0.0) ** 2, (sensor_range[1] + PRUNE_SLACK) ** 2
    c, s = _unit(offsets[:, 2] + bearings)
    thresholds = _unit(np.minimum(SUPPORT_WIDEN * tolerance, 1.5))[0]
    checks = [
        ((fx, fy), ci, si, threshold)
        for (fx, fy, _), ci, si, threshold in zip(offsets.tolist(), c.tolist(), s.tolist(), thresholds.tolist())
    ]
    supported = np.zeros(len(poses), dtype=bool)
    for first in range(0, len(poses), SUPPORT_CHUNK):  # a chunk's temporaries stay in the cache
        part = poses[first : first + SUPPORT_CHUNK]
        candidates = nearby[grid.cell_of(part[:, :2])]
        cos, sin = _unit(part[:, 2:])
        ex, ey = padded[candidates, 0] - part[:, :1], padded[candidates, 1] - part[:, 1:2]
        along, left = (cos * ex + sin * ey).astype(np.float32), (cos * ey - sin * ex).astype(np.float32)
        directions = {}  # per sensor offset: unit vectors to the landmarks in range (robot frame), NaN beyond
        standing = np.arange(len(part))
        misses = np.zeros(len(part), dtype=np.intp)
        with np.errstate(invalid="ignore", divide="ignore"):
            for offset, c, s, threshold in checks:
                unit = directions.get(offset)
                if unit is None:
                    dx, dy = along - offset[0], left - offset[1]
                    squared = dx * dx + dy * dy
                    inverse = np.where((squared <= high) & (squared >= low), 1.0 / np.sqrt(squared), np.nan)
                    unit = directions[offset] = (dx * inverse, dy * inverse)
                ux, uy = unit[0][standing], unit[1][standing]
                misses[standing] += ~((ux * c + uy * s) >= threshold).any(axis=1)
                standing = standing[misses[standing] <= SUPPORT_MISSES]
                if not len(standing):
                    break
        supported[first + standing] = True
    return supported


SUPPORT_CHUNK = 2048
"""Hypotheses tested together by _supported (their (chunk, ~50) temporaries stay in the
cache)."""


SCORE_ELEMENTS = 1 << 18
"""Hypotheses are scored in chunks of at most this many (hypothesis, detection, landmark)
elements: _explained's dozen temporaries stay a few MB each, whatever the number of
hypotheses (2 MB a float array)."""

PRUNE_SLACK = 1.0
"""m: a hypothesis triangulated from three rays (the odometry's translation between the
detections ignored) is kept when each of its three landmarks is within the range plus the
seeds' spread plus this of it; the Gauss-Newton refinement after does not start from the
others."""

TRIPLE_CHUNK = 1 << 15
"""Candidate triples are enumerated and triangulated this many at a time (bounded memory:
a few MB of temporaries)."""

MAX_TRIPLES = 1 << 21
"""At most this many candidate triples per seed triple of detections are triangulated (the
rest are not tried): a bound on the start-up's time on a dense map seen from far (300
landmarks over 100 × 60 m with a 12 m range and a 270° view: about 10⁵ a seed)."""

RADIUS_STEP = 1.0
"""m: the neighbour lists of covisible_triples are built for its distance bound rounded up
to a multiple of this, so that a few lists serve every seed (LandmarkGrid.pairs keeps them)."""


def pair_reach(angle, sensor_range, field_of_view):
    """m: how far apart two landmarks seen from one position at most ``angle`` apart can be,
    both within the range: the chord |r₁u₁ − r₂u₂| with r₁, r₂ ≤ R and the angle between u₁
    and u₂ at most min(angle, field of view, π) = a is largest at a corner of the box,
    max(R, 2R sin(a/2))."""
    high = sensor_range[1]
    half_sin = float(_unit(0.5 * min(angle, field_of_view, math.pi))[1])
    return high * max(1.0, 2.0 * half_sin)


def covisible_triples(grid, rays, tolerance, spread, sensor_range, field_of_view):
    """Ordered triples (T, 3) of map indices that three detections with rays (3,) (the
    current frame) and tolerances (3,) could have seen, landmark t by ray t, in chunks of at
    most about TRIPLE_CHUNK (MAX_TRIPLES in all): each pair no farther apart than pair_reach
    of its rays' angle (plus the tolerances) plus ``spread`` (m, how far apart the sensor was
    at the detections). The pair with the smallest bound is enumerated from the grid's
    neighbour lists, the third landmark among the second's neighbours."""
    angle = {pair: abs(_wrap_angle_float(float(rays[pair[1]] - rays[pair[0]]))) for pair in ((0, 1), (1, 2), (0, 2))}
    bound = {
        pair: pair_reach(a + tolerance[pair[0]] + tolerance[pair[1]], sensor_range, field_of_view) + spread
        for pair, a in angle.items()
    }
    u, v = min(bound, key=bound.get)
    w = 3 - u - v
    between = {frozenset(pair): b for pair, b in bound.items()}
    radius = math.ceil(max(bound.values()) / RADIUS_STEP) * RADIUS_STEP
    starts, neighbours = grid.pairs(radius)
    xy = grid.xy
    degree = np.diff(starts)
    first = np.repeat(np.arange(len(xy)), degree)
    apart = xy[neighbours] - xy[first]
    close = np.einsum("ij,ij->i", apart, apart) <= bound[(u, v)] ** 2
    first, second = first[close], neighbours[close]
    lengths = degree[second]
    ends = np.cumsum(lengths)
    limit_vw, limit_uw = between[frozenset((v, w))] ** 2, between[frozenset((u, w))] ** 2
    emitted, a = 0, 0
    while a < len(first) and emitted < MAX_TRIPLES:
        b = max(int(np.searchsorted(ends, ends[a] - lengths[a] + TRIPLE_CHUNK, side="right")), a + 1)
        count = lengths[a:b]
        pair = np.repeat(np.arange(a, b), count)
        before = np.repeat(np.cumsum(count) - count, count)
        third = neighbours[np.repeat(starts[second[a:b]], count) + np.arange(len(pair)) - before]
        to_second, to_first = xy[third] - xy[second[pair]], xy[third] - xy[first[pair]]
        ok = (third != first[pair]) & (np.einsum("ij,ij->i", to_second, to_second) <= limit_vw)
        ok &= np.einsum("ij,ij->i", to_first, to_first) <= limit_uw
        triple = np.empty((int(ok.sum()), 3), dtype=np.intp)
        triple[:, u], triple[:, v], triple[:, w] = first[pair[ok]], second[pair[ok]], third[ok]
        triple = triple[: MAX_TRIPLES - emitted]
        emitted += len(triple)
        a = b
        yield triple


DISTINCT = (0.3, 0.1)
"""Two poses closer than this (m, rad) are one hypothesis."""

REFINE_BATCH = 64
"""Hypotheses refined together (each over the detections it explains, alone in its row of
the solver: the same pose as refined one by one)."""


def _refined(candidates, found, offsets, landmarks, bearings, sigma):
    """{k: (pose, covariance)} of the found hypotheses k of ``candidates``, each refined by
    fit_pose over the detections it explains (the others weigh 0)."""
    assignment = np.array([found[k][1] for k in candidates])
    used = assignment >= 0
    scale = np.array([layout_scale(np.unique(landmarks[a[a >= 0]], axis=0)) for a in assignment])
    fit = fit_pose(
        np.array([found[k][0] for k in candidates]),
        offsets,
        landmarks[np.maximum(assignment, 0)],
        bearings,
        used / sigma**2,
        scale,
    )
    return {k: (fit.pose[i], fit.covariance[i]) for i, k in enumerate(candidates)}


def near(a, b):
    """Whether poses a and b are within DISTINCT of each other."""
    return (
        math.hypot(a[0] - b[0], a[1] - b[1]) <= DISTINCT[0]
        and abs(_wrap_angle_float(float(a[2] - b[2]))) <= DISTINCT[1]
    )


def _score(index, miss, expected, n):
    """A hypothesis's score: the detections it explains less UNSEEN_WEIGHT per landmark it
    expects that none of them explains; 0 unless its explanations name at least three
    distinct landmarks (one direction alone explains a cone of detections)."""
    explained = np.where(index >= 0, np.exp(-4.5 * np.where(index >= 0, miss, 0.0) ** 2), 0.0).sum(axis=1)
    seen = np.zeros((len(index), n + 1), dtype=bool)
    rows = np.broadcast_to(np.arange(len(index))[:, None], index.shape)
    seen[rows, np.where(index >= 0, index, n)] = True
    seen = seen[:, :n]
    unseen = (expected & ~seen).sum(axis=1)
    return np.where(seen.sum(axis=1) >= 3, explained - UNSEEN_WEIGHT * unseen, 0)


def _seed_triples(offsets, bearings, tries=6, among=PRESCREEN, narrow_first=False):
    """Triples of detections to seed hypotheses: among the latest ``among``, those whose
    rays (rotated to the current heading) are the most spread apart (the smallest angle
    between two of them the largest), at least SEED_SPREAD; ``narrow_first`` (a map of more
    ordered triples than SEED_BUDGET) those within SEED_NARROW of each other first."""
    m = len(bearings)
    rays = wrap_angle(bearings + offsets[:, 2])
    latest = range(max(m - among, 0), m)
    ranked = []
    for triple in itertools.combinations(latest, 3):
        angles = [abs(_wrap_angle_float(float(rays[p] - rays[q]))) for p, q in itertools.combinations(triple, 2)]
        spread = min(angles)
        if spread >= SEED_SPREAD:
            ranked.append((narrow_first and max(angles) > SEED_NARROW, -spread, -triple[-1], list(triple)))
    ranked.sort()
    return [triple for *_, triple in ranked[:tries]]


SEED_SPREAD = 0.05
"""rad: the rays of three seed detections at least this far apart (else they triangulate
nothing)."""

SEED_NARROW = math.pi / 3
"""rad: on a large map, seeds whose rays are all within this of each other come first: two
landmarks seen at most 60° apart are at most the range apart (pair_reach), so a wide view's
co-visible triples are then the fewest (a tenth of those of seeds 120° apart). Not on a
small map, where every seed is tried and the widest triangulate best (MRCLAM's camera:
seeds 60-64° apart found the pose 5 s later)."""


MAX_JOINT_HYPOTHESES = 4096
"""Above this many joint assignments of one instant's detections, each is decided alone."""


def joint_associations(pose, covariance, landmarks, mount, bearings, variance, gate_of, sensor_range, field_of_view):
    """Association of k unidentified detections taken at one instant (one camera image, one
    laser sweep), by joint compatibility: every assignment of the detections to distinct
    candidate landmarks (or to none) whose joint NIS νᵀ S⁻¹ ν, S = H C Hᵀ + R I, is inside
    the χ² gate with as many degrees of freedom as detections assigned (gate_of(dof)).
    Among the compatible assignments of the largest size, a detection is associated when
    every one gives it the same landmark, rejected when it has no candidate or every one
    leaves it out, ambiguous otherwise. One detection alone is exactly gate_candidates'
    rule (one candidate: associated; two: ambiguous; none: rejected).

    Returns [(outcome, landmark index or None)] in the order of the bearings."""
    k = len(bearings)
    bearings = np.asarray(bearings, dtype=float)
    view = _view(pose, covariance, landmarks, mount, sensor_range, field_of_view)
    inside, _ = _gated(view, bearings[:, None], variance, gate_of(1))  # gate_candidates', every detection at once
    candidates = [np.flatnonzero(row).tolist() for row in inside]
    if k == 1 or math.prod(len(c) + 1 for c in candidates) > MAX_JOINT_HYPOTHESES:
        return [
            ("rejected", None) if not c else ("associated", c[0]) if len(c) == 1 else ("ambiguous", None)
            for c in candidates
        ]
    used = sorted({i for c in candidates for i in c})
    if not used:
        return [("rejected", None)] * k
    beta, h = view[0][used], view[1][used]
    where = {landmark: position for position, landmark in enumerate(used)}
    hc = h @ covariance @ h.T
    best, best_size = [], 0

    def visit(i, chosen, taken, size):
        nonlocal best, best_size
        if size + k - i < best_size:  # cannot reach the largest compatible size found: nothing to keep below
            return
        if i == k:
            assigned = [(d, landmark) for d, landmark in enumerate(chosen) if landmark is not None]
            size = len(assigned)
            if size == 0 or size < best_size:
                return
            rows = [where[landmark] for _, landmark in assigned]
            nu = wrap_angle(bearings[[d for d, _ in assigned]] - beta[rows])
            s = hc[np.ix_(rows, rows)] + variance * np.eye(size)
            nis = float(nu @ np.linalg.solve(s, nu))
            if nis <= gate_of(size):
                if size > best_size:
                    best, best_size = [], size
                best.append(tuple(chosen))
            return
        for landmark in candidates[i]:  # the larger assignments first: their size bounds the rest
            if landmark not in taken:
                visit(i + 1, chosen + [landmark], taken | {landmark}, size + 1)
        visit(i + 1, chosen + [None], taken, size)

    visit(0, [], frozenset(), 0)
    decided = []
    for d in range(k):
        if not candidates[d]:
            decided.append(("rejected", None))
            continue
        choices = {assignment[d] for assignment in best}
        if len(choices) == 1:
            (landmark,) = choices
            decided.append(("rejected", None) if landmark is None else ("associated", landmark))
        else:
            decided.append(("ambiguous", None))
    return decided
