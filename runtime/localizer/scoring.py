"""A localizer's trajectory scored against ground truth (which only scores: it never sets a
parameter)."""

import numpy as np

from ..consistency import chi2_quantile
from ..triangulation import wrap_angle


def errors_against_truth(trajectory, truth_t, truth_poses):
    """Position RMSE / max, heading RMSE, NEES (mean, share inside the 95 % χ²₃ band) over
    the tracked rows within the truth's time span (truth interpolated linearly): (metrics,
    (t, error, covariances, truth) of the compared rows, or None when there is none). A row
    whose covariance is singular has a NaN NEES (left out of the NEES figures)."""
    rows = [(t, p, c) for t, p, c, _ in trajectory if p is not None and truth_t[0] <= t <= truth_t[-1]]
    if not rows:
        return {"compared_rows": 0}, None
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
    }, (t, error, covs, truth)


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
