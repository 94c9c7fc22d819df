"""The simulated check of a plan: the simulator (experiment.simulator) drives the robot
along [validation] path among the planned reflectors, and the position errors along it
are set beside the σ the planner predicts there.

The scenario is the embedded warehouse scenario's robot and odometry (a differential drive,
encoders at 50 Hz, experiment/scenarios/warehouse.toml) with the site's sensor: its mount,
range, field of view and bearing_sigma, at 8 Hz, and the reflectors of the layout
(reflector_radius 0: the planner does not model reflectors hiding each other). The
simulator knows no walls or racks, so a detection whose line of sight crosses one of the
site's obstacles or walls is dropped afterwards (plan.geometry.occluded, the planner's own
rule). The path is the waypoints of [validation] path (default: the first of [site] paths,
else the longest straight run along a row of the floor grid), corners rounded with
CORNER_RADIUS (less where a segment is short).

Two drives per run, the same path and seed, and two predictions, each set beside the
estimators it describes:

* ``scan``: the sensor as a camera (experiment.simulator, type "camera"): each frame has the
  bearing of every reflector in view at one instant, each fixed on its own by
  runtime.triangulate (the n-bearing ML pose with the mount). Predicted by the planner's
  score: the one-scan ML covariance σb² N⁻¹ at the true pose (plan.model.evaluate with the
  layout), σ its largest position axis.
* ``angular_ekf``, ``pose_ekf``: the laser turning at 8 Hz and the filters of `anglestate
  simulate` (experiment.comparison.run_methods) fusing its bearings with the odometry.
  Predicted by the posterior Cramér–Rao bound of the same drive (experiment.pcrlb.
  scenario_bound: the covariance recursion along the truth with the simulator's own encoder
  noise, the laser's detection instants and their bearing Jacobians, the occluded ones
  dropped as for the filters, from the filters' prior). The one-scan σ at the same instants
  is reported beside it: the filters average many scans, so they are a fraction of it.

Per prediction, at every scored instant: σ (the largest axis of the predicted position
covariance) and its RMS radius (sqrt of the block's trace). Measured: the position RMSE over
the runs and the scored instants (the filters after one revolution), and the RMS of the
error along the predicted covariance's largest axis, whose expectation is σ² for an
estimator at its prediction. A filter that refuses a step stops there (its message in
``stopped``); the rest of that run counts as ``lost``.
"""

import dataclasses

import numpy as np

from ..experiment import comparison, pcrlb
from ..experiment.scenario import embedded_scenario
from ..experiment.simulator import Trajectory, corner_cuts, sensor_poses, simulate_run
from ..runtime.triangulation import triangulate, wrap_angle
from . import geometry
from . import model as plan_model

LASER_RATE = 8.0  # Hz
CORNER_RADIUS = 1.0  # m
FILTERS = ("angular_ekf", "pose_ekf")
ONE_SCAN = "one-scan ML covariance (plan.model, the planner's score)"
FILTER_BOUND = "posterior Cramér–Rao bound of the filter along the drive (experiment.pcrlb.scenario_bound)"
SCORED = 2000
"""Scored instants per estimator at most (evenly spaced along the path)."""


def default_path(site, model):
    """[validation] path, else the first of [site] paths, else the longest straight run of
    consecutive floor points along a row of the grid, a grid step in from its ends."""
    if site.validation.path is not None:
        return np.array(site.validation.path, dtype=float)
    if site.floor.paths:
        return np.array(site.floor.paths[0], dtype=float)
    points, shape, cells = geometry.floor_grid(model.outline, model.obstacles, site.floor.grid)
    rows, columns = np.unravel_index(cells, shape)
    best, ends = -1, None
    for row in np.unique(rows):
        mine = np.flatnonzero(rows == row)
        breaks = np.flatnonzero(np.diff(columns[mine]) != 1)
        for a, b in zip(np.concatenate([[0], breaks + 1]), np.concatenate([breaks, [mine.size - 1]])):
            if b - a > best:
                best, ends = b - a, (mine[a], mine[b])
    start, stop = points[ends[0]], points[ends[1]]
    step = (stop - start) / max(1.0, np.hypot(*(stop - start))) * site.floor.grid
    return np.array([start + step, stop - step])


def _corner_radius(points):
    radius = CORNER_RADIUS
    while radius > 1e-3:
        try:
            corner_cuts(points, radius)
            return radius
        except ValueError:
            radius /= 2
    return 0.0


def scenario(site, model, layout, path, speed, seed=0):
    """The experiment Scenario of the validation (module doc)."""
    base = embedded_scenario("warehouse")
    sensor = site.sensor
    trajectory = {
        "type": "waypoints",
        "speed": float(speed),
        "heading": "tangent",
        "points": tuple(map(tuple, path)),
        "corner_radius": _corner_radius(path),
    }
    return dataclasses.replace(
        base,
        name=f"{site.name} validation",
        seed=seed,
        duration=None,
        landmarks=tuple(map(tuple, model.candidates[list(layout)])),
        sensor_rate=LASER_RATE,
        sensor_sigma=sensor.bearing_sigma,
        sensor_range=sensor.range[1],
        range_min=sensor.range[0],
        mount=tuple(sensor.mount),
        field_of_view=sensor.field_of_view,
        reflector_radius=0.0,
        trajectory=trajectory,
        source=f"{site.source} [validation]",
    )


def without_occluded(run, scene, model, layout):
    """The run with the detections whose line of sight crosses an obstacle or a wall dropped."""
    trajectory = Trajectory(scene.trajectory)
    sensors = sensor_poses(trajectory, run.detection_times, scene.mount)[:, :2]
    keep = np.ones(len(run.detection_times), dtype=bool)
    for k, c in enumerate(layout):
        mine = np.flatnonzero(run.detection_landmarks == k)
        clear = model.clearance[c]
        starts, ends = geometry.front_facing(clear, model.occluder_starts, model.occluder_ends, model.range_max)
        keep[mine] = ~geometry.occluded(clear, sensors[mine], starts, ends)
    fields = {
        name: getattr(run, name)[keep]
        for name in ("detection_times", "detection_ticks", "detection_landmarks", "detection_bearings")
    }
    return dataclasses.replace(run, **fields, true_detection_bearings=run.true_detection_bearings[keep])


def _scan_errors(scene, run, index):
    """(errors (frames, 3), true poses (frames, 3)) of the camera frames, each fixed on its
    own (runtime.triangulate; NaN where fewer than three reflectors are in view)."""
    times, frame = np.unique(run.detection_times, return_inverse=True)
    bearings = np.full((times.size, len(scene.landmarks)), np.nan)
    bearings[frame, run.detection_landmarks] = run.detection_bearings
    fixes = triangulate(bearings, np.array(scene.landmarks), sigma=scene.sensor_sigma, mount=scene.mount)
    truth = Trajectory(scene.trajectory).pose(times)
    error = fixes - truth
    error[:, 2] = wrap_angle(error[:, 2])
    return error, truth


def warmup(laser):
    """The filters' first scored tick: one laser revolution, as experiment.comparison."""
    return int(np.ceil(laser.odometry_rate / laser.sensor_rate)) + 1


def one_run(site, model, layout, path, speed, seed, index, bound=False):
    """{estimator: (errors (n, 3), true poses (n, 3))} of run ``index``: the scan fixes at
    the camera frames, the filters at the laser run's ticks after one revolution;
    ``stopped``: {filter: why} of those that refused a step; with ``bound``, ``bound``: the
    filters' PCRLB covariances (n, 3, 3) at their ticks (the same for every run: the truth
    and the detection instants do not depend on the seed)."""
    out = {}
    laser = scenario(site, model, layout, path, speed, seed)
    camera = dataclasses.replace(laser, sensor_type="camera")
    run = without_occluded(simulate_run(camera, index), camera, model, layout)
    out["scan"] = _scan_errors(camera, run, index)
    run = without_occluded(simulate_run(laser, index), laser, model, layout)
    tracks = comparison.run_methods(laser, run, peers=False)
    first = warmup(laser)
    for method in FILTERS:
        error = tracks[method].poses[first:] - run.true_poses[first:]
        error[:, 2] = wrap_angle(error[:, 2])
        out[method] = (error, run.true_poses[first:])
    out["stopped"] = {method: tracks[method].stopped for method in FILTERS if tracks[method].stopped}
    if bound:
        out["bound"] = pcrlb.scenario_bound(laser, run)[first:]
    return out


def prediction(model, layout, robot):
    """The one-scan prediction at robot poses (n, 3): (σ, RMS radius sqrt(σb² tr S⁻¹), major
    axis (n, 2))."""
    poses = plan_model.poses_at(model, robot)
    evaluation = plan_model.evaluate(model, poses, layout, covariance=True)
    return evaluation.sigma, evaluation.radius, evaluation.axis


def bound_prediction(covariances):
    """The filters' prediction from pose covariances (n, 3, 3): (σ = sqrt(λmax), RMS radius
    sqrt(tr), major axis (n, 2)) of their position blocks."""
    values, vectors = np.linalg.eigh(covariances[:, :2, :2])
    return np.sqrt(values[:, -1]), np.sqrt(values.sum(axis=1)), vectors[:, :, -1]


def _row(predicted, error):
    """One estimator's numbers: ``predicted`` (σ, radius, axis) at the scored instants,
    ``error`` (runs, n, 2) there."""
    sigma, radius, axis = predicted
    finite = np.isfinite(sigma)
    along = np.einsum("rti,ti->rt", error, np.where(finite[:, None], axis, 0.0))
    radial = np.hypot(error[..., 0], error[..., 1])
    use = finite[None, :] & np.isfinite(radial)
    row = {
        "instants_scored": int(sigma.size),
        "predicted_sigma_rms_m": _rms(sigma[finite]),
        "predicted_sigma_max_m": float(np.max(sigma)) if sigma.size else None,
        "predicted_position_rms_m": _rms(radius[finite]),
        "share_predicted_infinite": float(np.mean(~finite)),
        "position_rmse_m": _rms(radial[use]),
        "major_axis_rmse_m": _rms(along[use]),
        "lost": int(np.count_nonzero(finite[None, :] & ~np.isfinite(radial))),
    }
    if row["position_rmse_m"] is not None and row["predicted_sigma_rms_m"]:
        row["major_axis_rmse_over_sigma"] = row["major_axis_rmse_m"] / row["predicted_sigma_rms_m"]
        row["position_rmse_over_predicted"] = row["position_rmse_m"] / row["predicted_position_rms_m"]
    return row


def summarize(model, layout, runs):
    """The validation's numbers from one_run results (every run has the same truth; run 0
    carries the bound): per estimator, its prediction (``predicted_by``) and the errors."""
    out = {"runs": len(runs), "estimators": {}}
    for name in ("scan",) + FILTERS:
        truth = runs[0][name][1]
        scored = np.unique(np.linspace(0, len(truth) - 1, min(SCORED, len(truth))).round().astype(int))
        one_scan = prediction(model, layout, truth[scored])
        error = np.stack([run[name][0][scored] for run in runs])[..., :2]  # (runs, n, 2)
        if name == "scan":
            row = {"predicted_by": ONE_SCAN, **_row(one_scan, error)}
        else:
            row = {"predicted_by": FILTER_BOUND, **_row(bound_prediction(runs[0]["bound"][scored]), error)}
            finite = np.isfinite(one_scan[0])
            row["one_scan_sigma_rms_m"] = _rms(one_scan[0][finite])
            stopped = [(r, run["stopped"][name]) for r, run in enumerate(runs) if name in run["stopped"]]
            row["stopped"] = [f"run {r}: {why}" for r, why in stopped]
        out["estimators"][name] = row
    return out


def _rms(values):
    return float(np.sqrt(np.mean(values**2))) if values.size else None


def validate(engine, site, model, layout, runs=None, seed=0):
    """The validation's runs as tasks on the Engine (plan.engine), summarized; and its path."""
    path = default_path(site, model)
    runs = site.validation.runs if runs is None else runs
    count = range(runs)
    results = engine.map(
        one_run,
        "validation",
        *[[value] * runs for value in (site, model, tuple(layout), path, site.validation.speed, seed)],
        count,
        [index == 0 for index in count],
    )
    summary = summarize(model, layout, results)
    summary["path"] = path.tolist()
    summary["speed_mps"] = site.validation.speed
    return summary, path
