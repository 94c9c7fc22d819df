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
"""

import concurrent.futures
import dataclasses
import sys

import numpy as np

from ..runtime import se2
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
    stopped: str | None = None  # why the filter stopped (a step it refused), the rest NaN


def _filter_track(cls, scenario, run, updates=True):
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
    by_tick = np.searchsorted(run.detection_ticks, np.arange(steps + 1))
    dt = run.times[1] - run.times[0]
    try:
        for k in range(steps):
            delta, sigma = run.deltas[k], run.delta_covariances[k]
            twist = se2.log(delta)
            done = 0.0
            for m in range(by_tick[k], by_tick[k + 1]) if updates else ():
                # in [done, 1]: a camera frame on a tick time may land an ulp past it
                s = min(max((run.detection_times[m] - run.times[k]) / dt, done), 1.0)
                ekf.predict(se2.exp((s - done) * twist), (s - done) * sigma)
                ekf.update(int(run.detection_landmarks[m]), run.detection_bearings[m])
                done = s
            ekf.predict(se2.exp((1.0 - done) * twist) if done else delta, (1.0 - done) * sigma)
            poses[k + 1], covariances[k + 1] = ekf.pose_and_covariance()
    except (ValueError, np.linalg.LinAlgError) as error:
        # a step the filter refused (runtime.status: SingularGeometryError, or ValueError, e.g. a
        # covariance that would go indefinite; LinAlgError: a UKF's P lost definiteness): the rest
        # of the run stays NaN, counted as lost
        return MethodTrack(poses, covariances, f"tick {k}: {error}")
    return MethodTrack(poses, covariances)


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
    tracks = {
        "naive": _naive_track(scenario, run),
        "pose_ekf": _filter_track(PoseEKF, scenario, run),
        "angular_ekf": _filter_track(AngularStateEKF, scenario, run),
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
    detections), the tracks for run 0 only (the trajectory figure). A function of (scenario, index)
    alone, so a worker process gives the same bits."""
    run = simulate_run(scenario, index)
    result = run_methods(scenario, run, peers)
    errors, nees = {}, {}
    for method, track in result.items():
        error = track.poses - run.true_poses
        error[:, 2] = wrap_angle(error[:, 2])
        errors[method] = error
        nees[method] = _nees(error, track.covariances)
    return run.times, run.true_poses, errors, nees, result if index == 0 else None, len(run.detection_times)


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
    the truth (pcrlb.scenario_bound, the same for every run), in a worker when there is a pool."""
    if pool is None and parallel.check_jobs(jobs) > 1:
        with worker_pool(max(1, min(jobs, runs))) as own:
            return run_experiment(scenario, runs, progress, pool=own, peers=peers, bound=bound)
    methods = METHODS if peers else BASE_METHODS
    bound_future = pool.submit(pcrlb.scenario_bound, scenario) if bound and pool is not None else None
    errors = {m: [] for m in methods}
    nees = {m: [] for m in methods}
    truths, tracks, times, detections = [], None, None, []
    for run_times, true_poses, run_errors, run_nees, result, detected in _results_in_order(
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
    revolution = 1.0 / scenario.sensor_rate
    warmup = int(np.ceil(revolution * scenario.odometry_rate)) + 1
    if bound_future is not None:
        bound_covariance = bound_future.result()
    else:
        bound_covariance = pcrlb.scenario_bound(scenario) if bound else None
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
        bound_covariance,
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
