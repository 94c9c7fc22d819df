"""A localizer's trajectory scored against ground truth (which only scores: it never sets a
parameter)."""

import numpy as np

from ..consistency import chi2_quantile
from ..triangulation import wrap_angle

FALSE_SIGMAS = 3.0
"""A loss (or suspicion) is false when the track was within this many standard deviations of
the truth (2-D Mahalanobis distance of the position)."""

FALSE_KINDS = ("losses", "suspicions")
"""The summary's records of the track scored as false: ``false_losses``, ``false_suspicions``."""


def errors_against_truth(trajectory, truth_t, truth_poses, summary=None):
    """Position RMSE / max, heading RMSE, NEES (mean, share inside the 95 % χ²₃ band) over
    the tracked rows within the truth's time span (truth interpolated linearly), and with
    the localizer's ``summary`` the false losses and suspicions (``false_states``): (metrics,
    (t, error, covariances, truth) of the compared rows, or None when there is none). A row
    whose covariance is singular has a NaN NEES (left out of the NEES figures)."""
    falses = {}
    if summary is not None:
        falses = {f"false_{kind}": false_states(summary[kind], truth_t, truth_poses) for kind in FALSE_KINDS}
    rows = [(t, p, c) for t, p, c, _ in trajectory if p is not None and truth_t[0] <= t <= truth_t[-1]]
    if not rows:
        return {"compared_rows": 0, **falses}, None
    t = np.array([r[0] for r in rows])
    poses = np.array([r[1] for r in rows])
    covs = np.array([r[2] for r in rows])
    heading = np.unwrap(truth_poses[:, 2])
    truth = np.stack(
        [
            np.interp(t, truth_t, truth_poses[:, 0]),
            np.interp(t, truth_t, truth_poses[:, 1]),
            np.interp(t, truth_t, heading),
        ],
        axis=-1,
    )
    error = poses - truth
    error[:, 2] = wrap_angle(error[:, 2])
    distance = np.hypot(error[:, 0], error[:, 1])
    nees = _nees(error, covs)
    low, high = chi2_quantile(0.025, 3), chi2_quantile(0.975, 3)
    return {
        "compared_rows": len(t),
        "position_rmse_m": float(np.sqrt(np.mean(distance**2))),
        "position_max_m": float(distance.max()),
        "heading_rmse_rad": float(np.sqrt(np.mean(error[:, 2] ** 2))),
        "nees_mean": float(np.nanmean(nees)) if np.isfinite(nees).any() else np.nan,
        "nees_median": float(np.nanmedian(nees)) if np.isfinite(nees).any() else np.nan,
        "nees_inside_95": float(np.mean((nees >= low) & (nees <= high))),
        "nees_singular_rows": int(np.isnan(nees).sum()),
        "nees_band_95": [low, high],
        **falses,
    }, (t, error, covs, truth)


def false_states(states, truth_t, truth_poses):
    """How many of the recorded track states [{t, pose, covariance}] (a summary's losses or
    suspicions) inside the truth's time span had the truth within FALSE_SIGMAS of the
    track's position."""
    count = 0
    for state in states:
        t = state["t"]
        if not truth_t[0] <= t <= truth_t[-1]:
            continue
        truth = np.array([np.interp(t, truth_t, truth_poses[:, 0]), np.interp(t, truth_t, truth_poses[:, 1])])
        error = np.asarray(state["pose"][:2]) - truth
        covariance = np.asarray(state["covariance"])[:2, :2]
        count += bool(error @ np.linalg.solve(covariance, error) <= FALSE_SIGMAS**2)
    return count


def _nees(error, covs):
    """eᵀ P⁻¹ e per row; NaN where P is singular."""
    with np.errstate(all="ignore"):
        try:
            return np.einsum("ni,ni->n", error, np.linalg.solve(covs, error[..., None])[..., 0])
        except np.linalg.LinAlgError:
            nees = np.full(len(error), np.nan)
            for k, (e, c) in enumerate(zip(error, covs)):
                try:
                    nees[k] = e @ np.linalg.solve(c, e)
                except np.linalg.LinAlgError:
                    pass
            return nees
