"""`anglestate errormap`: predicted triangulation errors against Monte Carlo over a grid.

The protocol of Pierlot & Van Droogenbroeck (2014): the robot at every point of a grid
over [−extent, extent]², heading 0, sees the three landmarks with independent Gaussian
bearing noise of standard deviation σ (the same for the three); ``trials`` noisy bearing
triples per point are triangulated (runtime.triangulate) and the errors estimate − truth are summarized.
Beside each Monte Carlo (MC) map sits the prediction of the generated expressions and the
ratio predicted / MC.

Quantities, each predicted and estimated by MC as the *same* statistic:

* ``position_norm_std``: the standard deviation of the position-error norm |(ex, ey)|,
  the map of the paper. Predicted from the first-order covariance C = J diag(σ²) Jᵀ
  (``pose_covariance``) taking the error as zero-mean Gaussian: with λ1 ≥ λ2 the
  eigenvalues of the 2 × 2 position block, E|e| = √(2/π)·√λ1·E(1 − λ2/λ1) (E the complete
  elliptic integral of the second kind, by the AGM) and std|e| = √(λ1 + λ2 − (E|e|)²).
  MC: sample standard deviation (ddof = 1) of |e| over the trials.
* ``position_rms``: √(trace of the position block) = √(var ex + var ey), the spread of the
  position error about its mean. MC: √ of the sum of the sample variances of ex and ey.
* ``heading_std``: √C_ψψ against the sample standard deviation of the wrapped heading error.
* ``bias_position``: |(bx, by)| of the second-order bias ½ Σk ∂²pose/∂θk² σ²
  (``pose_bias``) against |mean error| over the trials. Its sampling error
  √((var ex + var ey)/N) is kept (``mc_bias_sampling_error``): the bias is O(σ²) and the
  noise floor O(σ/√N), so at small σ the MC bias is noise and only points where the
  predicted bias is well above that floor are compared (summary and ratio panel).
* ``reliability``: Pierlot's 1/|D|, noise-free against its mean over the noisy trials.
  The noise-free 1/|D| is exactly 0 on the three lines through two landmarks (a bearing
  difference of 0 or π: a cot in ToTal's D diverges although the position is well
  conditioned) and 1/|D| has a kink there, so its noisy mean is lifted off zero and the
  ratio is ~0 along those lines: there 1/|D| is no measure of the position error.

A trial whose triangulation is singular (|D| ≤ epsilon·ℓ²: on the circle through the
landmarks) is dropped from that point's statistics; ``mc_valid_trials`` counts the rest.
Maps are (ny, nx) arrays, row i at y[i], column j at x[j].

The same seed gives the same standardized noise at every σ (common random numbers): maps
at two σ differ by the nonlinearity of the triangulation, not by sampling noise.
Noise is drawn per block of grid points from ``SeedSequence(seed, spawn_key=(block,))``
with a block size that depends on ``trials`` only, so the maps do not depend on ``chunk``
(the memory bound: about ``chunk × trials`` triangulations in flight at once).
"""

import json
import math
import pathlib
import sys
import tempfile
import time

import numpy as np

from ..runtime import triangulation as _triangulation
from ..runtime.triangulation import (
    DEFAULT_EPSILON,
    bearings_from_pose,
    distinct_landmarks,
    pose_bias,
    pose_covariance,
    reliability,
    wrap_angle,
)
from ..runtime.validation import finite_array, positive_scalar, real_array
from ..verify.checks import PIERLOT_LANDMARKS, distance_to_singular_circle
from . import parallel
from .errormap_options import DEFAULT_MARGIN, add_arguments  # noqa: F401  (the CLI's options)

MAX_TRIANGULATIONS = 1e11
"""The most noisy triangulations one map may ask for (the paper's protocol takes 4e7; at
about 50 ns each this bound is more than an hour), so a mistyped option is refused at once
instead of running out of memory or time."""

BREAKDOWN_MARGINS = (0.02, 0.05, 0.1, 0.2, 0.3, 0.5)
"""Margins at which the summary also gives the worst ratio: where first order breaks down."""

BIAS_SIGNIFICANCE = 5.0
"""The bias is compared where the predicted |bias| ≥ this many MC standard errors."""

ROW_BUDGET = 1 << 18
"""Triangulations per Monte Carlo pass by default (≈ 60 MB of temporaries)."""

NOISE_BLOCK_ROWS = 1 << 16
"""Trials per noise block: a block holds max(1, NOISE_BLOCK_ROWS // trials) grid points."""

QUANTITIES = {
    # key: (title, unit, predicted label, MC label)
    "position_norm_std": ("std of the position-error norm", "m", "predicted (first order, Gaussian)", "Monte Carlo"),
    "position_rms": (
        "√(var x + var y) of the position error",
        "m",
        "predicted √trace C_xy (first order)",
        "Monte Carlo",
    ),
    "heading_std": ("std of the heading error", "rad", "predicted √C_ψψ (first order)", "Monte Carlo"),
    "bias_position": ("|bias| of the position", "m", "predicted (second order)", "Monte Carlo |mean error|"),
    "reliability": ("reliability 1/|D|", "1/m²", "noise-free", "Monte Carlo mean"),
}


# --------------------------------------------------------------------------------------
# Computation
# --------------------------------------------------------------------------------------


def _validated_landmarks(landmarks):
    landmarks = finite_array("landmarks", real_array("landmarks", landmarks, (3, 2)))
    if landmarks.shape != (3, 2):
        raise ValueError(f"landmarks must have shape (3, 2), got {landmarks.shape}")
    if not distinct_landmarks(landmarks.reshape(6)):
        raise ValueError(f"landmarks must be distinct, got {landmarks.tolist()}")
    u, v = landmarks[1] - landmarks[0], landmarks[2] - landmarks[0]
    longest = max(np.dot(u, u), np.dot(v, v), np.dot(u - v, u - v))
    if abs(u[0] * v[1] - u[1] * v[0]) <= 1e-9 * longest:
        raise ValueError(f"landmarks must not be collinear (no circle through them), got {landmarks.tolist()}")
    return landmarks


def _whole(name, value, minimum):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be at least {minimum}, got {value}")
    return int(value)


def grid_axis(extent, step):
    """Grid coordinates over [−extent, extent]: round(2·extent/step) + 1 points, the
    end points included (the step is adjusted to fit when 2·extent/step is not whole)."""
    extent = positive_scalar("extent", extent)
    step = positive_scalar("step", step)
    if step > 2 * extent:
        raise ValueError(f"step ({step}) must not exceed the grid width 2·extent ({2 * extent})")
    return np.linspace(-extent, extent, int(round(2 * extent / step)) + 1)


def circumcircle(landmarks):
    """Centre (2,) and radius of the circle through the three landmarks (3, 2)."""
    (ax, ay), (bx, by), (cx, cy) = np.asarray(landmarks, dtype=float)
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    sa, sb, sc = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    ux = (sa * (by - cy) + sb * (cy - ay) + sc * (ay - by)) / d
    uy = (sa * (cx - bx) + sb * (ax - cx) + sc * (bx - ax)) / d
    return np.array([ux, uy]), float(math.hypot(ax - ux, ay - uy))


def elliptic_e(m, iterations=12):
    """Complete elliptic integral of the second kind E(m) = ∫₀^{π/2} √(1 − m sin²t) dt,
    0 ≤ m ≤ 1, by the arithmetic-geometric mean (quadratic convergence; exact at m = 1)."""
    m = np.clip(np.asarray(m, dtype=float), 0.0, 1.0)
    a, b = np.ones_like(m), np.sqrt(1.0 - m)
    total, power = m / 2.0, 0.5
    for _ in range(iterations):
        c = (a - b) / 2.0
        a, b = (a + b) / 2.0, np.sqrt(a * b)
        power *= 2.0
        total = total + power * c * c
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.pi / (2.0 * a) * (1.0 - total)
    return np.where(m >= 1.0, 1.0, value)


def norm_std_from_covariance(cxx, cxy, cyy):
    """Standard deviation of |e| for e ~ N(0, [[cxx, cxy], [cxy, cyy]]) (Hoyt distribution)."""
    half_trace = (cxx + cyy) / 2.0
    spread = np.hypot((cxx - cyy) / 2.0, cxy)
    major = half_trace + spread
    minor = np.maximum(half_trace - spread, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.sqrt(2.0 / np.pi) * np.sqrt(major) * elliptic_e(1.0 - minor / major)
        mean = np.where(major > 0, mean, 0.0)
    return np.sqrt(np.maximum(major + minor - mean * mean, 0.0))


def _triangulate_rows(bearings, landmarks_flat, epsilon):
    """Poses (n, 3) and reliabilities (n,), NaN poses where singular: runtime.triangulate's
    evaluation (chunks, in-place kernel, the same checks) with the kernel's reliability kept."""
    rows = [np.asarray(bearings, dtype=float), landmarks_flat]
    return _triangulation._evaluate("triangulate", rows, (len(rows[0]),), epsilon, keep_reliability=True)


def _moments(values, valid, count):
    """Mean and unbiased variance along axis 1 over the valid entries."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(valid, values, 0.0).sum(axis=1) / count
        deviation = np.where(valid, values - mean[:, None], 0.0)
        variance = (deviation * deviation).sum(axis=1) / (count - 1)
    return mean, variance


def _monte_carlo_pass(start, bearings, truth, flat, trials, sigma, seed, block, epsilon):
    """The Monte Carlo statistics of the grid points start, start + 1, ... (their noise-free
    ``bearings`` and ``truth``): {map name: values}. The noise of point i comes from noise
    block i // block, so a pass gives the same numbers whichever process runs it."""
    count_points = len(bearings)
    stop = start + count_points
    noise = np.empty((count_points, trials, 3))
    for first in range(start, stop, block):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(first // block,))))
        last = min(first + block, stop)
        noise[first - start : last - start] = rng.standard_normal((last - first, trials, 3))
    noise *= sigma
    noise += bearings[:, None, :]
    poses, rel = _triangulate_rows(noise.reshape(-1, 3), flat, epsilon)
    del noise
    poses = poses.reshape(count_points, trials, 3)
    ex = poses[..., 0] - truth[:, 0, None]
    ey = poses[..., 1] - truth[:, 1, None]
    eh = wrap_angle(poses[..., 2] - truth[:, 2, None])
    del poses
    valid = np.isfinite(ex)
    count = valid.sum(axis=1)
    mean_x, var_x = _moments(ex, valid, count)
    mean_y, var_y = _moments(ey, valid, count)
    mean_h, var_h = _moments(eh, valid, count)
    _, var_norm = _moments(np.hypot(ex, ey), valid, count)
    finite_rel = np.isfinite(rel.reshape(count_points, trials))
    rel_mean, _ = _moments(rel.reshape(count_points, trials), finite_rel, finite_rel.sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "mc_position_norm_std": np.sqrt(var_norm),
            "mc_position_rms": np.sqrt(var_x + var_y),
            "mc_heading_std": np.sqrt(var_h),
            "mc_bias_position": np.hypot(mean_x, mean_y),
            "mc_bias_heading": mean_h,
            "mc_bias_sampling_error": np.sqrt((var_x + var_y) / count),
            "mc_reliability": rel_mean,
            "mc_valid_trials": count,
        }


def compute_error_map(
    landmarks, sigma, extent=2.0, step=0.05, trials=200, seed=0, chunk=None, *, epsilon=DEFAULT_EPSILON, jobs=1
):
    """Predicted and Monte Carlo error maps (see the module docstring).

    landmarks: (3, 2) (m); sigma: bearing standard deviation (rad, the same for the three
    bearings); grid over [−extent, extent]² with ``step`` (m); ``trials`` ≥ 2 noisy
    triangulations per point; ``chunk``: grid points per Monte Carlo pass (default about
    ROW_BUDGET / trials, rounded up to whole noise blocks; it bounds memory, not results).
    Returns a dict of numpy arrays: the axes ``x``, ``y``, the parameters, and the maps
    ``pred_<q>``, ``mc_<q>``, ``ratio_<q>`` (predicted / MC) for each q in QUANTITIES, plus
    ``distance_to_circle``, ``mc_bias_sampling_error``, ``pred_bias_heading``,
    ``mc_bias_heading`` and ``mc_valid_trials``. ``mc_reliability`` is the mean of 1/|D|
    over the trials whose 1/|D| is finite (singular trials included). ``jobs`` > 1 runs
    the passes in that many processes; the maps are the same, bit for bit.
    """
    landmarks = _validated_landmarks(landmarks)
    sigma = positive_scalar("sigma", sigma)
    trials = _whole("trials", trials, 2)
    seed = _whole("seed", seed, 0)
    if chunk is not None:
        chunk = _whole("chunk", chunk, 1)
    epsilon = positive_scalar("epsilon", epsilon)
    jobs = parallel.check_jobs(jobs)
    x = grid_axis(extent, step)
    y = x.copy()
    started = time.perf_counter()

    gx, gy = np.meshgrid(x, y)
    truth = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    points = len(truth)
    bearings = bearings_from_pose(truth, landmarks)
    flat = landmarks.reshape(6)

    cov = pose_covariance(bearings, landmarks, sigma, epsilon=epsilon)
    bias = pose_bias(bearings, landmarks, sigma, epsilon=epsilon)
    maps = {
        "pred_position_norm_std": norm_std_from_covariance(cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]),
        "pred_position_rms": np.sqrt(cov[:, 0, 0] + cov[:, 1, 1]),
        "pred_heading_std": np.sqrt(cov[:, 2, 2]),
        "pred_bias_position": np.hypot(bias[:, 0], bias[:, 1]),
        "pred_bias_heading": bias[:, 2],
        "pred_reliability": reliability(bearings, landmarks),
    }
    for name in (
        "mc_position_norm_std",
        "mc_position_rms",
        "mc_heading_std",
        "mc_bias_position",
        "mc_bias_heading",
        "mc_bias_sampling_error",
        "mc_reliability",
    ):
        maps[name] = np.full(points, np.nan)
    maps["mc_valid_trials"] = np.zeros(points, dtype=np.int64)

    block = max(1, NOISE_BLOCK_ROWS // trials)
    per_pass = chunk if chunk is not None else max(1, ROW_BUDGET // trials)
    per_pass = -(-per_pass // block) * block
    passes = [(start, min(start + per_pass, points)) for start in range(0, points, per_pass)]
    jobs = min(jobs, len(passes))
    arguments = [
        (start, bearings[start:stop], truth[start:stop], flat, trials, sigma, seed, block, epsilon)
        for start, stop in passes
    ]
    with parallel.pool(jobs) as workers:  # a pass depends on its arguments alone: same bits
        outcomes = (workers.map if workers else map)(_monte_carlo_pass, *zip(*arguments))
        for (start, stop), outcome in zip(passes, outcomes):
            for name, values in outcome.items():
                maps[name][start:stop] = values

    with np.errstate(invalid="ignore", divide="ignore"):
        for name in QUANTITIES:
            maps[f"ratio_{name}"] = maps[f"pred_{name}"] / maps[f"mc_{name}"]
    maps["distance_to_circle"] = distance_to_singular_circle(truth[:, :2], landmarks)

    result = {name: value.reshape(gx.shape) for name, value in maps.items()}
    result.update(
        x=x,
        y=y,
        landmarks=landmarks,
        sigma=np.float64(sigma),
        extent=np.float64(x[-1]),
        step=np.float64(x[1] - x[0]),
        trials=np.int64(trials),
        seed=np.int64(seed),
        epsilon=np.float64(epsilon),
        seconds=np.float64(time.perf_counter() - started),
    )
    return result


# --------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------


def _ratio_stats(ratio):
    ratio = ratio[np.isfinite(ratio) & (ratio > 0)]
    if ratio.size == 0:
        return {"points": 0, "median": None, "p05": None, "p95": None, "min": None, "max": None, "worst": None}
    worst = ratio[np.argmax(np.abs(np.log(ratio)))]
    return {
        "points": int(ratio.size),
        "median": float(np.median(ratio)),
        "p05": float(np.percentile(ratio, 5)),
        "p95": float(np.percentile(ratio, 95)),
        "min": float(ratio.min()),
        "max": float(ratio.max()),
        "worst": float(worst),
    }


def comparable(result, name, margin=DEFAULT_MARGIN, bias_significance=BIAS_SIGNIFICANCE):
    """Mask of the points where quantity ``name`` is compared: at least ``margin`` (relative
    to the radius) from the singular circle, and for the bias where the predicted |bias| is
    at least ``bias_significance`` MC standard errors."""
    with np.errstate(invalid="ignore"):
        mask = result["distance_to_circle"] >= margin
        if name == "bias_position":
            mask = mask & (result["pred_bias_position"] >= bias_significance * result["mc_bias_sampling_error"])
    return mask


def summarize(result, margin=DEFAULT_MARGIN, bias_significance=BIAS_SIGNIFICANCE):
    """Median, 5 %/95 % percentiles, extremes and the worst (farthest from 1 in log) of the
    ratio predicted / MC per quantity away from the singular circle, with the parameters."""
    trials = int(result["trials"])
    away = result["distance_to_circle"] >= margin
    valid = result["mc_valid_trials"]
    ratios = {
        name: _ratio_stats(result[f"ratio_{name}"][comparable(result, name, margin, bias_significance)])
        for name in QUANTITIES
    }
    ratios["bias_position"]["significance_se"] = float(bias_significance)
    sigma = float(result["sigma"])
    return {
        "parameters": {
            "landmarks": np.asarray(result["landmarks"]).tolist(),
            "sigma_rad": sigma,
            "sigma_deg": math.degrees(sigma),
            "extent_m": float(result["extent"]),
            "step_m": float(result["step"]),
            "grid": [int(len(result["y"])), int(len(result["x"]))],
            "trials": trials,
            "seed": int(result["seed"]),
            "heading_rad": 0.0,
            "epsilon": float(result["epsilon"]),
            "margin": float(margin),
        },
        "points_away_from_circle": int(away.sum()),
        "relative_sampling_error_of_a_std": 1.0 / math.sqrt(2.0 * trials),
        "singular_trial_fraction": float(1.0 - valid.sum() / (trials * valid.size)),
        "singular_trial_fraction_away": float(1.0 - valid[away].sum() / (trials * max(1, away.sum()))),
        "ratio_predicted_over_mc": ratios,
        "worst_ratio_by_margin": {
            f"{m:g}": {
                name: _ratio_stats(result[f"ratio_{name}"][comparable(result, name, m)])["worst"]
                for name in ("position_norm_std", "position_rms", "heading_std")
            }
            for m in BREAKDOWN_MARGINS
        },
        "seconds": float(result["seconds"]),
    }


# --------------------------------------------------------------------------------------
# Figures and files
# --------------------------------------------------------------------------------------


def _colour_range(values):
    values = values[np.isfinite(values) & (values > 0)]
    if values.size == 0:
        return 1e-12, 1.0
    low, high = np.percentile(values, [0.5, 99.5])
    return float(low), float(max(high, low * 1.0001))


def _figure(result, name, margin, bias_significance):
    import matplotlib
    from matplotlib import colors
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FormatStrFormatter

    title, unit, pred_label, mc_label = QUANTITIES[name]
    x, y = result["x"], result["y"]
    half = float(result["step"]) / 2
    extent = (x[0] - half, x[-1] + half, y[0] - half, y[-1] + half)
    predicted, measured = result[f"pred_{name}"], result[f"mc_{name}"]
    ratio = np.where(comparable(result, name, 0.0, bias_significance), result[f"ratio_{name}"], np.nan)
    low, high = _colour_range(np.concatenate([predicted.ravel(), measured.ravel()]))
    norm = colors.LogNorm(low, high) if high / low > 20 else colors.Normalize(low, high)
    away = result["distance_to_circle"] >= margin
    logs = np.abs(np.log(ratio[away & np.isfinite(ratio) & (ratio > 0)]))
    spread = float(np.exp(np.percentile(logs, 99))) if logs.size else 2.0
    spread = min(max(spread, 1.05), 100.0)

    figure = Figure(figsize=(16.5, 5.0), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(1, 3, sharex=True, sharey=True)
    value_map = matplotlib.colormaps["viridis"].with_extremes(bad="0.8")
    ratio_map = matplotlib.colormaps["RdBu_r"].with_extremes(bad="0.8")
    panels = [
        (predicted, pred_label, value_map, norm, unit),
        (measured, f"{mc_label} ({int(result['trials'])} trials)", value_map, norm, unit),
        (ratio, "ratio predicted / MC", ratio_map, colors.LogNorm(1.0 / spread, spread), ""),
    ]
    if name == "bias_position":
        panels[2] = (
            ratio,
            f"ratio predicted / MC where predicted ≥ {bias_significance:g} MC standard errors",
            ratio_map,
            colors.LogNorm(1.0 / spread, spread),
            "",
        )
    centre, radius = circumcircle(result["landmarks"])
    t = np.linspace(0, 2 * np.pi, 400)
    for axis, (image, label, cmap, scale, bar_unit) in zip(axes, panels):
        shown = axis.imshow(image, origin="lower", extent=extent, cmap=cmap, norm=scale, interpolation="nearest")
        bar = figure.colorbar(shown, ax=axis, shrink=0.9, extend="both")
        if bar_unit:
            bar.set_label(bar_unit)
        axis.plot(centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), "k--", lw=0.9)
        if image is ratio:
            bar.set_ticks(np.geomspace(1.0 / spread, spread, 5))
            bar.ax.minorticks_off()
            bar.ax.yaxis.set_major_formatter(FormatStrFormatter("%.3g"))
            bar.set_label("grey: not compared")
            for r in (radius * (1 - margin), radius * (1 + margin)):
                if r > 0:
                    axis.plot(centre[0] + r * np.cos(t), centre[1] + r * np.sin(t), "k:", lw=1.0)
        lm = np.asarray(result["landmarks"])
        axis.plot(lm[:, 0], lm[:, 1], "^", color="red", mec="white", ms=9, mew=1.2)
        axis.set_title(label, fontsize=11)
        axis.set_xlim(extent[0], extent[1])
        axis.set_ylim(extent[2], extent[3])
        axis.set_aspect("equal")
        axis.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    sigma = float(result["sigma"])
    figure.suptitle(
        f"{title}, σ = {math.degrees(sigma):g}° ({sigma:.3g} rad), heading 0; "
        f"dashed: singular circle, dotted: ±{margin:g} R excluded from the summary; "
        f"red: landmarks",
        fontsize=11,
    )
    return figure


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_error_map(result, output_dir, margin=DEFAULT_MARGIN, bias_significance=BIAS_SIGNIFICANCE):
    """Write one PNG per quantity (predicted | MC | ratio), ``errormap.npz`` (axes, every
    map and the parameters) and ``errormap.json`` (summarize()) into output_dir (created
    if needed); returns the paths written."""
    output = pathlib.Path(output_dir)
    output.mkdir(parents=True, exist_ok=True)
    written = []
    for name in QUANTITIES:
        path = output / f"{name}.png"
        _figure(result, name, margin, bias_significance).savefig(path, dpi=100)
        written.append(path)
    path = output / "errormap.npz"
    np.savez_compressed(path, **{k: np.asarray(v) for k, v in result.items()})
    written.append(path)
    path = output / "errormap.json"
    path.write_text(json.dumps(_jsonable(summarize(result, margin, bias_significance)), indent=2) + "\n")
    written.append(path)
    return written


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------


def _parse_sigmas(values):
    sigmas = []
    for value in values or ["0.1"]:
        for part in str(value).split(","):
            part = part.strip()
            try:
                sigma = float(part)
            except ValueError:
                raise ValueError(f"--sigma-deg: {part!r} is not a number") from None
            if not (math.isfinite(sigma) and sigma > 0):
                raise ValueError(f"--sigma-deg must be positive, got {part}")
            sigmas.append(sigma)
    return sigmas


def _parse_landmarks(text):
    if text is None:
        return PIERLOT_LANDMARKS.copy()
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--landmarks must be six numbers x1,y1,x2,y2,x3,y3, got {text!r}") from None
    if len(values) != 6:
        raise ValueError(f"--landmarks must be six numbers x1,y1,x2,y2,x3,y3, got {len(values)}")
    try:
        return _validated_landmarks(np.array(values).reshape(3, 2))
    except ValueError as error:
        raise ValueError(f"--{error}") from None


def _validate_options(args):
    sigmas = _parse_sigmas(args.sigma_deg)
    landmarks = _parse_landmarks(args.landmarks)
    for option, value in (("--extent", args.extent), ("--step", args.step)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{option} must be positive, got {value}")
    if args.step > 2 * args.extent:
        raise ValueError(f"--step ({args.step}) must not exceed the grid width 2 x --extent ({2 * args.extent})")
    if args.trials < 2:
        raise ValueError(f"--trials must be at least 2 (a standard deviation needs two), got {args.trials}")
    points = (round(2 * args.extent / args.step) + 1) ** 2
    if points * args.trials > MAX_TRIANGULATIONS:
        raise ValueError(
            f"--extent {args.extent}, --step {args.step} and --trials {args.trials} ask for {points:.3g} grid points x "
            f"{args.trials} trials, beyond the {MAX_TRIANGULATIONS:.0e} triangulations a map may take"
        )
    if args.jobs < 1:
        raise ValueError(f"--jobs must be a positive number of processes, got {args.jobs}")
    if args.seed < 0:
        raise ValueError(f"--seed must be non-negative, got {args.seed}")
    if not (math.isfinite(args.margin) and args.margin >= 0):
        raise ValueError(f"--margin must be non-negative, got {args.margin}")
    return sigmas, landmarks


def check_output_folder(path):
    """Create ``path`` if needed and make sure a file can be written in it; raises
    OSError with a message naming the folder."""
    folder = pathlib.Path(path)
    if folder.exists() and not folder.is_dir():
        raise OSError(f"output folder '{folder}' exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise OSError(f"cannot write to output folder '{folder}': {error.strerror or error}") from None
    return folder


def _number(value):
    if value is None:
        return "-"
    return f"{value:.4f}" if 1e-3 <= abs(value) < 1e3 else f"{value:.3g}"


def _format_table(summary):
    header = ("quantity", "points", "median", "p95", "worst")
    lines = []
    for name, stats in summary["ratio_predicted_over_mc"].items():
        cells = [_number(stats[k]) for k in ("median", "p95", "worst")]
        lines.append((QUANTITIES[name][0], str(stats["points"]), *cells))
    widths = [max(len(row[i]) for row in [header] + lines) for i in range(5)]
    fmt = "  ".join(f"{{:{'<' if i == 0 else '>'}{w}}}" for i, w in enumerate(widths))
    return "\n".join(["  " + fmt.format(*header)] + ["  " + fmt.format(*row) for row in lines])


def run(args):
    """`anglestate errormap`: returns the exit status (2 on a usage or output-folder error)."""
    try:
        sigmas, landmarks = _validate_options(args)
    except ValueError as error:
        print(f"anglestate errormap: error: {error}", file=sys.stderr)
        return 2
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print(
            "anglestate errormap: needs matplotlib for the figures; install it with: pip install 'anglestate[plot]'",
            file=sys.stderr,
        )
        return 2
    output = pathlib.Path(args.output)
    folders = [output] if len(sigmas) == 1 else [output / f"sigma-{s:g}deg" for s in sigmas]
    try:
        check_output_folder(output)
        for folder in folders:
            check_output_folder(folder)
    except OSError as error:
        print(f"anglestate errormap: error: {error}", file=sys.stderr)
        return 2

    written, summaries = [], []
    for sigma_deg, folder in zip(sigmas, folders):
        result = compute_error_map(
            landmarks, math.radians(sigma_deg), args.extent, args.step, args.trials, args.seed, jobs=args.jobs
        )
        summary = summarize(result, args.margin)
        summaries.append(summary)
        ny, nx = summary["parameters"]["grid"]
        print(
            f"sigma = {sigma_deg:g} deg ({math.radians(sigma_deg):.3g} rad): {nx} x {ny} grid, "
            f"{args.trials} trials, {summary['seconds']:.1f} s; ratio predicted / Monte Carlo "
            f"at {summary['points_away_from_circle']} points >= {args.margin:g} R from the "
            f"singular circle (sampling error of a std: {summary['relative_sampling_error_of_a_std']:.1%})"
        )
        print(_format_table(summary))
        worst = summary["ratio_predicted_over_mc"]["reliability"]["worst"]
        if worst is not None and worst < 0.5:
            print(
                "  (noise-free 1/|D| is 0 on the lines through two landmarks, where ToTal's D is "
                "infinite; the noisy mean is not)"
            )
        written += write_error_map(result, folder, args.margin)
    if len(sigmas) > 1:
        path = output / "errormap.json"
        path.write_text(json.dumps(_jsonable({"runs": summaries}), indent=2) + "\n")
        written.append(path)
    print("files written:")
    for path in written:
        print(f"  {path}")
    return 0
