"""Figures of `anglestate localize` (matplotlib, Agg backend): the trajectory with the
landmarks over the truth, and the error against time inside its 3σ envelope."""

import numpy as np


def available():
    """True when matplotlib can be imported (the figures are skipped otherwise)."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figures(folder, trajectory, landmarks, truth=None, compared=None):
    """Write trajectory.png (and, with the truth, error.png); returns their paths."""
    plt = _pyplot()
    rows = [(t, p) for t, p, _, _ in trajectory if p is not None]
    files = []
    fig, ax = plt.subplots(figsize=(7, 7))
    if truth is not None:
        ax.plot(truth[1][:, 0], truth[1][:, 1], color="0.6", lw=1.5, label="truth")
    if rows:
        poses = np.array([p for _, p in rows])
        ax.plot(poses[:, 0], poses[:, 1], color="tab:blue", lw=0.8, label="estimate")
    ax.scatter(landmarks[:, 0], landmarks[:, 1], marker="^", color="tab:red", zorder=3, label="landmarks")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best")
    ax.set_title("trajectory")
    fig.tight_layout()
    path = folder / "trajectory.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    if compared is not None:
        t, error, covs, _ = compared
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        names = ("x (m)", "y (m)", "psi (rad)")
        for k, ax in enumerate(axes):
            bound = 3.0 * np.sqrt(np.maximum(covs[:, k, k], 0.0))
            ax.fill_between(t, -bound, bound, color="tab:blue", alpha=0.2, lw=0, label="3 sigma")
            ax.plot(t, error[:, k], color="tab:blue", lw=0.7, label="error")
            ax.axhline(0.0, color="0.5", lw=0.5)
            ax.set_ylabel(names[k])
        axes[0].legend(loc="upper right")
        axes[-1].set_xlabel("t (s)")
        axes[0].set_title("error against the truth inside its 3 sigma envelope")
        fig.tight_layout()
        path = folder / "error.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files
