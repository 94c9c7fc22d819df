"""The paper's comparison: the estimators on the same simulated runs, against their bound.

* ``naive``: triangulation of the latest bearing of each landmark seen within the last
  1.5 sensor periods (runtime.triangulate over the n landmarks, NaN for the others,
  through the sensor mount). While the robot moves those bearings belong to different
  poses, so the result is inconsistent (the point of the paper).
* ``pose_ekf``: the standard EKF on (x, y, ψ).
* ``angular_ekf``: the angular-state EKF (the paper's method).
* ``iekf``, ``ukf``: the peers of experiment/peers.py, an iterated EKF and an unscented
  Kalman filter on the pose (left out with ``peers=False``).
* ``dead_reckoning``: odometry alone, from the same initial estimate.

``ExperimentResult.bound`` is the posterior Cramér–Rao bound along the truth
(experiment/pcrlb.py); ``metrics()`` adds the row ``pcrlb``, each method's RMSEs over it and
the fraction of scored ticks with the run-averaged NEES inside its 95 % band.

Both filters get the scenario's mount (bearings in the sensor frame, odometry of the
robot's centre). A detection at t* inside an odometry tick splits that tick's
displacement Δ at the fraction s of the interval: the filters predict with exp(s·log Δ)
(the constant-twist share) and covariance s·Σ_Δ, fuse the bearing, and predict the rest
(a camera frame's detections share one t*: fused one after another). Every estimate is
scored at the tick times, after a warm-up of one laser revolution or camera frame.
``ExperimentResult.counts()`` gives the scenario's detections and how often the visible set
changes (``scenario_counts``).

With ``[filter] calibration = "wheel_radii"`` both EKFs carry the three relative wheel
radius errors e as calibration states (prior N(0, radius_error_sigma² I), constant: no
random walk) and predict from the measured wheel increments Δφ through
runtime/calibration.py WheelRadii at their current e: Δ(e), Σ_Δ(e) and D = ∂Δ/∂e (a share
s of a tick is Δ(s·Δφ) with D of it, exact for the constant twist, and s·Σ_Δ as above).
The other estimators are unchanged. ``ExperimentResult.calibration_metrics()`` scores the
final estimates against the truth ([robot] wheel_radius_error) and the augmented bound.
"""

import concurrent.futures
import dataclasses
import sys

import numpy as np

from ..runtime import se2
from ..runtime.calibration import WheelRadii
from ..runtime.consistency import nees_bounds
from ..runtime.filters import AngularStateEKF, PoseEKF
from ..runtime.triangulation import pose_covariance, triangulate, wrap_angle
from . import parallel, pcrlb
from .peers import IteratedPoseEKF, PoseUKF
from .simulator import Trajectory, sensor_poses, simulate_run, visible

METHODS = ("naive", "pose_ekf", "angular_ekf", "iekf", "ukf", "dead_reckoning")
BASE_METHODS = ("naive", "pose_ekf", "angular_ekf", "dead_reckoning")
PEERS = ("iekf", "ukf")
"""The peers (experiment/peers.py): run unless run_experiment(..., peers=False)."""


@dataclasses.dataclass
class MethodTrack:
    """Estimates of one method in one run, at the tick times."""

    poses: np.ndarray  # (K + 1, 3), NaN before the method has an estimate
    covariances: np.ndarray  # (K + 1, 3, 3)
    calibration: np.ndarray | None = None  # (K + 1, k) the calibration states c, when estimated
    calibration_covariances: np.ndarray | None = None  # (K + 1, k, k) their covariance Pc
    stopped: str | None = None  # why the filter stopped (a step it refused), the rest NaN


def wheel_radii_model(scenario):
    """The EKFs' model of the wheel radius errors: the nominal geometry (r, R, γ) and the
    encoder noise they assume ([filter] noise_gain, noise_floor)."""
    return WheelRadii(
        (scenario.wheel_radius, scenario.base_radius, scenario.gamma),
        (scenario.filter_noise_gain, scenario.filter_noise_floor),
    )


def _odometry_mover(ekf, run, k):
    """move(share, whole): predict a share of tick k's odometry, exp(share·log Δ) with
    share·Σ_Δ (Δ itself when ``whole``)."""
    delta, sigma = run.deltas[k], run.delta_covariances[k]
    twist = se2.log(delta)

    def move(share, whole=False):
        ekf.predict(delta if whole else se2.exp(share * twist), share * sigma)

    return move


def _calibrated_mover(ekf, run, k, model):
    """move(share, whole): predict a share of tick k's wheel increments Δφ with the
    calibration states at the filter's current e: Δ(share·Δφ, e), D of it, share·Σ_Δ(Δφ, e)."""
    increments = run.wheel_increments[k]

    def move(share, whole=False):
        c = ekf.calibration
        if whole:
            delta, sigma, jacobian = model.step(increments, c)
        else:
            deltas, sigmas, jacobians = model.step(np.stack([share * increments, increments]), c)
            delta, sigma, jacobian = deltas[0], share * sigmas[1], jacobians[0]
        ekf.predict_calibrated(delta, sigma, jacobian)

    return move


def _filter_track(cls, scenario, run, updates=True, calibrated=False):
    """The filter ``cls`` over a run: the odometry split at each detection, the bearing
    fused; ``calibrated``: with the wheel radius errors as calibration states."""
    landmarks = np.array(scenario.landmarks)
    p0 = np.diag(np.square(scenario.initial_sigma))
    ekf = cls(
        landmarks,
        run.initial_pose,
        p0,
        scenario.sensor_sigma,
        mount=scenario.mount,
        gate_probability=scenario.gate_probability,
    )
    steps = len(run.deltas)
    poses = np.full((steps + 1, 3), np.nan)
    covariances = np.full((steps + 1, 3, 3), np.nan)
    poses[0], covariances[0] = ekf.pose_and_covariance()
    values = states = model = None
    if calibrated:
        model = wheel_radii_model(scenario)
        ekf.set_calibration(np.zeros(3), scenario.radius_error_sigma**2 * np.eye(3))
        values, states = np.full((steps + 1, 3), np.nan), np.full((steps + 1, 3, 3), np.nan)
        values[0], states[0] = ekf.calibration_state()[:2]
    by_tick = np.searchsorted(run.detection_ticks, np.arange(steps + 1))
    dt = run.times[1] - run.times[0]
    try:
        for k in range(steps):
            move = _odometry_mover(ekf, run, k) if model is None else _calibrated_mover(ekf, run, k, model)
            done = 0.0
            for m in range(by_tick[k], by_tick[k + 1]) if updates else ():
                # in [done, 1]: a camera frame on a tick time may land an ulp past it
                s = min(max((run.detection_times[m] - run.times[k]) / dt, done), 1.0)
                move(s - done)
                ekf.update(int(run.detection_landmarks[m]), run.detection_bearings[m])
                done = s
            move(1.0 - done, whole=not done)
            poses[k + 1], covariances[k + 1] = ekf.pose_and_covariance()
            if model is not None:
                values[k + 1], states[k + 1] = ekf.calibration_state()[:2]
    except (ValueError, np.linalg.LinAlgError) as error:
        # a step the filter refused (runtime.status: SingularGeometryError, or ValueError, e.g. a
        # covariance that would go indefinite; LinAlgError: a UKF's P lost definiteness): the rest
        # of the run stays NaN, counted as lost
        return MethodTrack(poses, covariances, values, states, f"tick {k}: {error}")
    return MethodTrack(poses, covariances, values, states)


NAIVE_MAX_AGE = 1.5
"""Naive triangulation uses a landmark's latest bearing while it is at most this many sensor
periods (laser revolutions or camera frames) old: one period with slack for the robot's
own turning, so that a landmark that left the view is dropped rather than triangulated
from where the robot was seconds ago."""


def _naive_track(scenario, run):
    """Triangulate the latest bearing of each landmark, while it is at most NAIVE_MAX_AGE
    sensor periods old (NaN otherwise, and for a landmark not seen yet), whenever at least
    three are left: runtime.triangulate over n landmarks (the maximum-likelihood pose for
    more than three), through the mount to the robot."""
    landmarks = np.array(scenario.landmarks)
    count = len(landmarks)
    steps = len(run.deltas)
    latest = np.full(count, np.nan)
    seen = np.full(count, -np.inf)
    max_age = NAIVE_MAX_AGE / scenario.sensor_rate
    bearings = np.full((steps + 1, count), np.nan)
    by_tick = np.searchsorted(run.detection_ticks, np.arange(steps + 1))
    for k in range(steps):
        for m in range(by_tick[k], by_tick[k + 1]):
            latest[run.detection_landmarks[m]] = run.detection_bearings[m]
            seen[run.detection_landmarks[m]] = run.detection_times[m]
        bearings[k + 1] = np.where(run.times[k + 1] - seen <= max_age, latest, np.nan)
    if count == 3 and tuple(scenario.mount) == (0.0, 0.0, 0.0):  # the paper's case, as before issue 12
        poses = triangulate(bearings, landmarks)
        covariances = pose_covariance(np.where(np.isnan(bearings), 0.0, bearings), landmarks, scenario.sensor_sigma)
    else:
        sigma, mount = scenario.sensor_sigma, scenario.mount
        poses = triangulate(bearings, landmarks, sigma=sigma, mount=mount)
        covariances = pose_covariance(bearings, landmarks, sigma, mount=mount)
    covariances[np.isnan(poses[:, 0])] = np.nan
    return MethodTrack(poses, covariances)


def run_methods(scenario, run, peers=True):
    """{method: MethodTrack} of one run: METHODS, or BASE_METHODS without the peers."""
    calibrated = scenario.calibration == "wheel_radii"
    tracks = {
        "naive": _naive_track(scenario, run),
        "pose_ekf": _filter_track(PoseEKF, scenario, run, calibrated=calibrated),
        "angular_ekf": _filter_track(AngularStateEKF, scenario, run, calibrated=calibrated),
    }
    if peers:
        tracks["iekf"] = _filter_track(IteratedPoseEKF, scenario, run)
        tracks["ukf"] = _filter_track(PoseUKF, scenario, run)
    tracks["dead_reckoning"] = _filter_track(PoseEKF, scenario, run, updates=False)
    return tracks


def visible_sets(scenario, times):
    """(K + 1, n) bool: the landmarks the sensor can detect from its true pose at each tick
    time (range, field of view, occlusion; simulator.visible). The truth is the same in
    every run of a scenario, so this is too."""
    poses = sensor_poses(Trajectory(scenario.trajectory), times, scenario.mount)
    return visible(poses, np.array(scenario.landmarks), scenario)


def scenario_counts(scenario, times, detections):
    """Counts for summary.json: detections per run, how often the visible set changes
    between consecutive ticks, the fewest landmarks visible at a tick and the ticks with at
    most two visible."""
    sets = visible_sets(scenario, times)
    count = sets.sum(axis=1)
    return {
        "landmarks": len(scenario.landmarks),
        "detections_per_run": float(np.mean(detections)),
        "visible_set_changes": int((sets[1:] != sets[:-1]).any(axis=1).sum()),
        "fewest_visible": int(count.min()),
        "ticks_with_at_most_two_visible": int((count <= 2).sum()),
        "ticks": len(times) - 1,
    }


@dataclasses.dataclass
class ExperimentResult:
    scenario: object
    runs: int
    times: np.ndarray
    true_poses: list  # per run (K + 1, 3)
    errors: dict  # method -> (runs, K + 1, 3), heading wrapped
    nees: dict  # method -> (runs, K + 1)
    tracks: dict  # method -> MethodTrack of run 0 (for the trajectory figure)
    warmup: int  # first scored tick
    detections: list = dataclasses.field(default_factory=list)  # per run, how many
    bound: np.ndarray | None = None  # (K + 1, 3, 3) the PCRLB covariance at the tick times (pcrlb.py)
    calibration_errors: dict = dataclasses.field(default_factory=dict)  # method -> (runs, K + 1, k) c − truth
    calibration_covariances: dict = dataclasses.field(default_factory=dict)  # method -> (runs, K + 1, k, k) Pc
    calibration_bound: np.ndarray | None = None  # (K + 1, k, k) the augmented bound's calibration block

    def counts(self):
        """scenario_counts of this experiment (detections, changes of the visible set, ...)."""
        return scenario_counts(self.scenario, self.times, self.detections)

    def methods(self):
        """The methods that were run, in METHODS order."""
        return [m for m in METHODS if m in self.errors]

    def nees_inside(self, method, probability=0.95):
        """Fraction of the scored ticks at which the NEES averaged over the runs lies inside
        the ``probability`` band of a consistent filter (nees_band); a tick where a run has
        no estimate (NaN) counts as outside."""
        average = np.mean(self.nees[method][:, self.warmup :], axis=0)
        low, high = nees_band(self.runs, probability)
        with np.errstate(invalid="ignore"):
            return float(np.mean((average >= low) & (average <= high)))

    def metrics(self):
        """Per method: position RMSE and max (m), heading RMSE (rad), mean NEES, lost runs,
        the fraction of scored ticks with the run-averaged NEES inside its 95 % band
        (``nees_inside_band``) and, with the bound, each RMSE over the bound's
        (``position_rmse_over_pcrlb``, ``heading_rmse_over_pcrlb``); then the row ``pcrlb``:
        the bound's position and heading RMSE (pcrlb.bound_metrics)."""
        table = {}
        bound = None if self.bound is None else pcrlb.bound_metrics(self.bound, self.warmup)
        for method in self.methods():
            error = self.errors[method][:, self.warmup :]
            position = np.hypot(error[..., 0], error[..., 1])
            lost = int(np.isnan(position).any(axis=1).sum())
            table[method] = {
                "position_rmse_m": float(np.sqrt(np.nanmean(position**2))),
                "position_max_m": float(np.nanmax(position)),
                "heading_rmse_rad": float(np.sqrt(np.nanmean(error[..., 2] ** 2))),
                "nees_mean": float(np.nanmean(self.nees[method][:, self.warmup :])),
                "lost_runs": lost,
                "nees_inside_band": self.nees_inside(method),
            }
            if bound is not None:
                row = table[method]
                row["position_rmse_over_pcrlb"] = row["position_rmse_m"] / bound["position_rmse_m"]
                row["heading_rmse_over_pcrlb"] = row["heading_rmse_rad"] / bound["heading_rmse_rad"]
        if bound is not None:
            table["pcrlb"] = bound
        return table

    def calibration_metrics(self):
        """The calibration states at the last tick, per method that estimates them and per state
        (WheelRadii.names): ``truth``, ``estimate_mean`` over the runs, ``error_rmse`` (RMS over
        the runs of estimate − truth), ``sigma`` (RMS over the runs of the filter's own σ); then
        the row ``pcrlb``: each state's σ by the augmented bound. Empty without calibration states."""
        if not self.calibration_errors:
            return {}
        truth = np.asarray(self.scenario.wheel_radius_error, dtype=float)
        table = {}
        for method, errors in self.calibration_errors.items():
            final = errors[:, -1]
            variances = np.einsum("rii->ri", self.calibration_covariances[method][:, -1])
            table[method] = {
                name: {
                    "truth": float(truth[j]),
                    "estimate_mean": float(np.mean(final[:, j]) + truth[j]),
                    "error_rmse": float(np.sqrt(np.mean(final[:, j] ** 2))),
                    "sigma": float(np.sqrt(np.mean(variances[:, j]))),
                }
                for j, name in enumerate(WheelRadii.names)
            }
        if self.calibration_bound is not None:
            sigma = np.sqrt(np.diag(self.calibration_bound[-1]))
            table["pcrlb"] = {name: {"sigma": float(sigma[j])} for j, name in enumerate(WheelRadii.names)}
        return table


def _nees(error, covariance):
    with np.errstate(invalid="ignore"):
        good = np.isfinite(error).all(-1) & np.isfinite(covariance).all((-1, -2))
        out = np.full(error.shape[:-1], np.nan)
        out[good] = np.einsum(
            "ni,ni->n", error[good], np.linalg.solve(covariance[good], error[good][..., None])[..., 0]
        )
    return out


def _one_run(scenario, index, peers=True):
    """Simulate run ``index`` and score the methods: (times, truth, errors, NEES, tracks,
    detections, calibration), the tracks for run 0 only (the trajectory figure), calibration
    {method: (c − truth (K + 1, k), Pc (K + 1, k, k))} for the methods that estimate it. A function of (scenario, index)
    alone, so a worker process gives the same bits."""
    run = simulate_run(scenario, index)
    result = run_methods(scenario, run, peers)
    errors, nees, calibration = {}, {}, {}
    for method, track in result.items():
        error = track.poses - run.true_poses
        error[:, 2] = wrap_angle(error[:, 2])
        errors[method] = error
        nees[method] = _nees(error, track.covariances)
        if track.calibration is not None:
            calibration[method] = (track.calibration - scenario.wheel_radius_error, track.calibration_covariances)
    tracks = result if index == 0 else None
    return run.times, run.true_poses, errors, nees, tracks, len(run.detection_times), calibration


def worker_pool(jobs):
    """A pool of ``jobs`` spawned workers to share between run_experiment calls (a context
    manager; None for one job)."""
    return parallel.pool(jobs)


def _results_in_order(scenario, runs, progress, pool, peers=True):
    """Yield _one_run(scenario, i) for i in range(runs), in order; progress(done, runs) as runs finish."""
    if pool is None:
        for index in range(runs):
            yield _one_run(scenario, index, peers)
            if progress:
                progress(index + 1, runs)
        return
    futures = [pool.submit(_one_run, scenario, index, peers) for index in range(runs)]
    try:
        if progress:
            for done, _ in enumerate(concurrent.futures.as_completed(futures), 1):
                progress(done, runs)
        for future in futures:
            yield future.result()
    finally:
        for future in futures:
            future.cancel()


def run_experiment(scenario, runs, progress=None, jobs=1, pool=None, peers=True, bound=True):
    """Monte Carlo over ``runs`` seeds of the scenario; ``progress(i, runs)`` after each.

    ``jobs`` > 1 spreads the runs over that many processes (``pool``: an executor from
    worker_pool to reuse instead). Each run depends on its seed alone and the results are
    gathered in run order, so they are the same, bit for bit, whatever the number of jobs.
    ``peers``: also run the IEKF and the UKF (PEERS); ``bound``: compute the PCRLB along
    the truth (pcrlb.augmented_bound, the same for every run: its pose block ``bound``, its
    calibration block ``calibration_bound``), in a worker when there is a pool."""
    if pool is None and parallel.check_jobs(jobs) > 1:
        with worker_pool(max(1, min(jobs, runs))) as own:
            return run_experiment(scenario, runs, progress, pool=own, peers=peers, bound=bound)
    methods = METHODS if peers else BASE_METHODS
    bound_future = pool.submit(pcrlb.augmented_bound, scenario) if bound and pool is not None else None
    errors = {m: [] for m in methods}
    nees = {m: [] for m in methods}
    calibration = {}
    truths, tracks, times, detections = [], None, None, []
    for run_times, true_poses, run_errors, run_nees, result, detected, run_calibration in _results_in_order(
        scenario, runs, progress, pool, peers
    ):
        times = run_times
        detections.append(detected)
        truths.append(true_poses)
        if tracks is None:
            tracks = result
        for method in methods:
            errors[method].append(run_errors[method])
            nees[method].append(run_nees[method])
        for method, pair in run_calibration.items():
            calibration.setdefault(method, []).append(pair)
    revolution = 1.0 / scenario.sensor_rate
    warmup = int(np.ceil(revolution * scenario.odometry_rate)) + 1
    if bound_future is not None:
        augmented = bound_future.result()
    else:
        augmented = pcrlb.augmented_bound(scenario) if bound else None
    return ExperimentResult(
        scenario,
        runs,
        times,
        truths,
        {m: np.array(v) for m, v in errors.items()},
        {m: np.array(v) for m, v in nees.items()},
        tracks,
        warmup,
        detections,
        None if augmented is None else augmented[:, :3, :3],
        {m: np.array([error for error, _ in v]) for m, v in calibration.items()},
        {m: np.array([covariance for _, covariance in v]) for m, v in calibration.items()},
        None if augmented is None or not calibration else augmented[:, 3:, 3:],
    )


def progress_bar(label, stream=sys.stderr, width=30):
    """A text progress bar on stderr: ``progress(done, total)``."""

    def show(done, total):
        filled = int(width * done / total)
        stream.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
        if done == total:
            stream.write("\n")
        stream.flush()

    return show


def nees_band(runs, probability=0.95):
    """(low, high) of the average 3-dof pose NEES over ``runs`` consistent runs."""
    return nees_bounds(runs, 3, probability)
