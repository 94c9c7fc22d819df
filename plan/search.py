"""The layout search: the objective, incremental move scores, greedy, swaps, restarts and
the exhaustive check.

A layout is a sorted tuple of candidate indices (plan.model.Model.candidates, the fixed
reflectors always in it). Its objective on a set of poses is the tuple, compared in order,

    (q, deficit, soft)

q the ``percentile`` of the floor points' σ (each point's worst pose; inf while more than
100 − percentile % of the points cannot localize), deficit = Σ max(0, 3 − reflectors in
view) + the poses with three or more in view that are still infinite (what coverage is
missing), and soft = Σ min(σ, SOFT_CAP)² over the points (a tie-break that keeps the search
moving where q does not change: a symmetric site has its worst points in pairs). Points
that no layout of these candidates can cover (a pose of theirs sees fewer than three
candidates) are left out of the objective and reported.

The information is additive per reflector (plan.model), so a move (remove r, add c) changes
only the poses that see r or c: ``score_moves`` rescores those and the points they belong
to. The moves that can lower q must add a reflector the worst pose sees (removing one never
helps a pose), so greedy and swaps draw their additions from the candidates in view of it.

* ``greedy``: add reflectors one at a time: while some pose lacks reflectors, among those
  that remove the most count deficit; then among the candidates in view of the worst pose.
  With a random generator each step picks among the GRASP_CHOICES best (a seeded restart).
* ``cover``: swaps that lower the count deficit, every swap's change computed at once.
* ``descend``: swaps (a member out, a candidate in view of the worst pose in) by a cutting
  plane scan: every swap gets a lower bound of its q, the worst σ over a set of sentinel
  poses (with percentile 100, q is a maximum over a superset of them); the moves of the
  lowest bounds are scored in full, in batches; each scored move's own worst pose joins the
  sentinels (tightening every bound); the best improving move of the first batch that has
  one is taken; the scan stops when the lowest bound left reaches q.
* ``exhaustive_chunk``: every layout of the count, scored whole, for small sites.

The batches of moves are scored by an ``evaluate(layout, moves)`` callable
(``local_evaluator``: in the process, which is the Dask task of one start's search,
plan.planner.search_task).
"""

import dataclasses
import itertools
import math
import uuid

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

SENTINELS = 48
"""The worst poses of the current layout that bound every move's q before the scan adds
the scored moves' own worst poses."""


@dataclasses.dataclass
class Pairs:
    """Every candidate's sightings on a set of poses, by candidate (CSR: candidate c's are
    pose[start[c]:start[c + 1]] with their information h hᵀ in info[:, same]), and by pose
    (the candidates pose p sees: by_pose[pose_start[p]:pose_start[p + 1]])."""

    start: np.ndarray  # (C + 1,)
    pose: np.ndarray  # (Z,) int32, sorted within each candidate
    info: np.ndarray  # (6, Z)
    pose_start: np.ndarray  # (P + 1,)
    by_pose: np.ndarray  # (Z,) candidate indices
    point: np.ndarray  # (P,) the point of each pose (poses point-major)
    point_poses: np.ndarray  # (F, K) the poses of each point, -1 padded
    to_robot: np.ndarray | None  # (2, P) or None (plan.model.Poses.jacobian)
    scale: float  # ℓ² bound (plan.model.Model.scale_bound)
    bearing_sigma: float
    percentile: float
    fixed: int
    counted: np.ndarray  # (F,) bool: points some layout can cover (in the objective)
    pose_counted: np.ndarray  # (P,) bool: the poses of those points
    token: str = dataclasses.field(default_factory=lambda: uuid.uuid4().hex)  # names it in caches

    @property
    def candidates(self):
        return len(self.start) - 1

    def sees(self, c):
        return slice(self.start[c], self.start[c + 1])

    def seen_from(self, pose):
        return self.by_pose[self.pose_start[pose] : self.pose_start[pose + 1]]

    def jacobian(self, index):
        return None if self.to_robot is None else self.to_robot[:, index]


def sightings_chunk(model, poses, candidates):
    """[(candidate, pose indices, h hᵀ (6, k))] for some candidates: one task's share."""
    out = []
    for c in candidates:
        index, rows, _ = plan_model.sightings(model, poses, int(c))
        out.append((int(c), index.astype(np.int32), plan_model.products(rows)))
    return out


def build_pairs(model, poses, rows, percentile):
    """Pairs from the sightings of every candidate (rows: sightings_chunk's, in any order,
    one per candidate)."""
    found = sorted(rows, key=lambda row: row[0])
    if [row[0] for row in found] != list(range(model.count)):
        raise ValueError("build_pairs needs the sightings of every candidate exactly once")
    lengths = np.array([len(row[1]) for row in found])
    start = np.concatenate([[0], np.cumsum(lengths)])
    pose = np.concatenate([row[1] for row in found])
    info = np.concatenate([row[2] for row in found], axis=1)
    owner = np.repeat(np.arange(model.count), lengths)
    order = np.argsort(pose, kind="stable")
    pose_start = np.concatenate([[0], np.cumsum(np.bincount(pose, minlength=len(poses)))])
    point, points = poses.point, len(poses.points)
    per_point = np.bincount(point, minlength=points)
    point_poses = np.full((points, int(per_point.max())), -1, dtype=np.int64)
    first = np.concatenate([[0], np.cumsum(per_point)[:-1]])
    point_poses[point, np.arange(len(point)) - first[point]] = np.arange(len(point))
    degree = np.diff(pose_start)
    counted = np.where(point_poses >= 0, degree[np.maximum(point_poses, 0)] >= 3, True).all(axis=1)
    counted &= per_point > 0
    return Pairs(
        start,
        pose,
        info,
        pose_start,
        owner[order].astype(np.int32),
        point,
        point_poses,
        poses.jacobian,
        model.scale_bound,
        model.bearing_sigma,
        percentile,
        model.fixed,
        counted,
        counted[point],
    )


@dataclasses.dataclass
class State:
    """A layout's sums on the poses of Pairs and its objective."""

    layout: tuple
    total: np.ndarray  # (6, P)
    count: np.ndarray  # (P,)
    sigma: np.ndarray  # (P,)
    point_sigma: np.ndarray  # (F,), -inf for points left out of the objective
    objective: tuple
    worst: int  # the pose that decides q


def _pose_sigma(pairs, total, count, index=slice(None)):
    return plan_model.sigma(total, count, pairs.jacobian(index), pairs.scale, pairs.bearing_sigma)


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
    """(rank of the percentile among the counted points sorted ascending, their number)."""
    counted = int(np.count_nonzero(pairs.counted))
    return max(0, math.ceil(pairs.percentile / 100.0 * counted) - 1), counted


def _quantile(pairs, point_sigma):
    """(q, the point at the percentile): q the percentile of the counted points' σ."""
    rank, counted = _rank(pairs)
    if not counted:
        return 0.0, 0
    if rank == counted - 1:
        point = int(np.argmax(point_sigma))
    else:
        skip = len(point_sigma) - counted  # the -inf of points left out sort first
        point = int(np.argpartition(point_sigma, skip + rank)[skip + rank])
    return float(point_sigma[point]), point


def _soft(point_sigma):
    capped = np.minimum(point_sigma[point_sigma > -np.inf], SOFT_CAP)
    return float(np.sum(capped * capped))


def _worst_pose(pairs, sigma, point):
    poses = pairs.point_poses[point]
    poses = poses[poses >= 0]
    return int(poses[np.argmax(sigma[poses])])


def state(pairs, layout):
    """The State of a layout."""
    layout = tuple(sorted(int(c) for c in layout))
    total = np.zeros((6, len(pairs.point)))
    count = np.zeros(len(pairs.point), dtype=np.int64)
    for c in layout:
        part = pairs.sees(c)
        total[:, pairs.pose[part]] += pairs.info[:, part]
        count[pairs.pose[part]] += 1
    sigma = _pose_sigma(pairs, total, count)
    point_sigma = _point_worst(pairs, sigma, np.arange(len(pairs.point_poses)))
    q, point = _quantile(pairs, point_sigma)
    objective = (q, _deficit(pairs, count, sigma), _soft(point_sigma))
    return State(layout, total, count, sigma, point_sigma, objective, _worst_pose(pairs, sigma, point))


_CACHE = {}
CACHED_STATES = 8
"""States kept per process (the batches of one round share one; restarts side by side each
have theirs)."""


def _cached_state(pairs, layout):
    """state() of a layout on this Pairs, from the last CACHED_STATES asked for."""
    key = (pairs.token, tuple(layout))
    if key in _CACHE:
        _CACHE[key] = _CACHE.pop(key)  # most recent last
    else:
        while len(_CACHE) >= CACHED_STATES:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = state(pairs, layout)
    return _CACHE[key]


def _sorted_unique(values):
    """np.unique of an already sorted array."""
    if not values.size:
        return values
    return values[np.concatenate([[True], values[1:] != values[:-1]])]


def score_moves(pairs, layout, moves):
    """(M, 4) for moves (M, 2) of (r, c) from ``layout`` (−1: none, an addition or a removal
    alone): the objective (q, deficit, soft) of ``layout`` − r + c and the pose that decides
    its q."""
    base = _cached_state(pairs, layout)
    scratch = base.sigma.copy()
    point_scratch = base.point_sigma.copy()
    mark = np.zeros(len(scratch), dtype=bool)
    where = np.zeros(len(scratch), dtype=np.int64)
    out = np.empty((len(moves), 4))
    for k, (r, c) in enumerate(np.asarray(moves, dtype=np.int64).reshape(-1, 2)):
        parts = [(pairs.sees(m), sign) for m, sign in ((r, -1.0), (c, 1.0)) if m >= 0]
        for part, _ in parts:
            mark[pairs.pose[part]] = True
        changed = np.flatnonzero(mark)
        mark[changed] = False
        where[changed] = np.arange(changed.size)
        total, count = base.total[:, changed], base.count[changed].copy()
        for part, sign in parts:
            at = where[pairs.pose[part]]
            total[:, at] += sign * pairs.info[:, part]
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
        q, point = _quantile(pairs, point_scratch)
        out[k] = (q, deficit, soft, _worst_pose(pairs, scratch, point))
        scratch[changed] = base.sigma[changed]
        point_scratch[points] = base.point_sigma[points]
    return out


def local_evaluator(pairs):
    """evaluate(layout, moves) in this process."""
    return lambda layout, moves: score_moves(pairs, layout, moves)


def _order(objectives):
    """Row indices of objectives (M, ≥3) from best to worst (lexicographic on the first
    three columns, stable)."""
    return np.lexsort(objectives[:, :3].T[::-1])


def better(a, b):
    """Objective a strictly better than b (compared in order, a relative slack on the floats)."""
    for x, y, slack in zip(a[:3], b[:3], (1e-12, 0, 1e-12)):
        if x < y - slack * abs(y) or (x < y and slack == 0):
            return True
        if x > y + slack * abs(y):
            return False
    return False


def removable(pairs, current):
    """The members that may leave the layout (not the fixed reflectors)."""
    return np.array([m for m in current.layout if m >= pairs.fixed], dtype=np.int64)


def _swap(layout, move):
    return tuple(m for m in layout if m != move[0]) + (int(move[1]),)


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
    members = removable(pairs, current)
    gain = coverage_gains(pairs, current)
    critical = (current.count == 3) & counted
    delta = np.empty((members.size, pairs.candidates))
    for k, r in enumerate(members):
        seen = pairs.pose[pairs.sees(r)]
        loss = int(np.count_nonzero((current.count[seen] <= 3) & counted[seen]))
        flags = np.zeros(len(counted), dtype=bool)
        flags[seen] = critical[seen]
        delta[k] = loss - gain - _between(pairs, flags)
    delta[:, list(current.layout)] = np.inf
    return members, delta


# ---- bounds on the sentinel poses -------------------------------------------------------


def _information_at(pairs, candidates, poses):
    """(h hᵀ (6, len(candidates), len(poses)), seen (len(candidates), len(poses))) of each
    candidate at each pose, 0 and False where unseen and for −1 (no candidate)."""
    info = np.zeros((6, len(candidates), len(poses)))
    seen = np.zeros((len(candidates), len(poses)), dtype=bool)
    for k, c in enumerate(candidates):
        if c < 0:
            continue
        part = pairs.sees(c)
        mine = pairs.pose[part]
        at = np.searchsorted(mine, poses)
        hit = (at < mine.size) & (mine[np.minimum(at, mine.size - 1)] == poses)
        info[:, k, hit] = pairs.info[:, part][:, at[hit]]
        seen[k, hit] = True
    return info, seen


def bounds(pairs, current, removals, additions, poses):
    """The worst σ over ``poses`` of every move (R, A): removals[i] out (−1: none),
    additions[j] in (−1: none) — a lower bound of the move's q with percentile 100."""
    poses = np.asarray(poses, dtype=np.int64)
    out_info, out_seen = _information_at(pairs, removals, poses)
    in_info, in_seen = _information_at(pairs, additions, poses)
    total = current.total[:, None, None, poses] - out_info[:, :, None] + in_info[:, None, :]
    count = current.count[poses] - out_seen[:, None].astype(np.int64) + in_seen[None, :]
    jacobian = pairs.jacobian(poses)
    sigma = plan_model.sigma(total, count, jacobian, pairs.scale, pairs.bearing_sigma)
    return sigma.max(axis=-1)


def sentinels(pairs, current):
    """The worst pose and the SENTINELS worst poses of counted points."""
    sigma = np.where(pairs.pose_counted, current.sigma, -np.inf)
    chosen = np.argpartition(-sigma, min(SENTINELS, len(sigma) - 1))[:SENTINELS]
    return np.unique(np.concatenate([[current.worst], chosen]))


def greedy(pairs, evaluate, layout, count, max_sigma=None, rng=None, batch=BATCH, progress=None):
    """Add reflectors one at a time until the layout has ``count`` members, or q <=
    max_sigma (then count is the most): while some pose lacks reflectors, the GREEDY_TIES
    candidates that remove the most count deficit, scored in full; then the candidates in
    view of the worst pose, the ``batch`` of the lowest sentinel bound scored in full. With
    ``rng`` each step picks among the GRASP_CHOICES best."""
    current = state(pairs, layout)
    while len(current.layout) < count and not (max_sigma is not None and current.objective[0] <= max_sigma):
        gains = coverage_gains(pairs, current)
        gains[list(current.layout)] = -1
        if gains.max() > 0:
            additions = np.argsort(-gains, kind="stable")[:GREEDY_TIES]
        else:
            additions = np.setdiff1d(pairs.seen_from(current.worst), current.layout)
            if not additions.size:
                additions = np.setdiff1d(np.arange(pairs.candidates), current.layout)
            if not additions.size:
                break
            bound = bounds(pairs, current, [-1], additions, sentinels(pairs, current))[0]
            additions = additions[np.argsort(bound, kind="stable")[:batch]]
        moves = np.stack([np.full(additions.size, -1), additions], axis=-1)
        order = _order(evaluate(current.layout, moves))
        pick = order[0] if rng is None else order[rng.integers(min(GRASP_CHOICES, len(order)))]
        current = state(pairs, current.layout + (int(additions[pick]),))
        if progress:
            progress(current)
    return current


def cover(pairs, evaluate, current, progress=None):
    """Swaps that lower the count deficit (the best ΔD of coverage_swaps, its GREEDY_TIES
    best scored in full) until none does. Returns (State, swaps)."""
    swaps = 0
    while current.objective[1] > 0 and swaps < MAX_SWAPS:
        members, delta = coverage_swaps(pairs, current)
        if not members.size or not delta.min() < 0:
            break
        flat = np.argsort(delta, axis=None, kind="stable")[:GREEDY_TIES]
        r, c = np.unravel_index(flat, delta.shape)
        keep = delta[r, c] < 0
        moves = np.stack([members[r[keep]], c[keep]], axis=-1)
        objectives = evaluate(current.layout, moves)
        k = int(_order(objectives)[0])
        if not better(tuple(objectives[k]), current.objective):
            break
        current = state(pairs, _swap(current.layout, moves[k]))
        swaps += 1
        if progress:
            progress(current)
    return current, swaps


def _scan(pairs, evaluate, current, members, additions, batch):
    """The best improving swap of the first batch that has one, by the cutting-plane scan
    (module doc), or None."""
    exact = pairs.percentile >= 100
    poses = sentinels(pairs, current)
    bound = bounds(pairs, current, members, additions, poses).ravel()
    moves = np.stack(np.meshgrid(members, additions, indexing="ij"), axis=-1).reshape(-1, 2)
    done = np.zeros(len(moves), dtype=bool)
    q = current.objective[0]
    while not done.all():
        left = np.flatnonzero(~done)
        if exact and bound[left].min() > q * (1 + 1e-12):
            return None
        pick = left[np.argsort(bound[left], kind="stable")[:batch]]
        done[pick] = True
        scored = evaluate(current.layout, moves[pick])
        k = int(_order(scored)[0])
        if better(tuple(scored[k]), current.objective):
            return moves[pick[k]]
        new = np.setdiff1d(scored[:, 3].astype(np.int64), poses)
        if new.size:
            poses = np.concatenate([poses, new])
            bound = np.maximum(bound, bounds(pairs, current, members, additions, new).ravel())
    return None


def descend(pairs, evaluate, current, batch=BATCH, max_sigma=None, progress=None):
    """Swap descent (module doc) until no swap improves, or q <= max_sigma. Returns
    (State, swaps)."""
    swaps = 0
    while swaps < MAX_SWAPS and not (max_sigma is not None and current.objective[0] <= max_sigma):
        members = removable(pairs, current)
        additions = np.setdiff1d(pairs.seen_from(current.worst), current.layout)
        if not members.size or not additions.size:
            break
        taken = _scan(pairs, evaluate, current, members, additions, batch)
        if taken is None:
            break
        current = state(pairs, _swap(current.layout, taken))
        swaps += 1
        if progress:
            progress(current)
    return current, swaps


EXHAUSTIVE_BATCH = 256
"""Layouts scored at once by exhaustive_chunk."""


def _dense(pairs):
    """(information (C, 6, P), seen (C, P)) of every candidate at every pose."""
    info = np.zeros((pairs.candidates, 6, len(pairs.point)))
    seen = np.zeros((pairs.candidates, len(pairs.point)), dtype=np.int64)
    for c in range(pairs.candidates):
        part = pairs.sees(c)
        info[c][:, pairs.pose[part]] = pairs.info[:, part]
        seen[c, pairs.pose[part]] = 1
    return info, seen


def objectives(pairs, layouts, dense=None):
    """The objective (L, 3) of each of the layouts (L, k) at once (dense: _dense(pairs))."""
    info, seen = _dense(pairs) if dense is None else dense
    layouts = np.asarray(layouts, dtype=np.int64)
    total = info[layouts].sum(axis=1)  # (L, 6, P)
    count = seen[layouts].sum(axis=1)  # (L, P)
    sigma = plan_model.sigma(np.moveaxis(total, 1, 0), count, pairs.to_robot, pairs.scale, pairs.bearing_sigma)
    index = pairs.point_poses
    point_sigma = np.where(index >= 0, sigma[:, np.maximum(index, 0)], -np.inf).max(axis=-1)
    point_sigma = np.where(pairs.counted, point_sigma, -np.inf)
    rank, counted = _rank(pairs)
    skip = point_sigma.shape[1] - counted
    q = np.partition(point_sigma, skip + rank, axis=1)[:, skip + rank] if counted else np.zeros(len(layouts))
    missing = np.maximum(0, 3 - count) + ((count >= 3) & ~np.isfinite(sigma))
    deficit = np.sum(missing, axis=1, where=pairs.pose_counted)
    capped = np.minimum(np.where(point_sigma > -np.inf, point_sigma, 0.0), SOFT_CAP)
    return np.stack([q, deficit, np.sum(capped * capped, axis=1)], axis=-1)


def exhaustive_chunk(pairs, count, first, stop):
    """(best objective, its layout) over the layouts of ``count`` of the free candidates
    numbered first..stop − 1 in itertools.combinations order, the fixed ones added."""
    free = range(pairs.fixed, pairs.candidates)
    fixed = tuple(range(pairs.fixed))
    dense = _dense(pairs)
    best, best_layout = None, None
    layouts = itertools.islice(itertools.combinations(free, count), first, stop)
    while True:
        batch = [fixed + layout for layout in itertools.islice(layouts, EXHAUSTIVE_BATCH)]
        if not batch:
            break
        scored = objectives(pairs, batch, dense)
        k = int(_order(scored)[0])
        if best is None or better(tuple(scored[k]), best):
            best, best_layout = tuple(float(v) for v in scored[k]), batch[k]
    return best, best_layout
