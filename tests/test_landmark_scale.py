"""Association and start-up that scale with what is in view (issue #24, item 2): the grid
index over landmarks (runtime.landmark_grid) against brute-force scans, the association
over the landmarks near the pose against the whole map, the co-visibility pruning of the
start-up's triples against the true triple of simulated scans, the pose EKF over a map of
more landmarks than its program holds, and the start-up without ids on a dense map."""

import itertools
import math
import pickle

import numpy as np
import pytest

from anglestate.bench import no_ids_scale
from anglestate.runtime import association, se2
from anglestate.runtime.filters import PoseEKF
from anglestate.runtime.landmark_grid import LandmarkGrid
from anglestate.runtime.localizer import Localizer, LocalizerConfig
from anglestate.runtime.localizer.associator import Associator
from anglestate.runtime.localizer.landmarks import LandmarkMap
from anglestate.runtime.localizer.replay import run
from anglestate.runtime.triangulation import triangulate, wrap_angle


def _maps(rng):
    """Random maps: uniform, clustered, one or no landmark, collinear, and one spread far
    wider than its cells (MAX_CELLS makes them larger)."""
    yield rng.uniform((0.0, 0.0), (100.0, 60.0), (300, 2))
    yield rng.normal(0.0, 3.0, (80, 2)) + rng.choice([-20.0, 0.0, 20.0], (80, 1))
    yield np.zeros((0, 2))
    yield np.array([[1.0, 2.0]])
    yield np.column_stack([np.linspace(-50.0, 50.0, 40), np.full(40, 3.0)])
    yield rng.uniform(-1e6, 1e6, (200, 2))


def _brute(xy, centre, radius):
    return np.flatnonzero(np.hypot(*(xy - centre).T) <= radius) if len(xy) else np.zeros(0, dtype=np.intp)


def test_the_grid_returns_exactly_the_landmarks_a_scan_of_the_map_returns():
    rng = np.random.default_rng(24)
    for xy in _maps(rng):
        for cell in (0.7, 5.0, 12.0, math.inf):
            grid = LandmarkGrid(xy, cell)
            span = np.ptp(xy, axis=0).max() if len(xy) else 10.0
            centres = (xy.mean(axis=0) if len(xy) else np.zeros(2)) + rng.uniform(-0.7, 0.7, (60, 2)) * span
            radii = rng.uniform(0.0, 0.4, 60) * span
            for centre, radius in zip(centres, radii):
                assert np.array_equal(grid.within(centre, radius), _brute(xy, centre, radius))
            table = grid.within_many(centres, float(radii[0]))
            for centre, row in zip(centres, table):
                assert np.array_equal(row[row >= 0], _brute(xy, centre, radii[0]))
            if len(xy) > 1:
                starts, neighbours = grid.pairs(float(radii[1]))
                for i in range(len(xy)):
                    expected = _brute(xy, xy[i], radii[1])
                    assert np.array_equal(neighbours[starts[i] : starts[i + 1]], expected[expected != i])
                cells = grid.near_cells(float(radii[2]))
                for point in rng.uniform(xy.min(axis=0), xy.max(axis=0), (20, 2)):  # inside the grid
                    row = cells[grid.cell_of(point)]
                    assert set(_brute(xy, point, radii[2]).tolist()) <= set(row[row >= 0].tolist())


def test_a_bad_cell_size_is_refused_naming_it():
    with pytest.raises(ValueError, match="cell size must be a positive number, got -1"):
        LandmarkGrid(np.zeros((3, 2)), -1.0)
    with pytest.raises(ValueError, match="got nan"):
        LandmarkGrid(np.zeros((3, 2)), math.nan)


class _Filter:
    def __init__(self, pose, covariance):
        self._pose, self._covariance = np.asarray(pose, dtype=float), np.asarray(covariance, dtype=float)

    def pose_and_covariance(self):
        return self._pose.copy(), self._covariance.copy()


def test_the_association_over_the_landmarks_near_the_pose_decides_as_over_the_whole_map():
    """gate_candidates, the predictive log-likelihood and the joint association of an
    instant through the Associator (the grid's landmarks within view_radius) against the
    same functions on the whole map: the same landmarks, the same numbers."""
    rng = np.random.default_rng(7)
    xy = rng.uniform((0.0, 0.0), (100.0, 60.0), (300, 2))
    for _ in range(40):
        sensor = {
            "range": [float(rng.uniform(0.0, 1.0)), float(rng.uniform(4.0, 15.0))],
            "field_of_view": float(rng.choice([1.117, math.pi, 1.5 * math.pi, 2 * math.pi])),
            "mount": [float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.5, 0.5))],
        }
        config = LocalizerConfig().updated({"sensor": sensor, "filter": {"bearing_sigma": 0.01}})
        associator = Associator(LandmarkMap(xy), config)
        pose = np.array([*rng.uniform((-5.0, -5.0), (105.0, 65.0)), rng.uniform(-math.pi, math.pi)])
        sigma = rng.choice([0.01, 0.3, 2.0])
        covariance = np.diag([sigma**2, (0.7 * sigma) ** 2, 0.01])
        filter = _Filter(pose, covariance)
        mount, variance, view = config.sensor.mount, config.filter.bearing_sigma**2, config.sensor
        beta, _, r = association.bearings_and_jacobian(pose, mount, xy)
        visible = np.flatnonzero((r <= view.range[1]) & (np.abs(beta) <= 0.5 * view.field_of_view))
        bearings = beta[visible[:4]] + rng.normal(0.0, 0.01, len(visible[:4]))
        for z in list(bearings) + [float(rng.uniform(-math.pi, math.pi))]:
            args = (mount, z, variance)
            whole = association.gate_candidates(
                pose, covariance, xy, *args, associator.gate(1), view.range, view.field_of_view
            )
            near, part = associator.against(association.gate_candidates, filter, z, associator.gate(1))
            assert np.array_equal(near[part[0]], whole[0]) and np.array_equal(part[1], whole[1])
            expected = association.predictive_log_likelihood(
                pose, covariance, xy, *args, 0.05, view.range, view.field_of_view
            )
            assert associator.log_likelihood(filter, z, 0.05) == expected
        if len(bearings):
            instant = [(0.0, None, float(z)) for z in bearings]
            decided = associator._joint_for(filter, instant)
            whole = association.joint_associations(
                pose, covariance, xy, mount, bearings, variance, associator.gate, view.range, view.field_of_view
            )
            assert [decided[id(entry)] for entry in instant] == whole


def _exhaustive_joint(pose, covariance, landmarks, mount, bearings, variance, gate_of, sensor_range, fov):
    """The joint association by visiting every assignment (the rule of
    association.joint_associations without its pruning)."""
    candidates = [
        association.gate_candidates(pose, covariance, landmarks, mount, z, variance, gate_of(1), sensor_range, fov)[
            0
        ].tolist()
        for z in bearings
    ]
    beta, h, _ = association.bearings_and_jacobian(pose, mount, landmarks)
    compatible, largest = [], 0
    for chosen in itertools.product(*[[None] + c for c in candidates]):
        used = [landmark for landmark in chosen if landmark is not None]
        if not used or len(set(used)) < len(used):
            continue
        rows = [d for d, landmark in enumerate(chosen) if landmark is not None]
        nu = wrap_angle(np.asarray(bearings)[rows] - beta[used])
        s = h[used] @ covariance @ h[used].T + variance * np.eye(len(used))
        if float(nu @ np.linalg.solve(s, nu)) <= gate_of(len(used)):
            if len(used) > largest:
                compatible, largest = [], len(used)
            if len(used) == largest:
                compatible.append(chosen)
    decided = []
    for d, c in enumerate(candidates):
        choices = {chosen[d] for chosen in compatible}
        if not c:
            decided.append(("rejected", None))
        elif len(choices) == 1:
            (landmark,) = choices
            decided.append(("rejected", None) if landmark is None else ("associated", landmark))
        else:
            decided.append(("ambiguous", None))
    return decided


def test_the_joint_association_decides_as_visiting_every_assignment():
    """The pruned search (larger assignments first, branches that cannot reach the largest
    compatible size cut) against the exhaustive one, on crowded instants where detections
    share candidates, some spurious."""
    rng = np.random.default_rng(11)
    config = LocalizerConfig().updated({"filter": {"bearing_sigma": 0.01}})
    gate_of = Associator(None, config).gate
    checked = 0
    for _ in range(60):
        landmarks = rng.uniform(-6.0, 6.0, (int(rng.integers(3, 9)), 2))
        pose = np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)])
        covariance = np.diag([0.05, 0.05, 0.02]) * rng.uniform(0.1, 3.0)
        beta, _, _ = association.bearings_and_jacobian(pose, np.zeros(3), landmarks)
        picked = rng.choice(len(landmarks), size=min(4, len(landmarks)), replace=False)
        bearings = beta[picked] + rng.normal(0.0, 0.02, len(picked))
        bearings[rng.random(len(picked)) < 0.2] = rng.uniform(-math.pi, math.pi)
        args = (pose, covariance, landmarks, np.zeros(3), bearings, 1e-4, gate_of, (0.0, 30.0), 2 * math.pi)
        decided = association.joint_associations(*args)
        assert decided == _exhaustive_joint(*args)
        checked += sum(outcome == "ambiguous" for outcome, _ in decided) > 0
    assert checked >= 5  # some instants were ambiguous: the cases are not all trivial


def test_two_landmarks_in_one_view_are_never_farther_apart_than_the_pair_reach():
    """pair_reach(angle): random pairs of points within the range, at most ``angle`` apart
    as seen from the origin, inside a field of view."""
    rng = np.random.default_rng(3)
    for _ in range(2000):
        high, fov = rng.uniform(1.0, 20.0), rng.uniform(0.2, 2 * math.pi)
        a, b = rng.uniform(-0.5 * fov, 0.5 * fov, 2)
        r = rng.uniform(0.0, high, 2)
        points = r[:, None] * np.column_stack([np.cos([a, b]), np.sin([a, b])])
        angle = abs(float(wrap_angle(b - a)))
        assert math.dist(*points) <= association.pair_reach(angle, (0.0, high), fov) * (1 + 1e-12)


def _scan(xy, pose, mount, sensor_range, fov, rng, sigma):
    sensor = se2.compose(pose, np.asarray(mount, dtype=float))
    offset = xy - sensor[:2]
    beta = wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - sensor[2])
    distance = np.hypot(*offset.T)
    seen = np.flatnonzero((np.abs(beta) <= 0.5 * fov) & (distance >= sensor_range[0]) & (distance <= sensor_range[1]))
    return seen, beta[seen] + rng.normal(0.0, sigma, len(seen))


def test_the_co_visibility_pruning_never_drops_the_true_triple():
    """Simulated scans on random maps (range, field of view, mount at random): for every
    seed triple of detections, the true landmarks are among covisible_triples, and the
    triangulated pose keeps them within range (the start-up's range pruning)."""
    rng = np.random.default_rng(5)
    kept = 0
    for _ in range(30):
        xy = rng.uniform((0.0, 0.0), (60.0, 40.0), (int(rng.integers(60, 200)), 2))
        sensor_range = (float(rng.uniform(0.0, 0.5)), float(rng.uniform(6.0, 15.0)))
        fov = float(rng.choice([1.117, math.pi, 1.5 * math.pi, 2 * math.pi]))
        mount = (float(rng.uniform(-0.3, 0.3)), 0.0, float(rng.uniform(-0.3, 0.3)))
        pose = np.array([*rng.uniform((10.0, 10.0), (50.0, 30.0)), rng.uniform(-math.pi, math.pi)])
        seen, bearings = _scan(xy, pose, mount, sensor_range, fov, rng, 0.002)
        if len(seen) < 6:
            continue
        offsets = np.tile(np.asarray(mount, dtype=float), (len(seen), 1))
        grid = LandmarkGrid(xy, sensor_range[1])
        tolerance = np.full(len(seen), 0.01)
        for seeds in association._seed_triples(offsets, bearings):
            rays = bearings[seeds] + offsets[seeds, 2]
            truth = seen[seeds]
            chunks = list(association.covisible_triples(grid, rays, tolerance[seeds], 0.0, sensor_range, fov))
            triples = np.concatenate(chunks)
            assert (triples == truth).all(axis=1).sum() == 1
            poses = triangulate(rays, xy[truth])
            assert (np.hypot(*(xy[truth] - poses[:2]).T) <= sensor_range[1] + association.PRUNE_SLACK).all()
            kept += 1
    assert kept >= 30


def test_the_pose_filter_over_a_large_map_updates_as_over_the_landmarks_it_saw():
    """A PoseEKF over 120 landmarks (more than the program's 32 slots: each update loads its
    landmark into one) against one over only the 40 it is updated with, both backends: the
    same poses and covariances after every step, copies keeping their own slots."""
    rng = np.random.default_rng(9)
    xy = rng.uniform(-30.0, 30.0, (120, 2))
    used = rng.choice(120, size=40, replace=False)
    backends = ["python"] + (["c"] if PoseEKF(xy[:3], np.zeros(3), np.eye(3), 0.01).backend == "c" else [])
    for backend in backends:
        options = dict(mount=(0.2, 0.0, 0.1), backend=backend, gate_probability=None)
        big = PoseEKF(xy, [0.5, -0.5, 0.2], np.diag([0.1, 0.1, 0.05]), 0.01, **options)
        small = PoseEKF(xy[used], [0.5, -0.5, 0.2], np.diag([0.1, 0.1, 0.05]), 0.01, **options)
        copied = None
        for step in range(150):
            delta, sigma = rng.normal(0.0, 0.05, 3), np.diag([1e-4, 1e-4, 1e-5])
            big.predict(delta, sigma)
            small.predict(delta, sigma)
            k = int(rng.integers(len(used)))
            pose, _ = small.pose_and_covariance()
            sensor = se2.compose(pose, np.array(options["mount"]))
            z = float(wrap_angle(math.atan2(*(xy[used[k]] - sensor[:2])[::-1]) - sensor[2] + rng.normal(0, 0.01)))
            assert big.update(int(used[k]), z) == small.update(k, z)
            for a, b in zip(big.pose_and_covariance(), small.pose_and_covariance()):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
            if step == 60:
                copied, twin = big.__copy__(), small.__copy__()
        copied = pickle.loads(pickle.dumps(copied))
        for k in range(len(used)):  # the copy's slots are its own (pickled too): it fuses as its twin does
            assert copied.update(int(used[k]), 0.1) == twin.update(k, 0.1)
            for a, b in zip(copied.pose_and_covariance(), twin.pose_and_covariance()):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_the_start_up_without_ids_finds_the_pose_on_a_dense_map_quickly():
    """bench.no_ids_scale's warehouse log on 80 landmarks (its density: 300 over 100 × 60 m;
    270° laser, 12 m), 6 s, no ids, no [initial]: one start, within the first second of the
    log, at the true pose, and tracked to the end."""
    count = 80
    rows, xy, times, poses = no_ids_scale.simulate(count, 6.0)
    localizer = Localizer(xy, None, no_ids_scale.CONFIG.updated({"filter": {"backend": "python"}}))
    run(localizer, rows, None, 0)
    assert localizer.counts["initializations"] == 1 and localizer.counts["lost"] == 0
    assert localizer.first_pose_time < 1.0
    index = {round(float(t), 6): k for k, t in enumerate(times)}
    tracked = [(t, p) for t, p, _, state in localizer.trajectory if state == "tracking"]
    assert tracked[-1][0] == times[-1]
    errors = [math.hypot(*(p[:2] - poses[index[round(t, 6)], :2])) for t, p in tracked]
    assert errors[0] < 0.1 and max(errors) < 0.1
