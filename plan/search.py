"""The layout search: the objective, incremental move scores, greedy, swaps, restarts and
the exhaustive check.

A layout is a sorted tuple of candidate indices (plan.model.Model.candidates, the fixed
reflectors always in it). Its objective on a set of poses is the tuple, compared in order,

    (q, deficit, soft)

q the ``percentile`` of the floor points' σ (each point's worst pose; inf while more than
100 − percentile % of the points cannot localize), deficit = Σ max(0, 3 − reflectors in
view) + the poses with three or more in view that are still infinite (what coverage is
missing), and soft the mean of min(σ, SOFT_CAP)² over the points (a tie-break that keeps
the search moving where q does not change: a symmetric site has its worst points in
pairs). Points that no layout of these candidates can cover (fewer than three candidates
in view of each of their poses) are left out of the objective and reported.

The information is additive per reflector (plan.model), so a move (remove r, add c) changes
only the poses that see r or c: ``score_moves`` rescores those and the points they belong
to. The moves that can lower q must add a reflector the worst point sees: greedy and swaps
draw their additions from the candidates in view of the current worst pose (``worst``).

* ``greedy``: add the best addition until the goal's count (or the σ goal) is reached; with
  a random generator, each step picks among the GRASP_CHOICES best (a seeded restart).
* ``descend``: swap moves (a member out, a candidate in view of the worst pose in), the
  pairs tried in the order of their cheap ranks (each addition alone at the worst pose, each
  removal alone), in batches; the best improving move of the first batch that has one is
  taken; stop when no pair improves.
* ``exhaustive``: every layout of the count, scored whole, for small sites.

The batches of moves are scored by an ``evaluate(layout, moves)`` callable: in process
(``local_evaluator``) or as Dask tasks (plan.engine).
"""

import dataclasses
import itertools
import math

import numpy as np

from . import model as plan_model

SOFT_CAP = 1.0
"""m: a point's σ counts at most this much in the soft term (inf counts as this)."""

GRASP_CHOICES = 3
"""A restart's greedy step picks uniformly among this many best additions."""

BATCH = 32
"""Moves scored in full per batch of the greedy and the swap descent (split further across
the workers)."""

GREEDY_TIES = 12
"""Additions (or coverage swaps) of the largest coverage gain scored in full per step."""

MAX_SWAPS = 1000
"""Swaps per descent at most (a guard; descents measured end far sooner)."""


@dataclasses.dataclass
class Pairs:
    """Every candidate's sightings on a set of poses, by candidate (CSR: candidate c's are
    pose[start[c]:start[c + 1]] with their information h hᵀ in info), and by pose (the
    candidates pose p sees: by_pose[pose_start[p]:pose_start[p + 1]])."""

    start: np.ndarray  # (C + 1,)
    pose: np.ndarray  # (Z,) int32, sorted within each candidate
    info: np.ndarray  # (Z, 6)
    pose_start: np.ndarray  # (P + 1,)
    by_pose: np.ndarray  # (Z,) candidate indices
    point: np.ndarray  # (P,) the point of each pose (poses point-major)
    point_poses: np.ndarray  # (F, K) the poses of each point, -1 padded
    to_robot: np.ndarray  # (P, 2)
    scale: float  # ℓ² bound (plan.model.Model.scale_bound)
    bearing_sigma: float
    percentile: float
    fixed: int
    counted: np.ndarray  # (F,) bool: points some layout can cover (in the objective)

    @property
    def pose_counted(self):
        return self.counted[self.point]

    @property
    def candidates(self):
        return len(self.start) - 1

    def sees(self, c):
        return slice(self.start[c], self.start[c + 1])

    def seen_from(self, pose):
        return self.by_pose[self.pose_start[pose] : self.pose_start[pose + 1]]


def sightings_chunk(model, poses, candidates):
    """[(candidate, pose indices, h hᵀ)] for some candidates: one task's share of build_pairs."""
    out = []
    for c in candidates:
        index, rows, _ = plan_model.sightings(model, poses, int(c))
        out.append((int(c), index.astype(np.int32), plan_model.products(rows)))
    return out


def build_pairs(model, poses, chunks, percentile):
    """Pairs from the sightings of every candidate (chunks: the sightings_chunk results)."""
    found = sorted((row for chunk in chunks for row in chunk), key=lambda row: row[0])
    if [row[0] for row in found] != list(range(model.count)):
        raise ValueError("build_pairs needs the sightings of every candidate exactly once")
    lengths = np.array([len(row[1]) for row in found])
    start = np.concatenate([[0], np.cumsum(lengths)])
    pose = np.concatenate([row[1] for row in found]) if found else np.zeros(0, np.int32)
    info = np.concatenate([row[2] for row in found]) if found else np.zeros((0, 6))
    owner = np.repeat(np.arange(model.count), lengths)
    order = np.argsort(pose, kind="stable")
    pose_start = np.concatenate([[0], np.cumsum(np.bincount(pose, minlength=len(poses)))])
    point, points = poses.point, len(poses.points)
    per_point = np.bincount(point, minlength=points)
    width = int(per_point.max()) if points else 0
    point_poses = np.full((points, width), -1, dtype=np.int64)
    first = np.concatenate([[0], np.cumsum(per_point)[:-1]])
    rank = np.arange(len(point)) - first[point]
    point_poses[point, rank] = np.arange(len(point))
    degree = np.diff(pose_start)
    coverable = np.where(point_poses >= 0, degree[np.maximum(point_poses, 0)] >= 3, True).all(axis=1)
    return Pairs(
        start,
        pose,
        info,
        pose_start,
        owner[order].astype(np.int32),
        point,
        point_poses,
        poses.to_robot,
        model.scale_bound,
        model.bearing_sigma,
        percentile,
        model.fixed,
        coverable & (per_point > 0),
    )


@dataclasses.dataclass
class State:
    """A layout's sums on the poses of Pairs and its objective."""

    layout: tuple
    total: np.ndarray  # (P, 6)
    count: np.ndarray  # (P,)
    sigma: np.ndarray  # (P,)
    point_sigma: np.ndarray  # (F,), -inf for points left out of the objective
    objective: tuple


def _pose_sigma(pairs, total, count, index=slice(None)):
    return plan_model.sigma(total, count, pairs.to_robot[index], pairs.scale, pairs.bearing_sigma)


def _deficit(pairs, count, sigma, index=slice(None)):
    """Σ max(0, 3 − count) + the poses with three or more in view still infinite, over the
    poses of the points in the objective."""
    missing = np.maximum(0, 3 - count) + ((count >= 3) & ~np.isfinite(sigma))
    return int(np.sum(missing, where=pairs.pose_counted[index]))


def _point_worst(pairs, sigma, points):
    """Each of ``points``' worst pose σ (-inf for points left out)."""
    index = pairs.point_poses[points]
    worst = np.where(index >= 0, sigma[np.maximum(index, 0)], -np.inf).max(axis=1)
    return np.where(pairs.counted[points], worst, -np.inf)


def _rank(pairs):
    """The index of the percentile among the counted points, sorted ascending."""
    counted = int(np.count_nonzero(pairs.counted))
    return max(0, math.ceil(pairs.percentile / 100.0 * counted) - 1), counted


def _quantile(pairs, point_sigma):
    """q: the percentile of the counted points' σ (inf while too many are infinite)."""
    rank, counted = _rank(pairs)
    if not counted:
        return 0.0
    skip = len(point_sigma) - counted  # the -inf of points left out sort first
    return float(np.partition(point_sigma, skip + rank)[skip + rank])


def _soft(point_sigma):
    capped = np.minimum(point_sigma[point_sigma > -np.inf], SOFT_CAP)
    return float(np.sum(capped * capped))


def state(pairs, layout):
    """The State of a layout."""
    layout = tuple(sorted(int(c) for c in layout))
    total = np.zeros((len(pairs.point), 6))
    count = np.zeros(len(pairs.point), dtype=np.int64)
    for c in layout:
        part = pairs.sees(c)
        total[pairs.pose[part]] += pairs.info[part]
        count[pairs.pose[part]] += 1
    sigma = _pose_sigma(pairs, total, count)
    point_sigma = _point_worst(pairs, sigma, np.arange(len(pairs.point_poses)))
    objective = (_quantile(pairs, point_sigma), _deficit(pairs, count, sigma), _soft(point_sigma))
    return State(layout, total, count, sigma, point_sigma, objective)


_CACHE = {}


def _cached_state(pairs, layout):
    """state() of the last layout asked for on this Pairs (the batches of one round share it)."""
    key = (id(pairs), tuple(layout))
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = state(pairs, layout)
    return _CACHE[key]


def _sorted_unique(values):
    """np.unique of an already sorted array."""
    if not values.size:
        return values
    return values[np.concatenate([[True], values[1:] != values[:-1]])]


def score_moves(pairs, layout, moves):
    """Objectives (M, 3) of the layouts ``layout`` − r + c for moves (M, 2) of (r, c), −1
    for none (an addition alone, a removal alone)."""
    base = _cached_state(pairs, layout)
    scratch = base.sigma.copy()
    point_scratch = base.point_sigma.copy()
    mark = np.zeros(len(scratch), dtype=bool)
    where = np.zeros(len(scratch), dtype=np.int64)
    out = np.empty((len(moves), 3))
    for k, (r, c) in enumerate(np.asarray(moves, dtype=np.int64).reshape(-1, 2)):
        parts = [(pairs.sees(m), sign) for m, sign in ((r, -1.0), (c, 1.0)) if m >= 0]
        for part, _ in parts:
            mark[pairs.pose[part]] = True
        changed = np.flatnonzero(mark)
        mark[changed] = False
        where[changed] = np.arange(changed.size)
        total, count = base.total[changed], base.count[changed].copy()
        for part, sign in parts:
            at = where[pairs.pose[part]]
            total[at] += sign * pairs.info[part]
            count[at] += int(sign)
        sigma = _pose_sigma(pairs, total, count, changed)
        scratch[changed] = sigma
        points = _sorted_unique(pairs.point[changed])
        point_scratch[points] = _point_worst(pairs, scratch, points)
        deficit = (
            base.objective[1]
            + _deficit(pairs, count, sigma, changed)
            - _deficit(pairs, base.count[changed], base.sigma[changed], changed)
        )
        soft = base.objective[2] + _soft(point_scratch[points]) - _soft(base.point_sigma[points])
        out[k] = (_quantile(pairs, point_scratch), deficit, soft)
        scratch[changed] = base.sigma[changed]
        point_scratch[points] = base.point_sigma[points]
    return out


def local_evaluator(pairs):
    """evaluate(layout, moves) in this process."""
    return lambda layout, moves: score_moves(pairs, layout, moves)


def _order(objectives):
    """Row indices of objectives (M, 3) from best to worst (lexicographic, stable)."""
    return np.lexsort(objectives.T[::-1])


def _better(a, b):
    """a strictly better than b (tuples compared in order, a relative slack on the floats)."""
    for x, y, slack in zip(a, b, (1e-12, 0, 1e-12)):
        if x < y - slack * abs(y) or (x < y and slack == 0):
            return True
        if x > y + slack * abs(y):
            return False
    return False


def worst(pairs, current):
    """The pose that decides q: the worst pose of the point at the percentile (among the
    points at inf, the one seen by the fewest members)."""
    rank, counted = _rank(pairs)
    skip = len(current.point_sigma) - counted
    order = np.argsort(current.point_sigma, kind="stable")
    point = order[skip + rank]
    if not np.isfinite(current.point_sigma[point]):  # inf: the least covered of the infinite points
        infinite = np.flatnonzero(np.isinf(current.point_sigma) & (current.point_sigma > 0))
        poses = pairs.point_poses[infinite]
        counts = np.where(poses >= 0, current.count[np.maximum(poses, 0)], np.iinfo(np.int64).max).min(axis=1)
        point = infinite[int(np.argmin(counts))]
    poses = pairs.point_poses[point]
    poses = poses[poses >= 0]
    return int(poses[np.argmax(current.sigma[poses])])


def _removable(pairs, current):
    return np.array([m for m in current.layout if m >= pairs.fixed], dtype=np.int64)


# ---- coverage: the count deficit, exactly and for every move at once ------------------


def _between(pairs, flags):
    """Per candidate, how many of its sightings have ``flags`` (P,) set."""
    cumulative = np.concatenate([[0], np.cumsum(flags[pairs.pose])])
    return cumulative[pairs.start[1:]] - cumulative[pairs.start[:-1]]


def coverage_gains(pairs, current):
    """The count deficit Σ max(0, 3 − n) each candidate's addition removes (C,)."""
    return _between(pairs, (current.count < 3) & pairs.pose_counted)


def coverage_swaps(pairs, current):
    """(removable (R,), ΔD (R, C)): the change of the count deficit of every swap, member r
    out and candidate c in: loss_r − gain_c − shared_rc, loss_r the sightings of r where
    n <= 3, gain_c those of c where n < 3, shared_rc the poses both see where n = 3 (there
    the removal and the addition cancel). Members' columns are +inf."""
    counted = pairs.pose_counted
    removable = _removable(pairs, current)
    gain = coverage_gains(pairs, current)
    critical = (current.count == 3) & counted
    delta = np.empty((removable.size, pairs.candidates))
    for k, r in enumerate(removable):
        part = pairs.sees(r)
        loss = int(np.count_nonzero((current.count[pairs.pose[part]] <= 3) & counted[pairs.pose[part]]))
        flags = np.zeros(len(counted), dtype=bool)
        flags[pairs.pose[part]] = critical[pairs.pose[part]]
        delta[k] = loss - gain - _between(pairs, flags)
    delta[:, list(current.layout)] = np.inf
    return removable, delta


# ---- accuracy: moves ranked by a bound on the worst poses ------------------------------

SENTINELS = 48
"""The worst poses of the current layout on which every move is first scored (a lower
bound of its q with percentile 100: q is a maximum over a superset)."""


def _information_at(pairs, candidates, poses):
    """(h hᵀ (len(candidates), len(poses), 6), seen (len(candidates), len(poses))) of each
    candidate at each pose, 0 and False where unseen and for −1 (no candidate)."""
    out = np.zeros((len(candidates), len(poses), 6))
    seen = np.zeros((len(candidates), len(poses)), dtype=bool)
    for k, c in enumerate(candidates):
        if c < 0:
            continue
        part = pairs.sees(c)
        mine = pairs.pose[part]
        at = np.searchsorted(mine, poses)
        hit = (at < mine.size) & (mine[np.minimum(at, mine.size - 1)] == poses)
        out[k, hit] = pairs.info[part][at[hit]]
        seen[k, hit] = True
    return out, seen


def sentinels(pairs, current):
    """The SENTINELS worst poses of counted points (the worst pose first)."""
    sigma = np.where(pairs.pose_counted, current.sigma, -np.inf)
    chosen = np.argsort(-sigma, kind="stable")[:SENTINELS]
    return np.unique(np.concatenate([[worst(pairs, current)], chosen]))


def screen(pairs, current, removals, additions):
    """The worst σ over the sentinel poses of every move (R, A): member removals[i] out (−1:
    none), additions[j] in (−1: none)."""
    poses = sentinels(pairs, current)
    base = current.total[poses]
    count = current.count[poses]
    out_info, seen_out = _information_at(pairs, removals, poses)
    in_info, seen_in = _information_at(pairs, additions, poses)
    total = base[None, None] - out_info[:, None] + in_info[None, :]
    n = count[None, None] - seen_out[:, None].astype(np.int64) + seen_in[None, :]
    sigma = plan_model.sigma(total, n, pairs.to_robot[poses], pairs.scale, pairs.bearing_sigma)
    return sigma.max(axis=-1)


def _ranked_moves(removals, additions, bound):
    """Moves (M, 2) and their bounds (M,), by bound ascending (stable)."""
    r, c = np.meshgrid(np.arange(len(removals)), np.arange(len(additions)), indexing="ij")
    order = np.argsort(bound.ravel(), kind="stable")
    moves = np.stack([np.asarray(removals)[r.ravel()], np.asarray(additions)[c.ravel()]], axis=-1)
    return moves[order], bound.ravel()[order]


def _first_improving(evaluate, current, moves, bounds, batch, exact_bound):
    """The best improving move of the first batch (in the given order) that has one, else
    None; with ``exact_bound`` the scan stops at moves whose bound exceeds q (they cannot
    improve it)."""
    for start in range(0, len(moves), batch):
        if exact_bound and bounds[start] > current.objective[0] * (1 + 1e-12):
            return None
        part = moves[start : start + batch]
        objectives = evaluate(current.layout, part)
        k = int(_order(objectives)[0])
        if _better(tuple(objectives[k]), current.objective):
            return part[k]
    return None


def greedy(pairs, evaluate, layout, count, max_sigma=None, rng=None, batch=BATCH, progress=None):
    """Add reflectors one at a time until the layout has ``count`` members, or q <=
    max_sigma (then count is the most): while some pose lacks reflectors, the candidates that
    remove the most count deficit (the GREEDY_TIES best by it, scored in full); then the
    candidates in view of the worst pose, ranked by their sentinel bound (the ``batch``
    best scored in full). With ``rng`` each step picks among the GRASP_CHOICES best."""
    current = state(pairs, layout)
    while len(current.layout) < count and not (max_sigma is not None and current.objective[0] <= max_sigma):
        gains = coverage_gains(pairs, current)
        gains[list(current.layout)] = -1
        if gains.max() > 0:
            additions = np.argsort(-gains, kind="stable")[:GREEDY_TIES]
        else:
            additions = np.setdiff1d(pairs.seen_from(worst(pairs, current)), current.layout)
            if not additions.size:
                additions = np.setdiff1d(np.arange(pairs.candidates), current.layout)
            if not additions.size:
                break
            bound = screen(pairs, current, [-1], additions)[0]
            additions = additions[np.argsort(bound, kind="stable")[:batch]]
        moves = np.stack([np.full(additions.size, -1), additions], axis=-1)
        order = _order(evaluate(current.layout, moves))
        pick = order[0] if rng is None else order[rng.integers(min(GRASP_CHOICES, len(order)))]
        current = state(pairs, current.layout + (int(additions[pick]),))
        if progress:
            progress(current)
    return current


def cover(pairs, evaluate, current, progress=None):
    """Swaps that lower the count deficit (the best ΔD of coverage_swaps, its ties scored in
    full) until none does. Returns (State, swaps)."""
    swaps = 0
    while current.objective[1] > 0 and swaps < MAX_SWAPS:
        removable, delta = coverage_swaps(pairs, current)
        if not removable.size or not delta.min() < 0:
            break
        flat = np.argsort(delta, axis=None, kind="stable")[:GREEDY_TIES]
        r, c = np.unravel_index(flat, delta.shape)
        keep = delta[r, c] < 0
        moves = np.stack([removable[r[keep]], c[keep]], axis=-1)
        objectives = evaluate(current.layout, moves)
        k = int(_order(objectives)[0])
        if not _better(tuple(objectives[k]), current.objective):
            break
        current = state(pairs, tuple(m for m in current.layout if m != moves[k][0]) + (int(moves[k][1]),))
        swaps += 1
        if progress:
            progress(current)
    return current, swaps


def descend(pairs, evaluate, current, batch=BATCH, max_sigma=None, progress=None):
    """Swap descent: the members out, the candidates in view of the worst pose in, ranked
    by their sentinel bound and scored in full in batches; the best improving move of the
    first batch that has one is taken, until none improves (with percentile 100 the scan
    ends where the bound reaches q), or q <= max_sigma. Returns (State, swaps)."""
    swaps = 0
    exact_bound = pairs.percentile >= 100
    while swaps < MAX_SWAPS and not (max_sigma is not None and current.objective[0] <= max_sigma):
        removable = _removable(pairs, current)
        additions = np.setdiff1d(pairs.seen_from(worst(pairs, current)), current.layout)
        if not removable.size or not additions.size:
            break
        moves, bounds = _ranked_moves(removable, additions, screen(pairs, current, removable, additions))
        taken = _first_improving(evaluate, current, moves, bounds, batch, exact_bound)
        if taken is None:
            break
        current = state(pairs, tuple(m for m in current.layout if m != taken[0]) + (int(taken[1]),))
        swaps += 1
        if progress:
            progress(current)
    return current, swaps


def exhaustive_chunk(pairs, count, first, stop):
    """(best objective, its layout) over the layouts of ``count`` of the free candidates
    numbered first..stop − 1 in itertools.combinations order, the fixed ones added."""
    free = range(pairs.fixed, pairs.candidates)
    fixed = tuple(range(pairs.fixed))
    best, best_layout = None, None
    for layout in itertools.islice(itertools.combinations(free, count), first, stop):
        objective = state(pairs, fixed + layout).objective
        if best is None or _better(objective, best):
            best, best_layout = objective, fixed + layout
    return best, best_layout
