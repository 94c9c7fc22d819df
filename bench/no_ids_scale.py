"""The start-up without ids against the map's size (issue #24): events/s, peak RSS, the first pose.

    python -m anglestate.bench.no_ids_scale --landmarks 300 --seconds 60 [--baseline OTHER/anglestate]

The log (``write_site``): a warehouse floor with DENSITY reflectors per m² (300 over 100 × 60 m;
a smaller map keeps the density on a smaller site of the same 5 : 3 shape), placed at random at
least SPACING apart; the robot drives an ellipse about the site's centre (semi-axes 38 % and
33 % of the site, about 1 m/s on the 300-landmark site), odometry at 50 Hz with noise drawn from
the configuration's own [odometry] model, a laser scanner at the front (MOUNT) with a 270°
field of view and a 12 m range taking a scan every 1/8 s, each reflector in view seen with
probability 0.9, its bearing with Gaussian noise of SIGMA, and CLUTTER of the detections
spurious (uniform over the field of view). No ids, no [initial]: the localizer must find the
pose itself. Written to a temporary folder, never committed.

Each command (this installation's `anglestate`, and ``--baseline``, another installation's
executable, the code before the change) runs `anglestate localize --no-ids --truth` in a fresh
process (bench.long_log.measure): status, wall time, events/s (summary.json), peak RSS, the
first pose's time and its position error against the simulated truth, and the position RMSE
over the tracked rows. ``--timeout`` stops a run that takes longer (the baseline's start-up
grows with the map: it enumerates every ordered triple of landmarks).
"""

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..logs import events as ev
from ..runtime import se2
from ..runtime.localizer import LocalizerConfig, OdometryNoise
from ..runtime.triangulation import wrap_angle
from .long_log import measure

DENSITY = 300 / (100.0 * 60.0)
"""Reflectors per m²: the issue's 300 over 100 × 60 m."""
SPACING = 2.0
"""m: no two reflectors nearer than this (reflectors on racks)."""
MOUNT = (0.3, 0.0, 0.0)
FIELD_OF_VIEW = 1.5 * math.pi
RANGE = (0.5, 12.0)
SCAN_EVERY = 0.125
SIGMA = 0.002
SEEN = 0.9
CLUTTER = 0.02
ODOM_RATE = 50.0
CONFIG = LocalizerConfig.from_dict(
    {
        "filter": {"type": "pose", "backend": "c", "bearing_sigma": 1.5 * SIGMA, "latency": 0.0},
        "odometry": {"along": 2e-4, "cross": 1e-4, "heading": 4e-4, "heading_per_second": 1e-5},
        "sensor": {"mount": list(MOUNT), "range": list(RANGE), "field_of_view": FIELD_OF_VIEW},
    }
)
"""The log's own configuration: its noise, mount and view, no [initial]."""


def site(count):
    """(width, height) m of a 5 : 3 site holding ``count`` reflectors at DENSITY."""
    height = math.sqrt(count / DENSITY * 3.0 / 5.0)
    return 5.0 * height / 3.0, height


def landmarks(count, seed=24):
    """(count, 2) reflector positions over the site, at random, at least SPACING apart."""
    rng = np.random.default_rng(seed)
    width, height = site(count)
    xy = np.empty((0, 2))
    while len(xy) < count:
        point = rng.uniform((0.0, 0.0), (width, height))
        if not len(xy) or np.hypot(*(xy - point).T).min() >= SPACING:
            xy = np.vstack([xy, point])
    return xy


def truth(t, count):
    """The true pose(s) at time(s) t: an ellipse about the site's centre, heading along it."""
    width, height = site(count)
    a, b = 0.38 * width, 0.33 * height
    w = 1.0 / (0.5 * (a + b))  # about 1 m/s
    t = np.asarray(t, dtype=float)
    x, y = 0.5 * width + a * np.cos(w * t), 0.5 * height + b * np.sin(w * t)
    return np.stack([x, y, np.arctan2(b * np.cos(w * t), -a * np.sin(w * t))], axis=-1)


def simulate(count, seconds, seed=24):
    """(rows in time order, landmarks, truth times, truth poses) of the site's log."""
    rng = np.random.default_rng(seed)
    xy = landmarks(count, seed)
    noise = OdometryNoise(CONFIG.odometry)
    times = np.arange(0.0, seconds + 1e-9, 1.0 / ODOM_RATE)
    poses = truth(times, count)
    rows = [ev.OdomRow(0.0, 0.0, 0.0, 0.0)]
    for k in range(1, len(times)):
        true = se2.between(poses[k - 1], poses[k])
        covariance = noise.covariance(se2.log(true), times[k] - times[k - 1])
        rows.append(ev.OdomRow(float(times[k]), *map(float, true + rng.multivariate_normal(np.zeros(3), covariance))))
    half = 0.5 * FIELD_OF_VIEW
    for t in np.arange(0.01, seconds, SCAN_EVERY):
        sensor = se2.compose(truth(t, count), np.array(MOUNT))
        offset = xy - sensor[:2]
        bearings = wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - sensor[2])
        distance = np.hypot(*offset.T)
        seen = (np.abs(bearings) <= half) & (distance >= RANGE[0]) & (distance <= RANGE[1])
        seen &= rng.random(len(xy)) < SEEN
        scan = [float(wrap_angle(z + rng.normal(0.0, SIGMA))) for z in bearings[seen]]
        scan += [float(rng.uniform(-half, half)) for _ in range(rng.binomial(len(scan), CLUTTER))]
        rows.extend(ev.BearingRow(float(t), None, z) for z in scan)
    rows.sort(key=lambda r: (r.t, isinstance(r, ev.OdomRow)))
    return rows, xy, times, poses


def write_site(folder, count, seconds, seed=24):
    """EVENTS.csv (no ids), LANDMARKS.csv, TRUTH.csv and CONFIG.toml of the site's log in
    folder; returns (truth times, truth poses)."""
    rows, xy, times, poses = simulate(count, seconds, seed)
    ev.write_events(folder / "EVENTS.csv", rows)
    ev.write_landmarks(folder / "LANDMARKS.csv", range(1, count + 1), xy)
    ev.write_truth(folder / "TRUTH.csv", times, poses)
    lines = []
    for table, keys in CONFIG.to_dict().items():
        if keys is None or table not in ("filter", "odometry", "sensor"):
            continue
        lines.append(f"[{table}]")
        lines += [f"{key} = {_toml(value)}" for key, value in keys.items() if value is not None]
    (folder / "CONFIG.toml").write_text("\n".join(lines) + "\n")
    return times, poses


def _toml(value):
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(repr(float(v)) for v in value) + "]"
    return repr(value)


def first_pose(output, times, poses):
    """(time s, position error m) of the first tracked row of output/trajectory.csv, or None."""
    path = output / "trajectory.csv"
    if not path.exists():
        return None
    index = {round(float(t), 6): k for k, t in enumerate(times)}
    for line in path.read_text().splitlines()[1:]:
        fields = line.split(",")
        if len(fields) > 4 and fields[1] not in ("", "nan"):
            t, x, y = float(fields[0]), float(fields[1]), float(fields[2])
            k = index.get(round(t, 6))
            if k is not None:
                return t, math.hypot(x - poses[k, 0], y - poses[k, 1])
    return None


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m anglestate.bench.no_ids_scale", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--landmarks", default="300", help="comma list of map sizes")
    parser.add_argument("--seconds", type=float, default=60.0, help="the log's length (s)")
    parser.add_argument("--baseline", help="another installation's anglestate executable (the code before)")
    parser.add_argument("--baseline-landmarks", help="comma list of the map sizes the baseline runs (default: all)")
    parser.add_argument("--timeout", type=float, default=600.0, help="s: a run stopped after this long")
    parser.add_argument("--anglestate", default=str(Path(sys.executable).with_name("anglestate")))
    args = parser.parse_args(argv)
    sizes = [int(n) for n in args.landmarks.split(",")]
    baseline_sizes = sizes if args.baseline_landmarks is None else [int(n) for n in args.baseline_landmarks.split(",")]
    print(
        "landmarks | log | command | status | wall (s) | CPU (s) | events/s | peak RSS (MB) | first pose (s) | "
        "its error (m) | position RMSE (m)"
    )
    for count in sizes:
        with tempfile.TemporaryDirectory(prefix="anglestate-no-ids-") as name:
            folder = Path(name)
            times, poses = write_site(folder, count, args.seconds)
            rows = sum(1 for _ in open(folder / "EVENTS.csv"))
            runs = [("this", args.anglestate)]
            if args.baseline and count in baseline_sizes:
                runs.append(("baseline", args.baseline))
            for label, executable in runs:
                output = folder / f"out-{label}"
                extra = ["--no-ids", "--truth", str(folder / "TRUTH.csv")]
                status, wall, cpu, rate, rss = measure(executable, folder, output, extra, args.timeout)
                found = first_pose(output, times, poses) if status in (0, 3) else None
                summary = output / "summary.json"
                rmse = math.nan
                if found is not None and summary.exists():
                    rmse = json.loads(summary.read_text()).get("truth", {}).get("position_rmse_m", math.nan)
                when, error = found if found is not None else (math.nan, math.nan)
                shown = "timeout" if status is None else status
                print(
                    f"{count} | {rows} rows, {args.seconds:g} s | {label} | {shown} | {wall:.1f} | {cpu:.1f} | "
                    f"{rate:.0f} | {rss:.0f} | {when:.2f} | {error:.3f} | {rmse:.3f}",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
