"""The simulator over n landmarks (issue 12): the sensor's mount, field of view, range
limits and occlusion checked geometrically on hand-built cases, the camera's frames, the
embedded warehouse and camera scenarios, the new scenario keys' errors, the default
scenario's numbers unchanged, and the filters' consistency on the new scenarios.

The consistency test runs ANGLESTATE_SCENARIO_RUNS seeded Monte Carlo runs of each new
scenario (default 12, about a minute in all on two cores; the long campaign sets 100, as
ANGLESTATE_LONG_RUN_STEPS lengthens tests/test_long_run.py).
"""

import dataclasses
import math
import os

import numpy as np
import pytest

from anglestate.experiment import comparison, simulator
from anglestate.experiment.scenario import (
    EMBEDDED,
    ScenarioError,
    default_scenario,
    embedded_scenario,
    load_scenario,
)
from anglestate.runtime.consistency import fraction_inside, nees_bounds
from anglestate.runtime.mount import sensor_pose
from anglestate.runtime.triangulation import bearings_from_pose, wrap_angle

SCENARIO_RUNS = int(os.environ.get("ANGLESTATE_SCENARIO_RUNS", "12"))
SCENARIOS = simulator.__file__.replace("simulator.py", "scenarios")


def _sensor_case(**changes):
    """The default scenario's sensor settings with ``changes`` (no range limit, all round,
    no occlusion unless asked)."""
    base = dict(sensor_range=1e9, range_min=0.0, field_of_view=2 * math.pi, reflector_radius=0.0)
    return dataclasses.replace(default_scenario(), **{**base, **changes})


def _visible(scenario, pose, landmarks):
    return simulator.visible(np.array([pose], dtype=float), np.array(landmarks, dtype=float), scenario)[0]


# --- field of view, range, occlusion: the rule on hand-built poses ---------------------


def test_field_of_view_is_a_sector_centred_on_the_sensor_x_axis():
    fov = math.radians(64)
    scenario = _sensor_case(field_of_view=fov)
    pose = (1.0, -2.0, 0.7)
    angles = np.array([0.0, fov / 2 - 1e-6, -(fov / 2 - 1e-6), fov / 2 + 1e-6, -(fov / 2 + 1e-6), math.pi, 2.0])
    landmarks = [(pose[0] + 3 * math.cos(pose[2] + a), pose[1] + 3 * math.sin(pose[2] + a)) for a in angles]
    seen = _visible(scenario, pose, landmarks)
    assert seen.tolist() == [True, True, True, False, False, False, False]
    # all round: everything
    assert _visible(_sensor_case(), pose, landmarks).all()


def test_range_limits_keep_min_le_distance_le_max():
    scenario = _sensor_case(range_min=1.0, sensor_range=5.0)
    pose = (0.5, 0.5, -1.0)
    distances = [0.5, 1.0 - 1e-9, 1.0 + 1e-9, 3.0, 5.0 - 1e-9, 5.0 + 1e-9, 9.0]
    angles = np.linspace(0.1, 5.9, len(distances))  # spread so that none hides another
    landmarks = [(pose[0] + d * math.cos(a), pose[1] + d * math.sin(a)) for d, a in zip(distances, angles)]
    assert _visible(scenario, pose, landmarks).tolist() == [False, False, True, True, True, False, False]


@pytest.mark.parametrize("radius", [0.04, 0.3])
def test_a_nearer_reflector_hides_the_line_of_sight_it_crosses(radius):
    scenario = _sensor_case(reflector_radius=radius)
    pose = (0.0, 0.0, 0.3)  # the heading does not matter all round
    near = 2.0
    # landmark 0 at 2 m on the x axis; landmark 1 at 5 m, at angle alpha from it:
    # hidden exactly when near * sin(alpha) < radius
    limit = math.asin(radius / near)
    for alpha, hidden in [(0.0, True), (limit * 0.999, True), (limit * 1.001, False), (-limit * 0.999, True)]:
        landmarks = [(near, 0.0), (5.0 * math.cos(alpha), 5.0 * math.sin(alpha))]
        seen = _visible(scenario, pose, landmarks + [(-3.0, 1.0)])
        assert seen.tolist() == [True, not hidden, True], (alpha, hidden)
    # the farther one never hides the nearer; one behind the sensor hides nothing
    seen = _visible(scenario, pose, [(5.0, 0.0), (2.0, 0.0), (-1.0, 0.0)])
    assert seen.tolist() == [False, True, True]
    # a reflector whose disc holds the sensor (a pillar it touches) is not taken to hide anything
    seen = _visible(scenario, pose, [(radius * 0.9, 0.0), (4.0, 0.0), (-3.0, 1.0)])
    assert seen.tolist() == [True, True, True]
    # no occlusion with reflector_radius = 0
    assert _visible(_sensor_case(), pose, [(2.0, 0.0), (5.0, 0.0), (-3.0, 1.0)]).all()


# --- the rules in simulated runs --------------------------------------------------------


def _line_case(**changes):
    trajectory = {"type": "line", "speed": 1.0, "heading": "tangent", "start": (-2.5, -1.0), "end": (2.5, 1.5)}
    return _sensor_case(trajectory=trajectory, **changes)


def _crossings(scenario):
    """(landmark, true bearing, distance) of a run's detections, from the true sensor pose."""
    run = simulator.simulate_run(scenario, 0)
    path = simulator.Trajectory(scenario.trajectory)
    sensor = sensor_pose(
        path.pose(run.detection_times), np.broadcast_to(scenario.mount, (len(run.detection_times), 3))
    )[0]
    points = np.array(scenario.landmarks)[run.detection_landmarks]
    distance = np.hypot(*(points - sensor[:, :2]).T)
    return run, sensor, distance


def test_runs_keep_exactly_the_crossings_the_field_of_view_and_range_allow():
    everything = _line_case()
    limited = _line_case(field_of_view=math.radians(200), range_min=2.0, sensor_range=5.5)
    all_run, _, all_distance = _crossings(everything)
    run, _, distance = _crossings(limited)
    keep = (
        (np.abs(all_run.true_detection_bearings) <= math.radians(100)) & (all_distance >= 2.0) & (all_distance <= 5.5)
    )
    assert 0 < keep.sum() < len(keep) * 0.8  # the limits do remove detections, not all of them
    np.testing.assert_array_equal(run.detection_times, all_run.detection_times[keep])
    np.testing.assert_array_equal(run.detection_landmarks, all_run.detection_landmarks[keep])
    assert np.abs(run.true_detection_bearings).max() <= math.radians(100)
    assert distance.min() >= 2.0 and distance.max() <= 5.5


def test_a_run_loses_a_reflector_while_a_nearer_one_crosses_its_line_of_sight():
    # the robot drives along y = 0.2 past landmark 3 at (0, 1), which passes in front of
    # landmark 0 at (0, 4) around x = 0
    landmarks = ((0.0, 4.0), (-3.5, -2.0), (3.5, -2.0), (0.0, 1.0))
    trajectory = {"type": "line", "speed": 0.5, "heading": "tangent", "start": (-1.0, 0.2), "end": (1.0, 0.2)}
    base = _sensor_case(landmarks=landmarks, trajectory=trajectory)
    radius = 0.1
    run, sensor, _ = _crossings(base)
    hidden_run = simulator.simulate_run(dataclasses.replace(base, reflector_radius=radius), 0)
    # independently: the segment from the sensor to landmark i passes within radius of
    # landmark 3, which is nearer
    points = np.array(landmarks)[run.detection_landmarks]
    direction = points - sensor[:, :2]
    along = np.clip(((np.array(landmarks[3]) - sensor[:, :2]) * direction).sum(1) / (direction**2).sum(1), 0, 1)
    gap = np.hypot(*(sensor[:, :2] + along[:, None] * direction - np.array(landmarks[3])).T)
    hidden = (run.detection_landmarks != 3) & (gap < radius)
    assert 2 <= hidden.sum() and set(run.detection_landmarks[hidden]) == {0}
    np.testing.assert_array_equal(hidden_run.detection_times, run.detection_times[~hidden])
    np.testing.assert_array_equal(hidden_run.detection_landmarks, run.detection_landmarks[~hidden])


@pytest.mark.parametrize("mount", [(0.25, 0.0, 0.0), (0.2, -0.1, 0.6), (-0.15, 0.3, -2.5)])
def test_mounted_laser_detects_in_the_sensor_frame_from_the_sensor_position(mount):
    scenario = _line_case(mount=mount)
    run, sensor, _ = _crossings(scenario)
    assert len(run.detection_times) > 20
    expected = bearings_from_pose(sensor, np.array(scenario.landmarks))
    expected = expected[np.arange(len(run.detection_times)), run.detection_landmarks]
    assert np.abs(wrap_angle(run.true_detection_bearings - expected)).max() <= 1e-12
    # the same through the runtime's own mount argument, from the robot's pose
    robot_pose = simulator.Trajectory(scenario.trajectory).pose(run.detection_times)
    mounted = bearings_from_pose(robot_pose, np.array(scenario.landmarks), mount=mount)
    mounted = mounted[np.arange(len(run.detection_times)), run.detection_landmarks]
    assert np.abs(wrap_angle(run.true_detection_bearings - mounted)).max() <= 1e-12
    # the beam turns in the sensor frame: at t* its angle is the bearing from the sensor
    beam = scenario.sensor_initial_angle + 2 * np.pi * scenario.sensor_rate * run.detection_times
    assert np.abs(wrap_angle(beam - expected)).max() < 1e-9
    # and these are not the bearings from the robot's centre
    robot = bearings_from_pose(simulator.Trajectory(scenario.trajectory).pose(run.detection_times), scenario.landmarks)
    robot = robot[np.arange(len(run.detection_times)), run.detection_landmarks]
    assert np.abs(wrap_angle(run.true_detection_bearings - robot)).max() > 1e-3


def test_camera_frames_give_every_visible_landmark_at_the_frame_time():
    scenario = embedded_scenario("camera")
    run = simulator.simulate_run(scenario, 0, duration=20.0)
    frames = np.arange(1, int(20.0 * scenario.sensor_rate) + 1) / scenario.sensor_rate
    path = simulator.Trajectory(scenario.trajectory)
    sensor = sensor_pose(path.pose(frames), np.broadcast_to(scenario.mount, (len(frames), 3)))[0]
    seen = simulator.visible(sensor, np.array(scenario.landmarks), scenario)
    frame_of, landmark_of = np.nonzero(seen)
    np.testing.assert_allclose(run.detection_times, frames[frame_of], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(run.detection_landmarks, landmark_of)
    expected = bearings_from_pose(sensor, np.array(scenario.landmarks))[frame_of, landmark_of]
    assert np.abs(wrap_angle(run.true_detection_bearings - expected)).max() <= 1e-12
    assert np.abs(run.true_detection_bearings).max() <= scenario.field_of_view / 2
    assert 1 <= seen.sum(axis=1).max() < len(scenario.landmarks)


def test_rounded_waypoints_are_continuous_at_the_requested_speed():
    spec = {
        "type": "waypoints",
        "speed": 0.8,
        "heading": "tangent",
        "points": ((0, 0), (4, 0), (4, 3), (1, 3), (3, 5)),
        "corner_radius": 0.5,
    }
    path = simulator.Trajectory(spec)
    t = np.linspace(0.0, path.duration, 100001)
    pose = path.pose(t)
    step = np.hypot(*np.diff(pose[:, :2], axis=0).T)
    np.testing.assert_allclose(step, 0.8 * (t[1] - t[0]), rtol=1e-8)  # chords of the arcs: 2e-9 short
    turn = np.abs(wrap_angle(np.diff(pose[:, 2])))
    assert turn.max() <= 0.8 * (t[1] - t[0]) / 0.5 * (1 + 1e-6)  # curvature at most 1 / corner_radius
    np.testing.assert_allclose(pose[-1, :2], (3, 5), atol=1e-12)
    sharp = simulator.Trajectory(dict(spec, corner_radius=0.0))
    assert path.duration < sharp.duration


# --- the embedded scenarios ---------------------------------------------------------------


def test_every_embedded_scenario_loads_from_its_file_too():
    for name in EMBEDDED:
        assert embedded_scenario(name) == dataclasses.replace(
            load_scenario(f"{SCENARIOS}/{name}.toml"), source=f"{name}.toml"
        )
    with pytest.raises(ScenarioError, match="no embedded scenario 'nope': expected one of default"):
        embedded_scenario("nope")


def _stretches(mask, times):
    """Durations (s) of the runs of True in mask."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return times[np.minimum(edges[1::2], len(times) - 1)] - times[edges[::2]]


def test_warehouse_visible_set_changes_and_thins_out_to_two():
    scenario = embedded_scenario("warehouse")
    assert len(scenario.landmarks) >= 10 and scenario.drive == "differential"
    path = simulator.Trajectory(scenario.trajectory)
    times = np.arange(int(path.duration * scenario.odometry_rate) + 1) / scenario.odometry_rate
    sets = comparison.visible_sets(scenario, times)
    changes = (sets[1:] != sets[:-1]).any(axis=1).sum()
    assert changes >= 10
    few = sets.sum(axis=1) <= 2
    stretches = _stretches(few, times)
    assert (stretches >= 0.5).sum() >= 4 and stretches.max() >= 3.0  # 4 s in the middle aisle
    # occlusion by the pillars is one of the causes
    clear = comparison.visible_sets(dataclasses.replace(scenario, reflector_radius=0.0), times)
    assert (clear & ~sets).any()
    counts = comparison.scenario_counts(scenario, times, [0])
    assert counts["visible_set_changes"] == changes and counts["fewest_visible"] <= 2


def test_camera_scenario_is_the_brief():
    scenario = embedded_scenario("camera")
    assert scenario.sensor_type == "camera" and len(scenario.landmarks) == 15
    assert scenario.field_of_view == pytest.approx(math.radians(64))
    assert scenario.mount == (0.2, 0.0, 0.0) and scenario.sensor_sigma == 5e-3
    assert 5 <= scenario.sensor_rate <= 10


# --- the default scenario is unchanged ---------------------------------------------------

DEFAULT_METRICS = {
    "naive": (0.03812139737626512, 0.07675870576298177, 0.003235762157031031, 13489.772131260672),
    "pose_ekf": (0.0006314763583121913, 0.002908301027385505, 0.00024164135170656013, 0.92053128682322),
    "angular_ekf": (0.0006315553772840211, 0.002911605228479499, 0.00024163924159256118, 0.9213547339718132),
    "dead_reckoning": (0.053223385554240034, 0.146551176870282),
}
"""summary.json of `anglestate simulate` with the default scenario before issue 12 (20 runs)."""

FILTER_ORDER_TOLERANCE = 1e-12
"""Relative: the filters' numbers since issue 23 (measured ≤ 3.6e-13; the table's printed
digits unchanged). The one-source filter steps (derive/programs/, derive/ekf_steps.py) evaluate
the same equations in another order than the hand-written filters of 6395f2f: the Joseph form
as A = I − K hᵀ, M = A P, M Aᵀ + R K Kᵀ with its upper triangle mirrored (before: averaged
with its transpose; for a basis bearing, rank-one steps), so a step's last bits differ. The
naive triangulation and dead reckoning do not use them and stay exact."""


def test_default_scenario_numbers_are_unchanged():
    metrics = comparison.run_experiment(default_scenario(), 20, jobs=2).metrics()
    keys = ("position_rmse_m", "position_max_m", "heading_rmse_rad", "nees_mean")
    for method, expected in DEFAULT_METRICS.items():
        got = tuple(metrics[method][k] for k in keys[: len(expected)])
        if method in ("naive", "dead_reckoning"):
            assert got == expected, method
        else:
            assert got == pytest.approx(expected, rel=FILTER_ORDER_TOLERANCE, abs=0.0), method
        assert metrics[method]["lost_runs"] == 0


# --- bad keys -------------------------------------------------------------------------------


def _write(tmp_path, name, replace):
    text = open(f"{SCENARIOS}/{name}.toml").read()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "name, replace, message",
    [
        ("default", {"range = 30.0": "range = [5.0, 2.0]"}, r"\[sensor\] range: expected min < max"),
        ("default", {"range = 30.0": "range = [-1.0, 2.0]"}, r"\[sensor\] range\[0\]: expected a non-negative"),
        ("default", {"range = 30.0": "range = [1.0, 2.0, 3.0]"}, r"\[sensor\] range: expected a number .* or \[min"),
        ("default", {"range = 30.0": 'range = "far"'}, r"\[sensor\] range: expected a number \(m, the maximum\)"),
        ("default", {"range = 30.0": "range = 0.0"}, r"\[sensor\] range: expected a positive number"),
        ("warehouse", {"mount = [0.25, 0.0, 0.0]": "mount = [0.25, 0.0]"}, r"\[sensor\] mount: expected a list of 3"),
        (
            "warehouse",
            {"mount = [0.25, 0.0, 0.0]": "mount = [0.25, 0.0, 4.0]"},
            r"\[sensor\] mount\[2\]: expected a yaw",
        ),
        (
            "warehouse",
            {"mount = [0.25, 0.0, 0.0]": 'mount = [0.25, "a", 0.0]'},
            r"\[sensor\] mount\[1\]: expected a number",
        ),
        (
            "camera",
            {"field_of_view = 1.117010721276371": "field_of_view = 0.0"},
            r"\[sensor\] field_of_view: expected an angle in \(0, 2 pi\]",
        ),
        (
            "camera",
            {"field_of_view = 1.117010721276371": "field_of_view = 7.0"},
            r"\[sensor\] field_of_view: expected an angle",
        ),
        (
            "camera",
            {"reflector_radius = 0.05": "reflector_radius = -0.05"},
            r"\[sensor\] reflector_radius: expected a non-negative",
        ),
        (
            "camera",
            {'type = "camera"': 'type = "sonar"'},
            r"\[sensor\] type: expected one of laser, camera, got 'sonar'",
        ),
        (
            "camera",
            {"rate = 5.0 ": "rate = 5.0\ninitial_angle = 0.1 "},
            r'\[sensor\] initial_angle: expected no initial_angle for type = "camera"',
        ),
        ("camera", {"reflector_radius = 0.05": "reflector_radius = 0.05\nfov = 1.0"}, r"\[sensor\] fov: unknown key"),
        (
            "warehouse",
            {"corner_radius = 1.0": "corner_radius = 3.0"},
            r"\[trajectory\] corner_radius: expected arcs that fit",
        ),
        (
            "warehouse",
            {"corner_radius = 1.0": "corner_radius = -1.0"},
            r"\[trajectory\] corner_radius: expected a non-negative",
        ),
        (
            "warehouse",
            {"[18.0, 10.0]]": "[18.0, 10.0], [2.0, 10.0]]"},
            r"corner_radius: expected no reversal at points\[5\]",
        ),
        ("warehouse", {"[0.0, 9.0],": "[0.0, 3.0],"}, r"\[landmarks\] positions\[1\]: expected distinct landmarks"),
        ("default", {"[3.5, -2.0]]": "[3.5, -2.0], [1.0]]"}, r"\[landmarks\] positions\[3\]: expected a point"),
    ],
)
def test_bad_sensor_and_trajectory_keys_raise_naming_the_key(tmp_path, name, replace, message):
    path = _write(tmp_path, name, replace)
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_the_new_keys_default_to_the_old_behaviour():
    scenario = default_scenario()
    assert scenario.sensor_type == "laser" and scenario.mount == (0.0, 0.0, 0.0)
    assert scenario.field_of_view == 2 * math.pi and scenario.range_min == 0.0
    assert scenario.sensor_range == 30.0 and scenario.reflector_radius == 0.04
    assert scenario.trajectory.get("corner_radius", 0.0) == 0.0


# --- consistency on the new scenarios ----------------------------------------------------


@pytest.mark.parametrize("name", ["warehouse", "camera"])
def test_filters_are_consistent_on_the_new_scenarios(name):
    """Averaged over SCENARIO_RUNS seeded runs, each filter's pose NEES lies inside the 95 %
    band of a consistent filter at >= 90 % of the scored ticks, and no filter raises or
    loses a run (a SingularGeometryError would leave the rest of its run NaN, outside)."""
    result = comparison.run_experiment(embedded_scenario(name), SCENARIO_RUNS, jobs=2)
    bounds = nees_bounds(SCENARIO_RUNS, 3)
    for method in ("pose_ekf", "angular_ekf"):
        nees = result.nees[method][:, result.warmup :]
        assert np.isfinite(nees).all(), method
        inside = fraction_inside(nees.mean(axis=0), bounds)
        print(f"\n{name} {method}: averaged NEES inside {bounds} at {inside:.3f} of the ticks ({SCENARIO_RUNS} runs)")
        assert inside >= 0.90, (method, inside)
