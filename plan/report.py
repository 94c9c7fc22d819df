"""What `anglestate plan` writes: layout.csv, report.json and sigma_map.png.

* ``layout.csv``: ``id,x,y`` (logs.events.write_landmarks: usable as LANDMARKS.csv), the
  fixed reflectors first, ids from 1.
* ``report.json``: σ over the floor (each point's worst pose: worst, 95th percentile,
  median, the goal's percentile; the share of the floor with fewer than three reflectors in
  view at some heading, and with σ infinite), every reflector's visibility (the share of
  the floor's poses that see it), the same number of reflectors evenly spaced along the
  walls beside it, the exhaustive optimum (small sites), the search, the validation and
  the times.
* ``sigma_map.png``: σ over the floor (log colour scale; red where it cannot localize),
  the obstacles, the reflectors and the validation path.
"""

import json

import numpy as np

from ..logs.events import write_landmarks


def floor_stats(poses, evaluation, point_sigma, percentile):
    """σ statistics (m) over the points of a fine set and its coverage shares."""
    fewest = np.full(len(poses.points), np.iinfo(np.int64).max)
    np.minimum.at(fewest, poses.point, evaluation.count)
    finite = np.isfinite(point_sigma)
    return {
        "worst_m": float(np.max(point_sigma)),
        "p95_m": float(np.percentile(point_sigma, 95, method="higher")),
        "median_m": float(np.median(point_sigma)),
        f"p{percentile:g}_m": float(np.percentile(point_sigma, percentile, method="higher")),
        "share_fewer_than_three": float(np.mean(fewest < 3)),
        "share_infinite": float(np.mean(~finite)),
        "points": int(len(point_sigma)),
        "poses": int(len(poses)),
    }


def _finite(value):
    """JSON has no infinity: inf as the string "inf"."""
    if isinstance(value, float) and not np.isfinite(value):
        return "inf" if value > 0 else ("-inf" if value < 0 else None)
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def summary(result, validation=None, cluster=None):
    """report.json's content."""
    site, poses, evaluation = result.site, result.floor.poses, result.evaluation
    percentile = site.goal.percentile
    planned = floor_stats(poses, evaluation, result.point_sigma, percentile)
    walls = floor_stats(poses, result.walls["evaluation"], result.walls["point_sigma"], percentile)
    both = np.isfinite(result.point_sigma) & np.isfinite(result.walls["point_sigma"])
    positions = result.positions
    reflectors = [
        {
            "id": k + 1,
            "x": float(x),
            "y": float(y),
            "fixed": bool(c < result.model.fixed),
            "seen_from_share": float(evaluation.seen_from[k] / len(poses)),
        }
        for k, (c, (x, y)) in enumerate(zip(result.layout, positions))
    ]
    out = {
        "site": site.name,
        "source": site.source,
        "goal": {
            "reflectors": site.goal.reflectors,
            "max_sigma_m": site.goal.max_sigma,
            "percentile": percentile,
        },
        "reflectors": len(result.layout),
        "fixed": int(result.model.fixed),
        "candidates": int(result.model.count),
        "sigma": planned,
        "layout": reflectors,
        "walls": {
            "reflectors": len(result.layout),
            "sigma": walls,
            "worst_ratio": planned["worst_m"] / walls["worst_m"],
            "where_both_see_three": {
                "share": float(np.mean(both)),
                "planned_worst_m": float(np.max(result.point_sigma[both])) if both.any() else None,
                "walls_worst_m": float(np.max(result.walls["point_sigma"][both])) if both.any() else None,
            },
        },
        "exhaustive": result.exhaustive,
        "search": result.search,
        "validation": validation,
        "cluster": cluster,
        "seconds": result.seconds,
    }
    return _finite(out)


def write_layout(path, result):
    """layout.csv (id,x,y), the fixed reflectors first."""
    write_landmarks(path, range(1, len(result.layout) + 1), result.positions)


def sigma_map(path, result, validation_path=None):
    """sigma_map.png: σ over the floor (mm, log scale), the obstacles, the reflectors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap, LogNorm

    floor, model = result.floor, result.model
    sigma = result.point_sigma * 1e3
    finite = np.isfinite(sigma)
    low, high = model.outline.min(axis=0), model.outline.max(axis=0)
    size = high - low
    figure, axes = plt.subplots(figsize=(10, 10 * size[1] / size[0] + 1.2), constrained_layout=True)
    norm = (
        LogNorm(vmin=max(np.min(sigma[finite]), 1e-6), vmax=max(np.max(sigma[finite]), 2e-6)) if finite.any() else None
    )
    if floor.shape is not None:
        image = np.full(floor.shape[0] * floor.shape[1], np.nan)
        image[floor.cells] = np.where(finite, sigma, np.nan)
        grid = result.site.floor.grid
        extent = (low[0], low[0] + floor.shape[1] * grid, low[1], low[1] + floor.shape[0] * grid)
        shown = axes.imshow(image.reshape(floor.shape), origin="lower", extent=extent, norm=norm, cmap="viridis")
        lost = np.full(image.shape, np.nan)
        lost[floor.cells] = np.where(finite, np.nan, 1.0)
        axes.imshow(lost.reshape(floor.shape), origin="lower", extent=extent, cmap=ListedColormap(["red"]))
    else:
        points = floor.poses.points
        shown = axes.scatter(points[finite, 0], points[finite, 1], c=sigma[finite], s=6, norm=norm, cmap="viridis")
        axes.scatter(points[~finite, 0], points[~finite, 1], c="red", s=6)
    figure.colorbar(shown, ax=axes, label="σ (mm), the worst heading", shrink=0.8)
    outline = np.vstack([model.outline, model.outline[:1]])
    axes.plot(outline[:, 0], outline[:, 1], color="black", linewidth=1.5)
    for obstacle in model.obstacles:
        axes.fill(obstacle[:, 0], obstacle[:, 1], color="0.55", edgecolor="black", linewidth=0.5)
    fixed = np.array([c < model.fixed for c in result.layout])
    positions = result.positions
    axes.scatter(positions[~fixed, 0], positions[~fixed, 1], marker="^", s=60, c="white", edgecolors="black",
                 label="planned reflector", zorder=5)  # fmt: skip
    if fixed.any():
        axes.scatter(positions[fixed, 0], positions[fixed, 1], marker="s", s=50, c="orange", edgecolors="black",
                     label="fixed reflector", zorder=5)  # fmt: skip
    if validation_path is not None:
        axes.plot(validation_path[:, 0], validation_path[:, 1], "w--", linewidth=1, label="validation path")
    stats = floor_stats(floor.poses, result.evaluation, result.point_sigma, 100)
    axes.set_title(
        f"{result.site.name}: {len(result.layout)} reflectors, σ worst {stats['worst_m'] * 1e3:.1f} mm, "
        f"95 % {stats['p95_m'] * 1e3:.1f} mm, median {stats['median_m'] * 1e3:.1f} mm"
    )
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_aspect("equal")
    axes.legend(loc="upper right", fontsize=8, framealpha=0.8)
    figure.savefig(path, dpi=110)
    plt.close(figure)


def write(folder, result, validation=None, validation_path=None, cluster=None):
    """Write the three files into ``folder``; their paths."""
    files = [folder / "layout.csv", folder / "report.json", folder / "sigma_map.png"]
    write_layout(files[0], result)
    files[1].write_text(json.dumps(summary(result, validation, cluster), indent=2) + "\n", encoding="utf-8")
    sigma_map(files[2], result, validation_path)
    return files
