"""Simulator, scenarios and `anglestate simulate`: exact detection instants, exact
noise-free odometry, the comparison's outputs, and one-line errors for bad files."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from anglestate.experiment import comparison as experiment
from anglestate.experiment import simulator
from anglestate.experiment.scenario import ScenarioError, default_scenario, load_scenario
from anglestate.runtime import se2
from anglestate.runtime.triangulation import bearings_from_pose, wrap_angle

TRAJECTORIES = [
    {"type": "line", "speed": 1.5, "heading": "tangent", "start": (-2.5, -1.0), "end": (2.5, 1.5)},
    {"type": "circle", "speed": 1.0, "heading": "tangent", "center": (0.0, 0.0), "size": 1.5},
    {"type": "figure_eight", "speed": 0.8, "heading": "tangent", "center": (0.0, 0.5), "size": 2.0},
    {"type": "waypoints", "speed": 0.5, "heading": "fixed", "points": ((-2, -1), (2, -1), (1, 2), (-1, 1))},
]


def _scenario(trajectory, **changes):
    return dataclasses.replace(default_scenario(), trajectory=trajectory, **changes)


@pytest.mark.parametrize("trajectory", TRAJECTORIES, ids=lambda t: t["type"])
def test_detection_instant_is_where_the_beam_meets_the_true_bearing(trajectory):
    scenario = _scenario(trajectory)
    run = simulator.simulate_run(scenario, 0, duration=6.0)
    path = simulator.Trajectory(trajectory)
    beam = scenario.sensor_initial_angle + 2 * np.pi * scenario.sensor_rate * run.detection_times
    truth = bearings_from_pose(path.pose(run.detection_times), np.array(scenario.landmarks))
    truth = truth[np.arange(len(run.detection_times)), run.detection_landmarks]
    assert np.abs(wrap_angle(beam - truth)).max() < 1e-9
    np.testing.assert_array_equal(truth, run.true_detection_bearings)
    # detections fall strictly inside their odometry tick, not on tick times
    assert (run.times[run.detection_ticks] < run.detection_times).all()
    assert (run.detection_times <= run.times[run.detection_ticks + 1]).all()
    # about sensor_rate revolutions x 3 landmarks per second
    assert abs(len(run.detection_times) - 3 * scenario.sensor_rate * 6.0) <= 3


@pytest.mark.parametrize("trajectory", TRAJECTORIES, ids=lambda t: t["type"])
def test_noise_free_odometry_integrates_back_to_the_true_trajectory(trajectory):
    scenario = _scenario(trajectory, noise_gain=0.0, noise_floor=0.0, wheel_radius_error=(0.0, 0.0, 0.0))
    run = simulator.simulate_run(scenario, 0, duration=6.0)
    pose, worst = run.true_poses[0], 0.0
    for k, delta in enumerate(run.deltas):
        pose = se2.compose(pose, delta)
        error = pose - run.true_poses[k + 1]
        worst = max(worst, abs(error[0]), abs(error[1]), abs(wrap_angle(error[2])))
    assert worst < 1e-9


def test_a_wrong_wheel_radius_gives_a_systematic_odometry_error():
    scenario = _scenario(TRAJECTORIES[0], noise_gain=0.0, noise_floor=0.0)
    run = simulator.simulate_run(scenario, 0)
    pose = run.true_poses[0]
    for delta in run.deltas:
        pose = se2.compose(pose, delta)
    assert np.hypot(*(pose - run.true_poses[-1])[:2]) > 1e-3


def test_landmarks_out_of_range_are_not_detected():
    scenario = _scenario(TRAJECTORIES[0], sensor_range=4.5)
    run = simulator.simulate_run(scenario, 0)
    poses = simulator.Trajectory(scenario.trajectory).pose(run.detection_times)
    distance = np.linalg.norm(np.array(scenario.landmarks)[run.detection_landmarks] - poses[:, :2], axis=1)
    assert distance.max() <= 4.5
    assert len(run.detection_times) < len(simulator.simulate_run(default_scenario().with_speed(1.5), 0).detection_times)


def test_filters_track_noise_free_runs_with_detections_between_ticks():
    """At 1.5 m/s, snapping detections to ticks would cost millimetres; splitting the tick
    at the detection instant keeps both EKFs on the truth."""
    scenario = _scenario(
        TRAJECTORIES[0],
        noise_gain=0.0,
        noise_floor=1e-16,
        wheel_radius_error=(0.0, 0.0, 0.0),
        sensor_sigma=1e-9,
        initial_sigma=(1e-9, 1e-9, 1e-9),
    )
    run = simulator.simulate_run(scenario, 0)
    run.initial_pose = run.true_poses[0].copy()
    run.detection_bearings = run.true_detection_bearings.copy()
    tracks = experiment.run_methods(scenario, run)
    for method in ("pose_ekf", "angular_ekf"):
        error = tracks[method].poses - run.true_poses
        assert np.abs(error[:, :2]).max() < 1e-6, method


def test_naive_triangulation_is_inconsistent_while_moving_and_the_filters_are_not():
    slow = experiment.run_experiment(default_scenario().with_speed(0.25), 3).metrics()
    fast = experiment.run_experiment(default_scenario().with_speed(1.5), 3).metrics()
    assert fast["naive"]["position_rmse_m"] > 3 * slow["naive"]["position_rmse_m"]
    assert fast["naive"]["nees_mean"] > 100
    for method in ("pose_ekf", "angular_ekf"):
        assert fast[method]["position_rmse_m"] < fast["naive"]["position_rmse_m"] / 20
        assert fast[method]["position_rmse_m"] < fast["dead_reckoning"]["position_rmse_m"] / 10
        # Not a consistency test (tests/test_filters.py is): the scenario's filters assume 10x the
        # encoder noise, so they are conservative by design, NEES below the 3 of a consistent
        # filter (measured 1.85 here, 1.52 over 20 runs); an overconfident filter exceeds 3.
        assert 0.5 < fast[method]["nees_mean"] < 3.0


def _write_scenario(tmp_path, replace=None, append=""):
    text = simulator.__file__.replace("simulator.py", "scenarios/default.toml")
    text = open(text).read()
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "scenario.toml"
    path.write_text(text + append)
    return path


def test_simulate_cli_writes_the_summary_and_figures(tmp_path):
    scenario = _write_scenario(tmp_path, {"speed = 0.5": "speed = 1.5"})
    out = tmp_path / "out"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "anglestate.cli",
            "simulate",
            str(scenario),
            "--runs",
            "2",
            "--output",
            str(out),
            "--speeds",
            "1.0,1.5",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "paper-room" and summary["runs"] == 2
    assert set(summary["methods"]) == {"naive", "pose_ekf", "angular_ekf", "dead_reckoning"}
    for metrics in summary["methods"].values():
        assert {"position_rmse_m", "position_max_m", "heading_rmse_rad", "nees_mean"} <= set(metrics)
    assert [s["speed_mps"] for s in summary["speed_sweep"]] == [1.0, 1.5]
    for name in ("trajectories.png", "position_error.png", "nees.png", "speed_sweep.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert "angular_ekf" in result.stdout and "pos RMSE (mm)" in result.stdout


def test_simulate_refuses_an_unwritable_output_before_any_work(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "anglestate.cli",
            "simulate",
            "--runs",
            "50",
            "--output",
            str(blocker / "out"),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode != 0
    assert f"cannot write to the output folder {blocker / 'out'}" in result.stderr
    assert "[" not in result.stderr  # no progress: it stopped before running anything


@pytest.mark.parametrize(
    "replace, append, message",
    [
        ({"rate = 8.0": "rate = -8.0"}, "", r"scenario.toml: \[sensor\] rate: expected a positive number, got -8.0"),
        (
            {'type = "line"': 'type = "spiral"'},
            "",
            r"\[trajectory\] type: expected one of line, circle, figure_eight, waypoints",
        ),
        ({"wheel_radius = 0.05": 'wheel_radius = "big"'}, "", r"\[robot\] wheel_radius: expected a number, got 'big'"),
        ({"sigma = 1e-4": "sigmaa = 1e-4"}, "", r"\[sensor\] sigma: missing key"),
        ({}, "\n[extra]\nx = 1\n", r"scenario.toml: extra: unknown key"),
        ({"range = 30.0": "range = 30.0\nranges = 2"}, "", r"\[sensor\] ranges: unknown key"),
        ({"seed = 1": "seed = 1.5"}, "", r"seed: expected an integer, got 1.5"),
        (
            {"positions = [[0.0, 4.0], [-3.5, -2.0], [3.5, -2.0]]": "positions = [[0.0, 4.0], [-3.5, -2.0]]"},
            "",
            r"\[landmarks\] positions: expected at least three points",
        ),
        (
            {"gate_probability = 0.999": "gate_probability = 1.5"},
            "",
            r"gate_probability: expected a probability in \(0, 1\)",
        ),
        ({"end = [2.5, 1.5]": "end = [-2.5, -1.0]"}, "", r"\[trajectory\] end: expected a point other than start"),
        ({"name = ": "name = ["}, "", r"scenario.toml: not valid TOML"),
    ],
)
def test_malformed_scenarios_give_one_line_naming_file_key_and_expectation(tmp_path, replace, append, message):
    path = _write_scenario(tmp_path, replace, append)
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(path)
    assert "\n" not in str(info.value)
    assert str(path) in str(info.value)


def test_cli_reports_a_bad_scenario_in_one_line(tmp_path):
    path = _write_scenario(tmp_path, {"rate = 100.0": "rate = 0"})
    result = subprocess.run(
        [sys.executable, "-m", "anglestate.cli", "simulate", str(path), "--output", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "[odometry] rate: expected a positive number, got 0" in result.stderr


def test_missing_scenario_file_is_a_clear_error(tmp_path):
    with pytest.raises(ScenarioError, match=r"missing.toml: cannot read the scenario"):
        load_scenario(tmp_path / "missing.toml")
