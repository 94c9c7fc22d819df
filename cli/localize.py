"""`anglestate localize EVENTS.csv --landmarks LANDMARKS.csv [--config CONFIG.toml]
[--truth TRUTH.csv] --output DIR [--smooth]` (issues #13, #27; docs/localize.md)."""

import sys
import time
from pathlib import Path

from .folders import writable_folder

USAGE = "localize a log of odometry and bearings on a map of reflectors"


def add_arguments(parser):
    parser.add_argument("events", metavar="EVENTS.csv", help="odometry and detection rows (t,odom,... / t,bearing,...)")
    parser.add_argument("--landmarks", required=True, metavar="LANDMARKS.csv", help="the map: rows id,x,y (m)")
    parser.add_argument(
        "--config", metavar="CONFIG.toml", help="filter, odometry, sensor, [initial]; defaults otherwise"
    )
    parser.add_argument("--truth", metavar="TRUTH.csv", help="ground truth rows t,x,y,psi: errors and NEES")
    parser.add_argument(
        "--output", required=True, metavar="DIR", help="folder for trajectory.csv, summary.json, figures"
    )
    parser.add_argument("--filter", choices=("angular", "pose"), help="override [filter] type")
    parser.add_argument(
        "--backend",
        choices=("auto", "python", "c"),
        help="override [filter] backend (c: the C filters, built once; auto: c when it builds, else python)",
    )
    parser.add_argument("--no-ids", action="store_true", help="drop every landmark id (identical reflectors)")
    parser.add_argument("--no-initial", action="store_true", help="ignore the [initial] table (start-up)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--no-figures", action="store_true", help="write no figures")
    parser.add_argument(
        "--smooth",
        action="store_true",
        help="also write smoothed.csv: a fixed-interval (Rauch-Tung-Striebel) smoother over the whole log",
    )
    parser.set_defaults(func=cmd_localize)


def register(sub, command):
    """The `localize` subcommand on build_parser's subparsers (command: main._command)."""
    add_arguments(command(sub, "localize", USAGE))


def cmd_localize(args):
    from ..logs import events as ev
    from ..runtime import localizer as lz
    from ..runtime.cbuild import CBuildError

    try:
        ids, xy = ev.read_landmarks(args.landmarks)
        config = lz.LocalizerConfig.from_toml(args.config) if args.config else lz.LocalizerConfig()
        rows = ev.read_events(args.events)
        truth = ev.read_truth(args.truth) if args.truth else None
    except (ev.LogFormatError, lz.ConfigError) as error:
        print(f"anglestate localize: {error}", file=sys.stderr)
        return 2
    changes = {"filter": {key: value for key, value in (("type", args.filter), ("backend", args.backend)) if value}}
    if args.no_initial:
        changes["initial"] = None
    config = config.updated(changes)
    if args.no_ids:
        rows = [r._replace(landmark=None) if type(r) is ev.BearingRow else r for r in rows]
    folder = writable_folder(args.output)
    try:
        localizer = lz.Localizer(xy, ids, config, smooth=args.smooth)
    except (ValueError, CBuildError) as error:  # the filter at the [initial] pose refused, or no C backend
        print(f"anglestate localize: {args.config or 'the default configuration'}: {error}", file=sys.stderr)
        return 2
    progress = None
    if not args.no_progress and len(rows) > 20000:
        from ..experiment.comparison import progress_bar

        progress = progress_bar(f"localize {Path(args.events).name}")
    try:
        rate = lz.run(localizer, rows, progress)
    except (lz.LocalizerError, CBuildError) as error:
        if progress is not None:
            sys.stderr.write("\n")
        print(f"anglestate localize: {args.events}: {error}", file=sys.stderr)
        return 2
    ev.write_trajectory(folder / "trajectory.csv", localizer.trajectory)
    files = [folder / "trajectory.csv", folder / "summary.json"]
    smoothed = smoothing = None
    if args.smooth:
        started = time.perf_counter()
        smoothed = localizer.smoothed()
        log = localizer.smoothing.log
        smoothing = {
            "entries": len(log),
            "segments": log.segments,
            "detections": len(log.entry),
            "recorded_bytes": log.nbytes,
            "seconds": time.perf_counter() - started,
        }
        ev.write_trajectory(folder / "smoothed.csv", smoothed)
        files.insert(1, folder / "smoothed.csv")
    summary = {
        "events": str(args.events),
        "landmarks": str(args.landmarks),
        "config": args.config,
        "filter": config.filter.type,
        "ids": not args.no_ids,
        "initial": config.initial is not None,
        "rows": len(rows),
        "events_per_second": rate,
        **localizer.summary(),
    }
    if smoothing is not None:
        summary["smoothing"] = smoothing
    compared = None
    if truth is not None:
        summary["truth"], compared = lz.errors_against_truth(localizer.trajectory, *truth)
        if smoothed is not None:
            summary["smoothed_truth"], _ = lz.errors_against_truth(smoothed, *truth)
    ev.write_summary(folder / "summary.json", summary)
    if not args.no_figures:
        try:
            from ..experiment import localize_plots
        except ImportError:
            localize_plots = None
        if localize_plots is not None and localize_plots.available():
            files += localize_plots.figures(folder, localizer.trajectory, xy, truth, compared)
    counts = localizer.counts
    line = (
        f"{config.filter.type}: {counts['odom_rows']} odom rows, {counts['bearing_rows']} detections "
        f"({counts['accepted']} accepted, {counts['gated']} gated, {counts['associated']} associated, "
        f"{counts['ambiguous']} ambiguous, {counts['rejected']} rejected), {counts['initializations']} start(s), "
        f"{counts['lost']} lost; {rate:.0f} events/s"
    )
    print(line)
    if smoothing is not None:
        print(
            f"smoothed: {smoothing['entries']} steps in {smoothing['segments']} track(s), "
            f"{smoothing['recorded_bytes'] / 1e6:.1f} MB recorded, {smoothing['seconds']:.1f} s"
        )
    for key, label in (("truth", "position RMSE"), ("smoothed_truth", "smoothed position RMSE")):
        m = summary.get(key)
        if m is not None and "position_rmse_m" in m:
            print(
                f"{label} {m['position_rmse_m']:.4f} m (max {m['position_max_m']:.3f}), heading RMSE "
                f"{m['heading_rmse_rad']:.4f} rad, NEES mean {m['nees_mean']:.2f}, inside its 95 % band "
                f"{100 * m['nees_inside_95']:.1f} % of {m['compared_rows']} rows"
            )
    print("wrote " + ", ".join(str(f) for f in files))
    return 0
