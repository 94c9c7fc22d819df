"""`anglestate plan`: from a site to a layout, its σ over the floor and the checks.

1. The model (plan.model): candidates along the outline and the obstacles, the fixed
   reflectors, the sensor. The poses where accuracy counts: every floor point of the grid
   at [site] headings headings (one when the heading cannot matter), or the samples of
   [site] paths at their heading (the *fine* set).
2. The *search* set: the fine set's points on a coarser grid (every s-th row and column,
   s the smallest with at most SEARCH_POSES poses; every s-th path sample), all headings.
   The sightings of every candidate there, as tasks (plan.engine).
3. The search (plan.search) from ``restarts`` starts, one task each, side by side on the
   workers: the greedy, then coverage swaps, then the swap descent; the first start
   greedy, the others its seeded GRASP variant. The best objective wins.
4. Refinement: the layout is evaluated exactly on the fine set; while a fine point is
   worse than the search set's q, the REFINE_POINTS worst fine points join the search set
   and the descent goes on from the layout, in a task (at most REFINE_ROUNDS rounds); the
   layout of the best q on the fine set is kept. With percentile 100 and convergence the
   search then optimised the fine set's own worst point.
5. The exact evaluation on the fine set, the exhaustive optimum on small sites (the search
   set is then the fine set), and the same number of reflectors evenly spaced along the
   walls for comparison.
"""

import dataclasses
import math
import time

import numpy as np

from . import geometry, search
from . import model as plan_model
from .site import SiteError

SEARCH_POSES = 40_000
"""The search set's size at most (poses): the fine set's points are thinned on the grid
until it fits (1 m for the 0.25 m warehouse grid at 8 headings)."""

REFINE_ROUNDS = 4
REFINE_POINTS = 128
"""Rounds of refinement at most, and fine points added to the search set per round."""

EXHAUSTIVE_LAYOUTS = 20_000
"""The exhaustive check runs when the site has at most this many layouts of the count."""

RESTARTS = 4
"""Searches from different starts by default: the greedy one and two seeded GRASP ones."""


@dataclasses.dataclass
class Floor:
    """The fine set and where its points are on the grid (for the map)."""

    poses: plan_model.Poses
    shape: tuple | None  # (rows, columns) of the grid, None for paths
    cells: np.ndarray | None  # flat grid index of every point
    origin: np.ndarray | None  # the grid's lower left corner (m)


@dataclasses.dataclass
class Result:
    site: object
    model: plan_model.Model
    layout: tuple  # candidate indices, fixed first
    floor: Floor
    evaluation: plan_model.Evaluation  # on the fine set
    point_sigma: np.ndarray  # per fine point, the worst of its poses
    walls: dict  # the same number of reflectors evenly along the walls
    exhaustive: dict | None
    search: dict
    seconds: dict

    @property
    def positions(self):
        return self.model.candidates[list(self.layout)]


def fine_floor(model, site):
    """The poses where accuracy counts (the fine set)."""
    floor = site.floor
    count = 1 if site.heading_free else floor.headings
    if floor.paths:
        return Floor(plan_model.path_poses(model, floor.paths, floor.grid), None, None, None)
    points, shape, cells = geometry.floor_grid(model.outline, model.obstacles, floor.grid)
    return Floor(plan_model.floor_poses(model, points, count), shape, cells, model.outline.min(axis=0))


def search_index(floor):
    """Pose indices of the search set: the fine points every s-th row and column (every
    s-th path sample), s the smallest that keeps at most SEARCH_POSES poses."""
    poses = floor.poses
    total = len(poses)
    if total <= SEARCH_POSES:
        return np.arange(total), 1
    if floor.shape is None:
        step = math.ceil(total / SEARCH_POSES)
        keep = np.arange(len(poses.points)) % step == step // 2
        return np.flatnonzero(keep[poses.point]), step
    step = math.ceil(math.sqrt(total / SEARCH_POSES))
    rows, columns = np.unravel_index(floor.cells, floor.shape)
    keep = (rows % step == step // 2) & (columns % step == step // 2)
    return np.flatnonzero(keep[poses.point]), step


def walls_layout(model, count):
    """A Model whose candidates are ``count`` reflectors evenly spaced along the outline
    (by arc length, the first half a spacing from the first vertex), all in the layout."""
    starts, ends = geometry.edges(model.outline)
    lengths = np.hypot(*(ends - starts).T)
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    along = (np.arange(count) + 0.5) * cumulative[-1] / count
    edge = np.searchsorted(cumulative, along, side="right") - 1
    positions = starts[edge] + ((along - cumulative[edge]) / lengths[edge])[:, None] * (ends - starts)[edge]
    clear = geometry.clearance_points(positions, edge, np.zeros(count, dtype=bool), model.outline, True)
    return dataclasses.replace(model, candidates=positions, clearance=clear, fixed=0)


def prepare(site):
    """The site's Model, with the goal checked against its candidates (SiteError)."""
    model = plan_model.build_model(site)
    _check_goal(site, model)
    return model


def _check_goal(site, model):
    free = model.count - model.fixed
    count = site.goal.reflectors
    if count is not None and count > free:
        raise SiteError(
            f"{site.source}: [goal] reflectors: expected at most the {free} candidate mounts "
            f"([candidates] spacing {site.candidates.spacing:g} m), got {count}"
        )
    if model.fixed + free < 3:
        raise SiteError(f"{site.source}: [candidates]: {model.fixed + free} mounts in all, expected at least 3")


def _sightings(engine, model_future, model, poses):
    """Pairs' raw sightings of every candidate on ``poses``, as tasks."""
    poses_future = engine.scatter(poses)
    chunks = engine.chunks(model.count)
    found = engine.map(
        search.sightings_chunk, "sightings", [model_future] * len(chunks), [poses_future] * len(chunks), chunks
    )
    return [row for chunk in found for row in chunk]


def _one_search(pairs, evaluate, goal, model, rng):
    """greedy → coverage swaps → descent (→ with max_sigma, as few reflectors as reach it)."""
    fixed = tuple(range(model.fixed))
    count = model.count if goal.max_sigma is not None else model.fixed + goal.reflectors
    current = search.greedy(pairs, evaluate, fixed, count, goal.max_sigma, rng)
    current, covers = search.cover(pairs, evaluate, current)
    current, swaps = search.descend(pairs, evaluate, current, max_sigma=goal.max_sigma)
    if goal.max_sigma is not None:
        current, more = _fewest(pairs, evaluate, current, goal.max_sigma)
        swaps += more
    return current, covers + swaps


def _fewest(pairs, evaluate, current, max_sigma):
    """With the σ goal reached, drop the member whose removal hurts least and search again,
    while the goal is still reached."""
    swaps = 0
    while current.objective[0] <= max_sigma and len(current.layout) > max(pairs.fixed, 3):
        removable = search.removable(pairs, current)
        if not removable.size:
            break
        objectives = evaluate(current.layout, np.stack([removable, np.full(removable.size, -1)], -1))
        out = removable[int(search._order(objectives)[0])]
        trial = search.state(pairs, tuple(m for m in current.layout if m != out))
        trial, covers = search.cover(pairs, evaluate, trial)
        trial, more = search.descend(pairs, evaluate, trial, max_sigma=max_sigma)
        if trial.objective[0] > max_sigma:
            break
        current, swaps = trial, swaps + covers + more
    return current, swaps


def _evaluate(engine, model_future, chunks, members):
    """plan.model.evaluate of ``members`` on the fine set (its scattered chunks), joined."""
    parts = engine.map(plan_model.evaluate, "evaluate", [model_future] * len(chunks), chunks, [members] * len(chunks))
    return plan_model.Evaluation(
        np.concatenate([p.sigma for p in parts]),
        np.concatenate([p.count for p in parts]),
        np.sum([p.seen_from for p in parts], axis=0),
    )


def point_worst(poses, sigma):
    """Each point's worst pose σ."""
    worst = np.full(len(poses.points), -np.inf)
    np.maximum.at(worst, poses.point, sigma)
    return worst


def plan(site, engine, restarts=RESTARTS, seed=0):
    """Plan the site's layout on the Engine; a Result."""
    seconds = {}
    started = time.perf_counter()
    model = prepare(site)
    floor = fine_floor(model, site)
    index, step = search_index(floor)
    search_poses = floor.poses.subset(index)
    model_future = engine.scatter(model)
    raw = _sightings(engine, model_future, model, search_poses)
    pairs = search.build_pairs(model, search_poses, raw, site.goal.percentile)
    seconds["sightings"] = time.perf_counter() - started

    mark = time.perf_counter()
    best, found = _restarts(engine, pairs, site.goal, model, restarts, seed)
    seconds["search"] = time.perf_counter() - mark

    mark = time.perf_counter()
    pieces = engine.chunks(len(floor.poses))
    fine_chunks = [engine.scatter(floor.poses.subset(np.arange(r.start, r.stop))) for r in pieces]
    rounds = []
    current, kept = best, None
    for round_ in range(REFINE_ROUNDS + 1):
        evaluation = _evaluate(engine, model_future, fine_chunks, current.layout)
        worst = point_worst(floor.poses, evaluation.sigma)
        fine_q = float(np.percentile(worst, site.goal.percentile, method="higher"))
        q = current.objective[0]
        rounds.append({"search_q": q, "fine_q": fine_q, "search_poses": int(len(search_poses))})
        key = _fine_key(site.goal, fine_q, len(current.layout))
        if kept is None or key < kept[0]:
            kept = (key, current, evaluation)
        converged = site.goal.percentile < 100 or not fine_q > q * (1 + 1e-9)
        if converged or round_ == REFINE_ROUNDS:
            break
        added = np.argsort(-worst, kind="stable")[:REFINE_POINTS]
        extra_poses = floor.poses.subset(np.flatnonzero(np.isin(floor.poses.point, added)))
        offset = len(search_poses)
        more = _sightings(engine, model_future, model, extra_poses)
        raw = raw + [(c, idx + offset, info) for c, idx, info in more]
        search_poses = _join(search_poses, extra_poses)
        pairs = search.build_pairs(model, search_poses, _by_candidate(raw), site.goal.percentile)
        (current,) = engine.map(refine_task, "descent", [engine.scatter(pairs)], [site.goal], [current.layout])
    _, current, evaluation = kept
    seconds["refine"] = time.perf_counter() - mark

    mark = time.perf_counter()
    walls_model = walls_layout(model, len(current.layout))
    walls = _evaluate(engine, engine.scatter(walls_model), fine_chunks, tuple(range(walls_model.count)))
    exhaustive = _exhaustive(engine, pairs, model, site, current, step) if step == 1 else None
    seconds["checks"] = time.perf_counter() - mark
    seconds["total"] = time.perf_counter() - started
    return Result(
        site,
        model,
        current.layout,
        floor,
        evaluation,
        point_worst(floor.poses, evaluation.sigma),
        {"model": walls_model, "evaluation": walls, "point_sigma": point_worst(floor.poses, walls.sigma)},
        exhaustive,
        {
            "restarts": found,
            "rounds": rounds,
            "search_step": step,
            "search_poses": int(len(search_poses)),
            "fine_poses": int(len(floor.poses)),
            "candidates": int(model.count),
        },
        seconds,
    )


def _fine_key(goal, fine_q, count):
    """Which of the refinement's layouts to keep: the lowest q on the fine set; with
    max_sigma, first those that reach it, by their count."""
    if goal.max_sigma is None:
        return (fine_q,)
    reached = fine_q <= goal.max_sigma
    return (not reached, count if reached else 0, fine_q)


def _by_candidate(raw):
    """Sightings rows merged per candidate (the refinement adds rows for each again)."""
    merged = {}
    for c, idx, info in raw:
        merged.setdefault(c, []).append((idx, info))
    return [
        (c, np.concatenate([i for i, _ in rows]), np.concatenate([v for _, v in rows], axis=1))
        for c, rows in sorted(merged.items())
    ]


def _join(a, b):
    """Poses a then b, b's points numbered after a's."""
    return plan_model.Poses(
        np.concatenate([a.robot, b.robot]),
        np.concatenate([a.sensor, b.sensor]),
        np.concatenate([a.to_robot, b.to_robot], axis=1),
        np.concatenate([a.point, b.point + len(a.points)]),
        np.concatenate([a.points, b.points]),
    )  # a new token: a new set of poses


def search_task(pairs, goal, model, seed, k):
    """One start's search in a task, its moves scored in the task: (State, moves taken)."""
    rng = None if k == 0 else np.random.default_rng([seed, k])
    return _one_search(pairs, search.local_evaluator(pairs), goal, model, rng)


def refine_task(pairs, goal, layout):
    """The search's continuation from ``layout`` on a grown search set, in a task: coverage
    swaps and the descent (with max_sigma, first the greedy until it is reached again)."""
    evaluate = search.local_evaluator(pairs)
    current = search.state(pairs, layout)
    if goal.max_sigma is not None and current.objective[0] > goal.max_sigma:
        current = search.greedy(pairs, evaluate, current.layout, pairs.candidates, goal.max_sigma)
    current, _ = search.cover(pairs, evaluate, current)
    return search.descend(pairs, evaluate, current, max_sigma=goal.max_sigma)[0]


def _restarts(engine, pairs, goal, model, restarts, seed):
    """The searches from ``restarts`` starts, one task each, side by side on the workers;
    (best State, [per start: objective, moves])."""
    count = max(1, restarts)
    shared = engine.scatter(pairs)
    results = engine.map(
        search_task, "search", [shared] * count, [goal] * count, [model] * count, [seed] * count, range(count)
    )
    found = [
        {"start": "greedy" if k == 0 else f"grasp seed {seed},{k}", "objective": list(r[0].objective), "swaps": r[1]}
        for k, r in enumerate(results)
    ]
    best = results[0][0]
    for current, _ in results[1:]:
        if search.better(current.objective, best.objective):
            best = current
    return best, found


def _exhaustive(engine, pairs, model, site, current, step):
    """The best layout of the count over every layout, on the search set (the fine set
    here), beside the planned one; None when there are too many layouts."""
    free = model.count - model.fixed
    count = len(current.layout) - model.fixed
    total = math.comb(free, count)
    if total > EXHAUSTIVE_LAYOUTS:
        return None
    pairs_future = engine.scatter(pairs)
    bounds = np.linspace(0, total, min(total, engine.workers * 4) + 1).round().astype(int)
    ranges = [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    parts = engine.map(
        search.exhaustive_chunk,
        "exhaustive",
        [pairs_future] * len(ranges),
        [count] * len(ranges),
        [a for a, _ in ranges],
        [b for _, b in ranges],
    )
    best, layout = parts[0]
    for objective, candidate in parts[1:]:
        if search.better(objective, best):
            best, layout = objective, candidate
    return {"layouts": total, "optimum": list(best), "optimum_layout": list(layout), "planned": list(current.objective)}
