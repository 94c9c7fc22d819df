"""`anglestate localize EVENTS.csv --landmarks LANDMARKS.csv [--config CONFIG.toml]
[--truth TRUTH.csv] --output DIR [--smooth]` (issues #13, #27; docs/localize.md)."""

import sys
import time
from pathlib import Path

from .stdout import say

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


OUTPUTS = ("trajectory.csv", "smoothed.csv", "summary.json", "trajectory.png", "error.png")

PARALLEL_BYTES = 4 << 20
"""EVENTS.csv above this size (about 100 k rows) is read, and its trajectory formatted, by
two more processes beside the localizer (docs/localize.md, "Memory and time")."""


def _size(path):
    """The file's size in bytes (0 when it cannot be read: the reader then says why)."""
    try:
        return Path(path).stat().st_size
    except OSError:
        return 0


"""Every file `localize` writes in DIR: the ones a run does not write are removed from DIR
(a figure of a previous run beside this run's trajectory would be wrong)."""

NOT_TRACKED = 3
"""Exit status of a run that did not track its log ([verdict]; errors are 2)."""


def _fail(message):
    print(f"anglestate localize: {message}", file=sys.stderr)
    return 2


def _after_progress(progress, message):
    if progress is not None:
        sys.stderr.write("\n")
    return message


def cmd_localize(args):
    from ..logs import events as ev
    from ..runtime import localizer as lz
    from ..runtime.cbuild import CBuildError
    from ..runtime.localizer.delay import DelaySearchError, search_delay
    from .outputs import OutputError, Staging, check_folder

    try:
        folder = check_folder(args.output, (args.events, args.landmarks, args.config, args.truth))
        ids, xy = ev.read_landmarks(args.landmarks)
        config = lz.LocalizerConfig.from_toml(args.config) if args.config else lz.LocalizerConfig()
        truth = ev.read_truth(args.truth) if args.truth else None
    except (ev.LogFormatError, lz.ConfigError, OutputError) as error:
        return _fail(error)
    changes = {"filter": {key: value for key, value in (("type", args.filter), ("backend", args.backend)) if value}}
    if args.no_initial:
        changes["initial"] = None
    config = config.updated(changes)
    delays = config.odometry.delay_search
    # a log of more than PARALLEL_BYTES is read and its trajectory written by two more processes
    # (their start-up, ~0.4 s for the reader, is more than they save on a shorter one)
    parallel = _size(args.events) > PARALLEL_BYTES
    rows = ev.iter_events(args.events, runs=True, worker=parallel)  # odom rows in runs
    if args.no_ids:
        rows = (r._replace(landmark=None) if type(r) is ev.BearingRow else r for r in rows)
    progress, total = None, 0 if args.no_progress else ev.count_lines(args.events)
    if total > 20000 or (delays and not args.no_progress):
        from ..experiment.comparison import progress_bar

        progress = progress_bar(f"localize {Path(args.events).name}" + (f", {len(delays)} delays" if delays else ""))
    # scoring, figures, the smoother and the delay search take the whole trajectory (or log)
    kept = truth is not None or not args.no_figures or args.smooth or bool(delays)
    search = smoothed = smoothing = None
    try:
        with Staging(folder, OUTPUTS) as staged:
            with ev.TrajectoryWriter(staged.path("trajectory.csv"), worker=parallel and not kept) as writer:
                try:
                    if delays:
                        rows = list(rows)  # each candidate delay is a run of the whole log
                        try:
                            search = search_delay(xy, ids, config, rows, progress=progress, smooth=args.smooth)
                        except (DelaySearchError, ValueError, ArithmeticError) as error:  # a bad row, a refusal
                            return _fail(_after_progress(progress, f"{args.events}: {error}"))
                        localizer, rate = search.localizer, search.chosen.events_per_second
                    else:
                        sink, sink_rows = (None, None) if kept else (writer.write_floats, writer.write_rows)
                        localizer = lz.Localizer(xy, ids, config, sink=sink, sink_rows=sink_rows, smooth=args.smooth)
                except CBuildError as error:
                    return _fail(_after_progress(progress, error))
                except ev.LogFormatError as error:  # names the file
                    return _fail(_after_progress(progress, error))
                except ValueError as error:  # the filter at the [initial] pose on this map refused
                    where = f"{args.config}'s [initial]" if config.initial is not None and args.config else "start-up"
                    return _fail(_after_progress(progress, f"{args.landmarks} with {where}: {error}"))
                if search is None:
                    try:
                        rate = lz.run(localizer, rows, progress, total)
                    except ev.LogFormatError as error:  # names the file
                        return _fail(_after_progress(progress, error))
                    except (ValueError, ArithmeticError, CBuildError) as error:  # LocalizerError: a bad row
                        return _fail(_after_progress(progress, f"{args.events}: {error}"))
                for row in localizer.trajectory:
                    writer.write(*row)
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
                ev.write_trajectory(staged.path("smoothed.csv"), smoothed)
            counts = localizer.counts
            tracked, largest = localizer.recorder.tracked_rows, localizer.queue.largest_bearing
            verdict = lz.verdict(counts, tracked, largest, config.verdict)
            summary = {
                "events": str(args.events),
                "landmarks": str(args.landmarks),
                "config": args.config,
                "filter": config.filter.type,
                "ids": not args.no_ids,
                "initial": config.initial is not None,
                "rows": counts["odom_rows"] + counts["bearing_rows"],
                "events_per_second": rate,
                "odometry_delay": config.odometry.delay if search is None else search.delay,
                **({} if search is None else {"delay_search": search.summary()}),
                **localizer.summary(),
                "verdict": verdict,
            }
            if smoothing is not None:
                summary["smoothing"] = smoothing
            compared = None
            if truth is not None:
                summary["truth"], compared = lz.errors_against_truth(localizer.trajectory, *truth, summary=summary)
                if smoothed is not None:
                    summary["smoothed_truth"], _ = lz.errors_against_truth(smoothed, *truth)
            ev.write_summary(staged.path("summary.json"), summary)
            if not args.no_figures:
                _figures(staged.root, localizer.trajectory, xy, truth, compared)
            files = staged.commit()
    except (OutputError, OSError) as error:
        return _fail(error if isinstance(error, OutputError) else f"cannot write to {folder}: {error.strerror}")
    lines = [
        f"{config.filter.type}: {counts['odom_rows']} odom rows, {counts['bearing_rows']} detections "
        f"({counts['accepted']} accepted, {counts['gated']} gated, {counts['associated']} associated, "
        f"{counts['ambiguous']} ambiguous, {counts['rejected']} rejected, {counts['refused']} refused), "
        f"{counts['initializations']} start(s), {counts['suspicions']} suspicion(s), {counts['lost']} lost; "
        f"{rate:.0f} events/s"
    ]
    if search is not None:
        scores = ", ".join(f"{c.delay:g} s {c.log_likelihood:.1f}" for c in search.candidates)
        lines.append(f"odometry delay {search.delay:g} s, the highest log-likelihood of {scores}")
    noise = summary.get("bearing_noise")
    if noise is not None:
        lines.append(f"bearing noise from the innovations: {bearing_noise_text(noise)}")
    span = summary.get("bearing_span")
    if span is not None:
        lines.append(f"bearings seen: {bearing_span_text(span)}")
    if smoothing is not None:
        lines.append(
            f"smoothed: {smoothing['entries']} steps in {smoothing['segments']} track(s), "
            f"{smoothing['recorded_bytes'] / 1e6:.1f} MB recorded, {smoothing['seconds']:.1f} s"
        )
    for key, label in (("truth", "position RMSE"), ("smoothed_truth", "smoothed position RMSE")):
        m = summary.get(key)
        if m is not None and "position_rmse_m" in m:
            lines.append(
                f"{label} {m['position_rmse_m']:.4f} m (max {m['position_max_m']:.3f}), heading RMSE "
                f"{m['heading_rmse_rad']:.4f} rad, NEES mean {m['nees_mean']:.2f}, inside its 95 % band "
                f"{100 * m['nees_inside_95']:.1f} % of {m['compared_rows']} rows"
                + (f"; false losses {m['false_losses']}" if "false_losses" in m else "")
            )
    lines.append("wrote " + ", ".join(str(f) for f in files))
    if staged.removed:
        lines.append("removed a previous run's " + ", ".join(str(f) for f in staged.removed))
    say(lines)
    if not verdict["passed"]:
        print(f"anglestate localize: not tracked: {verdict['reason']}", file=sys.stderr)
        return NOT_TRACKED
    return 0


def _figures(folder, trajectory, xy, truth, compared):
    try:
        from ..experiment import localize_plots
    except ImportError:
        return
    if localize_plots.available():
        localize_plots.figures(folder, trajectory, xy, truth, compared)


def bearing_span_text(span):
    """summary.json's "bearing_span" in words (runtime/localizer/view.py)."""
    low, high = span["quantiles"]
    text = f"{span['min']:.3f} to {span['max']:.3f} rad, 99 % from {low:.3f} to {high:.3f}"
    if span["configured"] is None:
        return text + " (a full circle configured)"
    text += f", against the configured view ±{span['configured'][1]:.3f}"
    notes = []
    if span["outside"]:
        past = max(-span["min"], span["max"]) - span["configured"][1]
        notes.append(f"{span['outside']} beyond it (up to {past:.3f} rad past its edge)")
    for side in span["narrower"]:
        part = span["unseen"][0 if side == "right" else 1]
        notes.append(f"none in its {side} {part:.3f} rad: the sensor sees less there than configured")
    return text + ("; " + "; ".join(notes) if notes else "")


def bearing_noise_text(noise):
    """summary.json's "bearing_noise" in words (runtime/localizer/noise.py)."""
    sigma, sd = noise["sigma"], noise["sigma_sd"]
    if sigma > 0.0:
        shown = f"σ {sigma:.4f}" + (f" ± {sd:.4f}" if sd is not None else "")
    else:
        shown = "σ at the search's floor"
    scale, scale_sd = noise["prior_scale"], noise["prior_scale_sd"]
    scale_text = f"{scale:.2f}" + (f" ± {scale_sd:.2f}" if scale_sd is not None else "")
    return (
        f"{shown} rad (below {noise['sigma_upper_95']:.4f} at 95 %; configured {noise['configured_sigma']:g}), "
        f"the filter's predicted bearing variance scaled by {scale_text}, over {noise['detections']} fused detections"
    )
