"""`anglestate plan` (issue 26, plan/): the site file, the geometry, the σ model against the
runtime, the incremental search against whole-layout scores, the exhaustive optimum, the
Dask pipeline and the command's files.

The full warehouse plan (minutes) runs with ANGLESTATE_SCENARIO_RUNS set, like the repo's
other long campaigns (test_pcrlb.py, test_scenarios_n.py)."""

import dataclasses
import json
import math
import os

import numpy as np
import pytest

from anglestate.cli.main import main
from anglestate.logs.events import read_landmarks
from anglestate.plan import geometry, planner, search, site
from anglestate.plan import model as plan_model
from anglestate.plan import validation as plan_validation
from anglestate.runtime import bearings_from_pose, pose_covariance

ROOM = """
[site]
outline = [[0, 0], [12, 0], [12, 8], [0, 8]]
grid = 0.5
headings = 4
[sensor]
mount = [0.2, 0.0, 0.0]
range = [0.5, 30.0]
bearing_sigma = 1e-3
[candidates]
spacing = 2.5
[goal]
reflectors = 4
[validation]
runs = 2
"""
"""A 12 x 8 m room: 18 candidate mounts, 3060 layouts of four (the exhaustive check)."""

HALL = """
[site]
outline = [[0, 0], [20, 0], [20, 12], [8, 12], [8, 8], [0, 8]]
obstacles = [[[4, 3], [12, 3], [12, 4], [4, 4]], [[14, 6], [15, 6], [15, 7], [14, 7]]]
grid = 0.5
headings = 4
[sensor]
mount = [0.25, 0.05, 0.1]
range = [0.5, 25.0]
field_of_view = 4.5
bearing_sigma = 1e-3
[candidates]
spacing = 2.0
fixed = [[0, 4], [20, 6]]
[goal]
reflectors = 6
"""
"""An L-shaped hall (a wall corner that hides), a rack and a pillar, a laser off-centre
looking ahead over 258°, two reflectors already mounted."""


def _site(tmp_path, text, name="site.toml"):
    path = tmp_path / name
    path.write_text(text)
    return site.load_site(path)


# ---- the site file -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "change, expected",
    [
        (("outline = [[0, 0], [12, 0], [12, 8], [0, 8]]", ""), "[site] outline: missing key"),
        (("grid = 0.5", "grid = -1"), "[site] grid: expected a positive number"),
        (("grid = 0.5", "grid = 0.0001"), "[site] grid: a 0.0001 m grid"),
        (("[[0, 0], [12, 0], [12, 8], [0, 8]]", "[[0, 0], [12, 8], [12, 0], [0, 8]]"), "edges 0 and 2 cross"),
        (("[[0, 0], [12, 0], [12, 8], [0, 8]]", "[[0, 0], [12, 0]]"), "[site] outline: expected a polygon"),
        (("headings = 4", "headings = 0"), "[site] headings: expected an integer from 1 to 360"),
        (("headings = 4", "heading = 4"), "[site] heading: unknown key"),
        (("reflectors = 4", "reflectors = 4\nmax_sigma = 0.01"), "[goal] max_sigma: expected either reflectors"),
        (("reflectors = 4", "percentile = 101"), "[goal] percentile: expected a percentile in (0, 100]"),
        (("range = [0.5, 30.0]", "range = [30.0, 0.5]"), "[sensor] range: expected min < max"),
        (("bearing_sigma = 1e-3", "bearing_sigma = 0"), "[sensor] bearing_sigma: expected a positive number"),
        (("mount = [0.2, 0.0, 0.0]", "mount = [0.2, 0.0]"), "[sensor] mount: expected [x, y, yaw]"),
        (
            ("spacing = 2.5", "spacing = 2.5\nfixed = [[20, 20]]"),
            "[candidates] fixed[0]: expected a point on the floor",
        ),
        (("runs = 2", "runs = 2\npath = [[1, 1], [30, 1]]"), "[validation] path: the segment from point 0 to 1 leaves"),
        (("[validation]", "[valdation]"), "valdation: unknown key"),
    ],
)
def test_a_bad_site_file_is_refused_naming_the_key(tmp_path, change, expected):
    old, new = change
    assert old in ROOM
    with pytest.raises(site.SiteError) as error:
        _site(tmp_path, ROOM.replace(old, new, 1))
    message = str(error.value)
    assert expected in message and "\n" not in message and "site.toml" in message, message


def test_the_command_says_what_is_wrong_in_one_line(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(ROOM.replace("reflectors = 4", "reflectors = 40"))
    assert main(["plan", str(path), "--output", str(tmp_path / "out"), "--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert "[goal] reflectors: expected at most the 18 candidate mounts" in error and "\n" not in error, error
    assert main(["plan", str(tmp_path / "missing.toml"), "--output", str(tmp_path / "out")]) == 2
    assert "cannot read the site file" in capsys.readouterr().err


def test_defaults_and_the_embedded_warehouse(tmp_path):
    room = _site(tmp_path, "[site]\noutline = [[0, 0], [4, 0], [4, 3], [0, 3]]\n")
    assert room.sensor == site.Sensor() and room.goal == site.Goal() and room.floor.grid == 0.25
    assert room.sensor.bearing_sigma == 0.01 and room.sensor.range == (0.0, 30.0) and room.heading_free
    warehouse = site.embedded_site("warehouse")
    model = plan_model.build_model(warehouse)
    assert 400 <= model.count <= 430 and warehouse.goal.reflectors == 30
    points, shape, _ = geometry.floor_grid(model.outline, (), warehouse.floor.grid)
    assert shape == (240, 400) and len(points) == 96_000  # the 100 x 60 m hall at 0.25 m
    with pytest.raises(site.SiteError, match="no embedded site 'nowhere'"):
        site.embedded_site("nowhere")


# ---- geometry --------------------------------------------------------------------------


def test_an_obstacle_hides_what_is_behind_it_and_only_that():
    outline = geometry.counter_clockwise([[0, 0], [10, 0], [10, 10], [0, 10]])
    box = geometry.counter_clockwise([[4, 4], [6, 4], [6, 6], [4, 6]])
    starts, ends = geometry.occluders(outline, [box])
    source = np.array([5.0, 1.0])
    targets = np.array([[5.0, 9.0], [4.5, 8.0], [1.0, 9.0], [9.0, 9.0], [5.0, 3.0], [8.0, 5.0]])
    front = geometry.front_facing(source, starts, ends, 20.0)
    blocked = geometry.occluded(source, targets, *front)
    assert blocked.tolist() == [True, True, False, False, False, False]
    # a reflector on the box's face, moved off it for the test, sees its own side only
    p, edge, vertex = geometry.boundary_points(box, 1.0)
    clear = geometry.clearance_points(p, edge, vertex, box, False)
    assert geometry.free(clear, outline, [box]).all()
    on_south_face = clear[(np.abs(p[:, 1] - 4) < 1e-12) & ~vertex][0]
    front = geometry.front_facing(on_south_face, starts, ends, 20.0)
    assert geometry.occluded(on_south_face, np.array([[5.0, 9.0]]), *front).all()
    assert not geometry.occluded(on_south_face, np.array([[5.0, 1.0]]), *front).any()


def test_a_wall_corner_hides_the_other_wing(tmp_path):
    hall = _site(tmp_path, HALL)
    model = plan_model.build_model(hall)
    west = int(np.argmin(np.hypot(*(model.candidates - [0.0, 4.0]).T)))  # the fixed one on the west wall
    assert west == 0 and model.fixed == 2
    poses = plan_model.poses_at(model, [[4.0, 6.0, math.pi], [14.0, 11.0, math.pi], [3.0, 1.5, math.pi]])
    seen = plan_model.sightings(model, poses, west)[0].tolist()
    assert seen == [0, 2]  # the upper wing, behind the corner at (8, 8), does not see it


# ---- the σ model against the runtime ---------------------------------------------------


def _runtime_sigma(model, pose, members):
    """σ by runtime.pose_covariance from the bearings of the members in view."""
    poses = plan_model.poses_at(model, [pose])
    visible = [c for c in members if plan_model.sightings(model, poses, c)[0].size]
    landmarks = model.candidates[visible]
    if len(visible) < 3:
        return math.inf, len(visible)
    bearings = bearings_from_pose(pose, landmarks, mount=tuple(model.mount))
    covariance = pose_covariance(bearings, landmarks, model.bearing_sigma, mount=tuple(model.mount))
    if not np.isfinite(covariance).all():
        return math.inf, len(visible)
    return float(np.sqrt(np.linalg.eigvalsh(covariance[:2, :2])[-1])), len(visible)


def test_sigma_is_the_runtimes_ml_covariance_with_the_mount_range_view_and_walls(tmp_path):
    hall = _site(tmp_path, HALL)
    model = plan_model.build_model(hall)
    rng = np.random.default_rng(5)
    members = np.sort(rng.choice(model.count, 12, replace=False))
    points, _, _ = geometry.floor_grid(model.outline, model.obstacles, 0.5)
    robot = np.concatenate([points[rng.choice(len(points), 40)], rng.uniform(-np.pi, np.pi, (40, 1))], axis=1)
    evaluation = plan_model.evaluate(model, plan_model.poses_at(model, robot), members)
    counts = set()
    for pose, planned, count in zip(robot, evaluation.sigma, evaluation.count):
        expected, visible = _runtime_sigma(model, pose, members)
        counts.add(visible)
        assert count == visible
        if math.isinf(expected):
            assert math.isinf(planned)
        else:
            assert planned == pytest.approx(expected, rel=1e-9)
    assert len(counts) > 3  # the range, the view and the walls really cut


@pytest.mark.parametrize("count", [3, 4])
def test_on_the_circle_through_the_reflectors_sigma_is_infinite_as_the_runtime_refuses(tmp_path, count):
    room = _site(tmp_path, ROOM)
    angles = np.deg2rad([90, 210, 330, 20][:count])
    landmarks = np.array([6.0, 4.0]) + 3.0 * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    model = dataclasses.replace(plan_model.build_model(room), candidates=landmarks, clearance=landmarks, fixed=0)
    model = dataclasses.replace(model, mount=np.zeros(3))
    on = [6.0 + 3.0 * math.cos(np.deg2rad(300)), 4.0 + 3.0 * math.sin(np.deg2rad(300)), 0.3]
    inside = [6.5, 4.5, 0.3]
    evaluation = plan_model.evaluate(model, plan_model.poses_at(model, [on, inside]), range(count))
    assert evaluation.count.tolist() == [count, count]
    assert math.isinf(evaluation.sigma[0]) and math.isinf(_runtime_sigma(model, on, range(count))[0])
    assert evaluation.sigma[1] == pytest.approx(_runtime_sigma(model, inside, range(count))[0], rel=1e-9)


def test_the_heading_does_not_matter_all_round_with_the_laser_at_the_centre(tmp_path):
    centred = _site(tmp_path, ROOM.replace("mount = [0.2, 0.0, 0.0]", "mount = [0.0, 0.0, 0.7]"))
    assert (
        centred.heading_free
        and planner.fine_floor(plan_model.build_model(centred), centred).poses.robot.shape[0] == 384
    )
    for text, free in ((centred, True), (_site(tmp_path, ROOM), False)):
        model = plan_model.build_model(text)
        points, _, _ = geometry.floor_grid(model.outline, model.obstacles, 0.5)
        poses = plan_model.floor_poses(model, points, 8)
        sigma = plan_model.evaluate(model, poses, [0, 4, 9, 13]).sigma.reshape(-1, 8)
        spread = np.max(np.abs(sigma - sigma[:, :1]) / sigma[:, :1])
        assert (spread < 1e-12) if free else (spread > 1e-3), spread


# ---- the search --------------------------------------------------------------------------


def _pairs(tmp_path, text=HALL, percentile=100):
    hall = _site(tmp_path, text)
    model = plan_model.build_model(hall)
    floor = planner.fine_floor(model, hall)
    rows = search.sightings_chunk(model, floor.poses, range(model.count))
    return model, search.build_pairs(model, floor.poses, rows, percentile)


@pytest.mark.parametrize("percentile", [100, 90])
def test_moves_scored_incrementally_equal_the_whole_layouts(tmp_path, percentile):
    model, pairs = _pairs(tmp_path, percentile=percentile)
    rng = np.random.default_rng(2)
    layout = tuple(sorted(set(range(model.fixed)) | set(rng.choice(np.arange(2, model.count), 7, replace=False))))
    members = [m for m in layout if m >= model.fixed]
    others = [c for c in range(model.count) if c not in layout]
    moves = [(members[k % len(members)], others[(5 * k) % len(others)]) for k in range(12)]
    moves += [(-1, others[3]), (members[0], -1)]
    scored = search.score_moves(pairs, layout, moves)
    for (r, c), row in zip(moves, scored):
        after = [m for m in layout if m != r] + ([c] if c >= 0 else [])
        whole = search.state(pairs, after)
        assert row[0] == pytest.approx(whole.objective[0], rel=1e-9) and row[1] == whole.objective[1]
        assert row[2] == pytest.approx(whole.objective[2], rel=1e-9) and int(row[3]) == whole.worst
    assert np.allclose(search.objectives(pairs, [layout])[0], search.state(pairs, layout).objective, rtol=1e-9)


def test_the_sentinel_bound_never_exceeds_a_moves_q_and_the_coverage_change_is_exact(tmp_path):
    model, pairs = _pairs(tmp_path)
    current = search.greedy(pairs, search.local_evaluator(pairs), range(model.fixed), 20)
    layout = current.layout
    assert np.isfinite(current.objective[0])
    members = search.removable(pairs, current)
    additions = np.array([c for c in range(model.count) if c not in layout][::3])
    bound = search.bounds(pairs, current, members, additions, search.sentinels(pairs, current))
    moves = np.stack(np.meshgrid(members, additions, indexing="ij"), axis=-1).reshape(-1, 2)
    scored = search.score_moves(pairs, layout, moves)
    assert (bound.ravel() <= scored[:, 0] * (1 + 1e-12)).all()
    assert (bound.ravel() < np.inf).any()
    members, delta = search.coverage_swaps(pairs, current)
    counted = pairs.pose_counted
    before = np.sum(np.maximum(0, 3 - current.count), where=counted)
    for r in members:
        for c in additions[:6]:
            after = search.state(pairs, [m for m in layout if m != r] + [int(c)])
            assert delta[list(members).index(r), c] == np.sum(np.maximum(0, 3 - after.count), where=counted) - before


# ---- the pipeline on Dask: the exhaustive optimum, the files, the validation -----------


def _assert_the_predictions_hold(validation):
    """The one-scan fixes within 20 % of σ (the planner's score), the filters within 20 % of
    their PCRLB along the path (issue 26), which is a fraction of the one-scan σ."""
    scan = validation["estimators"]["scan"]
    assert scan["predicted_by"] == plan_validation.ONE_SCAN
    assert 0.8 <= scan["major_axis_rmse_over_sigma"] <= 1.2, scan
    for name in plan_validation.FILTERS:
        row = validation["estimators"][name]
        assert row["predicted_by"] == plan_validation.FILTER_BOUND and row["lost"] == 0 and row["stopped"] == [], row
        assert 0.8 <= row["position_rmse_over_predicted"] <= 1.2, row
        assert 0.8 <= row["major_axis_rmse_over_sigma"] <= 1.2, row
        assert row["predicted_sigma_rms_m"] < 0.5 * row["one_scan_sigma_rms_m"], row


def test_the_plan_of_a_small_room_is_the_exhaustive_optimum_and_its_files(tmp_path):
    path = tmp_path / "room.toml"
    path.write_text(ROOM)
    out = tmp_path / "out"
    arguments = ["plan", str(path), "--output", str(out), "--workers", "1", "--restarts", "2", "--no-progress"]
    assert main(arguments) == 0
    report = json.loads((out / "report.json").read_text())
    exhaustive = report["exhaustive"]
    assert exhaustive["layouts"] == math.comb(18, 4) == 3060
    assert exhaustive["planned"][0] <= 1.05 * exhaustive["optimum"][0]
    assert report["sigma"]["worst_m"] == pytest.approx(exhaustive["planned"][0], rel=1e-9)  # search set = fine set
    assert report["sigma"]["share_fewer_than_three"] == 0.0 and report["walls"]["reflectors"] == 4
    ids, xy = read_landmarks(out / "layout.csv")
    assert ids == [1, 2, 3, 4] and [[r["x"], r["y"]] for r in report["layout"]] == xy.tolist()
    assert all(0 < r["seen_from_share"] <= 1 for r in report["layout"])
    _assert_the_predictions_hold(report["validation"])
    assert report["cluster"] == {"scheduler": "LocalCluster", "workers": 1}
    assert (out / "sigma_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_site_with_fixed_reflectors_keeps_them_and_a_sigma_goal_takes_as_few_as_reach_it(tmp_path):
    model, pairs = _pairs(tmp_path)
    evaluate = search.local_evaluator(pairs)
    goal = site.Goal(reflectors=None, max_sigma=0.1)
    current, _ = planner._one_search(pairs, evaluate, goal, model, None)
    assert set(range(model.fixed)) <= set(current.layout) and current.objective[0] <= 0.1
    assert len(current.layout) < model.count
    fewer = [m for m in current.layout if m >= model.fixed]
    assert all(search.state(pairs, [m for m in current.layout if m != r]).objective[0] > 0.1 for r in fewer)


@pytest.mark.skipif(
    not os.environ.get("ANGLESTATE_SCENARIO_RUNS"), reason="the full warehouse plan (minutes): ANGLESTATE_SCENARIO_RUNS"
)
def test_the_warehouse_plan_beats_the_walls_and_its_sigma_holds_in_simulation(tmp_path):
    out = tmp_path / "out"
    assert main(["plan", "warehouse", "--output", str(out), "--no-progress"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["sigma"]["share_fewer_than_three"] == 0.0 and report["sigma"]["share_infinite"] == 0.0
    walls = report["walls"]["sigma"]["worst_m"]
    assert walls == "inf" or report["sigma"]["worst_m"] <= 0.5 * walls
    _assert_the_predictions_hold(report["validation"])
