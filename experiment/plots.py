"""Figures of `anglestate simulate` (matplotlib, imported here only, Agg backend)."""

import warnings

import numpy as np

LABELS = {
    "naive": "naive triangulation",
    "pose_ekf": "pose-state EKF",
    "angular_ekf": "angular-state EKF",
    "iekf": "iterated pose EKF",
    "ukf": "pose UKF",
    "dead_reckoning": "dead reckoning",
}
STYLES = {
    "naive": ("tab:red", "-"),
    "pose_ekf": ("tab:blue", "-"),
    "angular_ekf": ("tab:green", "--"),
    "iekf": ("tab:purple", "-."),
    "ukf": ("tab:orange", ":"),
    "dead_reckoning": ("tab:gray", ":"),
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _pyplot().close(fig)
    return path


def trajectories(result, path):
    """True path of run 0, each method's estimate and the landmarks; on the right a
    10 cm window around the middle of the run, where the methods differ."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    landmarks = np.array(result.scenario.landmarks)
    truth = result.true_poses[0]
    middle = truth[len(truth) // 2, :2]
    for ax in axes:
        ax.plot(*truth[:, :2].T, color="black", lw=2.5, label="truth")
        for method, track in result.tracks.items():
            color, style = STYLES[method]
            ax.plot(*track.poses[:, :2].T, color=color, ls=style, lw=1.2, label=LABELS[method])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    axes[0].scatter(*landmarks.T, marker="*", s=250, color="gold", edgecolor="black", zorder=5, label="landmarks")
    _keep_to_the_scene(axes[0], np.concatenate([truth[:, :2], landmarks]), result.tracks.values())
    axes[0].set_title(f"{result.scenario.name}: run 0 at {result.scenario.trajectory['speed']:g} m/s")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_xlim(middle[0] - 0.05, middle[0] + 0.05)
    axes[1].set_ylim(middle[1] - 0.05, middle[1] + 0.05)
    axes[1].set_title("10 cm window at the middle of the run")
    return _save(fig, path)


def _keep_to_the_scene(ax, scene, tracks, margin=0.1):
    """Limit the axes to the truth and the landmarks (plus a margin) when an estimate
    leaves them (naive triangulation of stale bearings can land kilometres away); the
    axes are left alone otherwise."""
    low, high = scene.min(axis=0), scene.max(axis=0)
    pad = margin * max(float((high - low).max()), 1.0)
    low, high = low - pad, high + pad
    for track in tracks:
        points = track.poses[:, :2]
        points = points[np.isfinite(points).all(axis=1)]
        if len(points) and ((points < low).any() or (points > high).any()):
            ax.set_xlim(low[0], high[0])
            ax.set_ylim(low[1], high[1])
            return


def position_error(result, path):
    """RMS over runs of the position error against time, per method (log scale), and the
    posterior Cramér–Rao bound sqrt(trace of its position block) when the result has it."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for method, error in result.errors.items():
        color, style = STYLES[method]
        with warnings.catch_warnings():  # all-NaN columns (before a method's first estimate)
            warnings.simplefilter("ignore", RuntimeWarning)
            rms = np.sqrt(np.nanmean(error[..., 0] ** 2 + error[..., 1] ** 2, axis=0))
        ax.semilogy(result.times[result.warmup :], rms[result.warmup :], color=color, ls=style, label=LABELS[method])
    if result.bound is not None:
        bound = np.sqrt(result.bound[:, 0, 0] + result.bound[:, 1, 1])
        ax.semilogy(
            result.times[result.warmup :], bound[result.warmup :], color="black", lw=1.5, label="PCRLB (any estimator)"
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error, RMS over runs (m)")
    ax.set_title(f"{result.scenario.name}: position error over {result.runs} runs")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def nees(result, path, bounds):
    """Average pose NEES over the runs per method, with the 95 % band of a consistent filter."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for method, values in result.nees.items():
        color, style = STYLES[method]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            average = np.nanmean(values, axis=0)
        inside = result.nees_inside(method)
        ax.semilogy(
            result.times[result.warmup :],
            average[result.warmup :],
            color=color,
            ls=style,
            label=f"{LABELS[method]} ({inside:.0%} of ticks in band)",
        )
    ax.axhspan(*bounds, color="tab:green", alpha=0.15, label=f"95 % band ({result.runs} runs)")
    ax.axhline(3.0, color="black", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("average NEES (3 dof)")
    ax.set_title(f"{result.scenario.name}: average NEES against its 95 % band")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def speed_sweep(sweep, path):
    """Position RMSE against speed per method; sweep = [(speed, metrics), ...]."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    speeds = [s for s, _ in sweep]
    for method in LABELS:
        if method not in sweep[0][1]:
            continue
        color, style = STYLES[method]
        ax.semilogy(
            speeds, [m[method]["position_rmse_m"] for _, m in sweep], "o", color=color, ls=style, label=LABELS[method]
        )
    if "pcrlb" in sweep[0][1]:
        ax.semilogy(speeds, [m["pcrlb"]["position_rmse_m"] for _, m in sweep], "s", color="black", label="PCRLB")
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel("position RMSE (m)")
    ax.set_title("position RMSE against speed")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def calibration(result, path):
    """One column per calibration state. Top: the estimate averaged over the runs against
    time, per method that estimates it, ± the RMS over the runs of its own σ (shaded), and
    the truth (dotted). Bottom (log scale): the RMS over the runs of estimate − truth (solid),
    the filters' σ (dashed) and the augmented bound's σ (black)."""
    plt = _pyplot()
    rows = result.calibration_metrics()
    methods = list(result.calibration_errors)
    names = list(rows[methods[0]])
    truth = np.asarray(result.scenario.wheel_radius_error, dtype=float)
    prior = float(result.scenario.radius_error_sigma)
    times = result.times
    fig, axes = plt.subplots(2, len(names), figsize=(4.5 * len(names), 7), squeeze=False, sharex=True)
    for j, name in enumerate(names):
        top, bottom = axes[0][j], axes[1][j]
        for method in methods:
            color, style = STYLES[method]
            with warnings.catch_warnings():  # a lost run's NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                error = result.calibration_errors[method][..., j]
                mean = np.nanmean(error, axis=0) + truth[j]
                rms = np.sqrt(np.nanmean(error**2, axis=0))
                sigma = np.sqrt(np.nanmean(result.calibration_covariances[method][..., j, j], axis=0))
            top.plot(times, mean, color=color, ls=style, label=LABELS[method])
            top.fill_between(times, mean - sigma, mean + sigma, color=color, alpha=0.12)
            bottom.semilogy(times, rms, color=color, label=f"{LABELS[method]}: RMS error")
            bottom.semilogy(times, sigma, color=color, ls="--", label=f"{LABELS[method]}: its σ")
        if result.calibration_bound is not None:
            bottom.semilogy(times, np.sqrt(result.calibration_bound[:, j, j]), color="black", lw=1.5, label="PCRLB σ")
        top.axhline(truth[j], color="black", ls=":", lw=1.0, label="truth")
        top.set_ylim(min(0.0, truth[j]) - 1.2 * prior, max(0.0, truth[j]) + 1.2 * prior)
        top.set_title(f"{name} (truth {truth[j]:g})")
        bottom.set_xlabel("time (s)")
        for ax in (top, bottom):
            ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("estimate, mean over runs (± σ)")
    axes[1][0].set_ylabel("RMS error and σ over runs")
    axes[0][0].legend(fontsize=8)
    axes[1][0].legend(fontsize=7)
    fig.suptitle(f"{result.scenario.name}: wheel radius errors as calibration states, {result.runs} runs")
    return _save(fig, path)
