"""Figures of `anglestate simulate` (matplotlib, imported here only, Agg backend)."""

import warnings

import numpy as np

LABELS = {
    "naive": "naive triangulation",
    "pose_ekf": "pose-state EKF",
    "angular_ekf": "angular-state EKF",
    "dead_reckoning": "dead reckoning",
}
STYLES = {
    "naive": ("tab:red", "-"),
    "pose_ekf": ("tab:blue", "-"),
    "angular_ekf": ("tab:green", "--"),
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
    """RMS over runs of the position error against time, per method (log scale)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for method, error in result.errors.items():
        color, style = STYLES[method]
        with warnings.catch_warnings():  # all-NaN columns (before a method's first estimate)
            warnings.simplefilter("ignore", RuntimeWarning)
            rms = np.sqrt(np.nanmean(error[..., 0] ** 2 + error[..., 1] ** 2, axis=0))
        ax.semilogy(result.times[result.warmup :], rms[result.warmup :], color=color, ls=style, label=LABELS[method])
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error, RMS over runs (m)")
    ax.set_title(f"position error over {result.runs} runs")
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
        ax.semilogy(
            result.times[result.warmup :], average[result.warmup :], color=color, ls=style, label=LABELS[method]
        )
    ax.axhspan(*bounds, color="tab:green", alpha=0.15, label=f"95 % band ({result.runs} runs)")
    ax.axhline(3.0, color="black", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("average NEES (3 dof)")
    ax.set_title("consistency: average NEES against its bounds")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def speed_sweep(sweep, path):
    """Position RMSE against speed per method; sweep = [(speed, metrics), ...]."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    speeds = [s for s, _ in sweep]
    for method in LABELS:
        color, style = STYLES[method]
        ax.semilogy(
            speeds, [m[method]["position_rmse_m"] for _, m in sweep], "o", color=color, ls=style, label=LABELS[method]
        )
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel("position RMSE (m)")
    ax.set_title("position RMSE against speed")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)
