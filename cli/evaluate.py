"""`anglestate evaluate CASE_DIR... --config CONFIG.toml --output DIR`: one configuration over
several converted logs, one table (issue 27; docs/localize.md, "A fleet").

Each CASE_DIR is a folder as `anglestate convert` writes it (EVENTS.csv, LANDMARKS.csv and,
to be scored, TRUTH.csv). Each is localized by `anglestate localize` itself, into
DIR/<case>/, in a pool of processes (all cores by default); the table is then read from
their summary.json (and, with --smooth, their smoothed.csv), in the cases' order.
"""

import contextlib
import io
import json
import math
import sys
from pathlib import Path

from .folders import writable_folder

USAGE = "one configuration over several converted logs, one table"

CASE_FILES = ("EVENTS.csv", "LANDMARKS.csv")
"""What a case folder must hold (TRUTH.csv is optional: without it a case is not scored)."""


def add_arguments(parser, jobs):
    """evaluate's arguments on ``parser``; ``jobs`` the --jobs type (main._jobs)."""
    parser.add_argument("cases", nargs="+", metavar="CASE_DIR", help="folders as `anglestate convert` writes them")
    parser.add_argument("--config", required=True, metavar="CONFIG.toml", help="the configuration for every case")
    parser.add_argument(
        "--output", required=True, metavar="DIR", help="folder for evaluate.md, evaluate.json and DIR/<case>/"
    )
    parser.add_argument("--filter", choices=("angular", "pose"), help="override [filter] type")
    parser.add_argument("--backend", choices=("auto", "python", "c"), help="override [filter] backend")
    parser.add_argument("--no-ids", action="store_true", help="drop every landmark id (identical reflectors)")
    parser.add_argument("--jobs", type=jobs, metavar="N", help="processes, one case each (default: all cores)")
    parser.add_argument("--smooth", action="store_true", help="localize --smooth: score smoothed.csv too")
    parser.add_argument("--figures", action="store_true", help="write each case's figures too")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(func=cmd_evaluate)


def register(sub, command, jobs):
    """The `evaluate` subcommand on build_parser's subparsers (command: main._command, jobs:
    main._jobs; passed in, so that cli.main and cli.evaluate do not import each other)."""
    add_arguments(command(sub, "evaluate", USAGE), jobs)


def case_problem(folder):
    """Why ``folder`` is not a case folder (one line), or None."""
    folder = Path(folder)
    if not folder.is_dir():
        return "not a folder" if not folder.exists() else "a file, not a folder"
    missing = [name for name in CASE_FILES if not (folder / name).is_file()]
    if missing:
        return f"no {' or '.join(missing)} (a folder as `anglestate convert` writes it)"
    return None


def case_names(folders):
    """The cases' names (their folders' names), or ValueError naming two cases of one name."""
    names = {}
    for folder in folders:
        name = Path(folder).resolve().name
        if name in names:
            raise ValueError(f"{names[name]} and {folder} are both named {name!r}: their outputs would collide")
        names[name] = folder
    return list(names)


def localize_arguments(case, output, args):
    """The `anglestate localize` command line of one case."""
    case = Path(case)
    argv = ["localize", str(case / "EVENTS.csv"), "--landmarks", str(case / "LANDMARKS.csv")]
    argv += ["--config", str(args.config), "--output", str(output), "--no-progress"]
    if (case / "TRUTH.csv").is_file():
        argv += ["--truth", str(case / "TRUTH.csv")]
    for option in ("filter", "backend"):
        if getattr(args, option):
            argv += [f"--{option}", getattr(args, option)]
    argv += ["--no-ids"] * args.no_ids + ["--smooth"] * args.smooth + ["--no-figures"] * (not args.figures)
    return argv


def localize_parser():
    """The parser of `anglestate localize`'s arguments alone."""
    import argparse

    from . import localize

    parser = argparse.ArgumentParser(prog="anglestate localize")
    localize.add_arguments(parser)
    return parser


def run_case(name, case, output, argv, smooth=False):
    """One case localized (`anglestate localize` in this process, its output captured) and
    read back: the table's row, with "error" (localize's message, or the exception that
    escaped it) when it failed."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            args = localize_parser().parse_args(argv[1:])
            status = args.func(args)
        except SystemExit as stop:  # an output folder refused
            status = stop.code if isinstance(stop.code, int) else 2
            if not isinstance(stop.code, int):
                print(stop.code, file=sys.stderr)
        except Exception as error:  # localize's own failure (a bug there): this case's row, not the fleet's end
            status = 2
            print(f"anglestate localize: {case}: uncaught {type(error).__name__}: {error}", file=sys.stderr)
    if status != 0:
        lines = err.getvalue().strip().splitlines() or [f"localize exited with status {status}"]
        return {"case": name, "folder": str(case), "error": lines[-1]}
    return case_row(name, case, Path(output), smooth)


def case_row(name, case, output, smooth=False):
    """The row of a localized case from output/summary.json: scores (with TRUTH.csv), losses,
    starts, the first pose (its time, and its error with TRUTH.csv), the odometry delay and
    the calibration estimates; with ``smooth`` the smoothed trajectory's scores too
    (summary.json's "smoothed_truth", else output/smoothed.csv scored here)."""
    from ..logs import events as ev

    summary = json.loads((output / "summary.json").read_text(encoding="utf-8"))
    truth = summary.get("truth", {})
    row = {
        "case": name,
        "folder": str(case),
        "filter": summary["filter"],
        "ids": summary["ids"],
        "odometry_delay": summary.get("odometry_delay"),
        "log_likelihood": summary.get("log_likelihood"),
        "lost": summary["counts"]["lost"],
        "starts": summary["counts"]["initializations"],
        "first_pose_after_s": summary.get("first_pose_after_s"),
        "calibration": summary.get("calibration"),
        "bearing_noise": summary.get("bearing_noise"),
        "bearing_span": summary.get("bearing_span"),
        **{key: truth.get(key) for key in SCORES},
    }
    if "delay_search" in summary:
        row["delay_search"] = summary["delay_search"]["candidates"]
    truth_file = Path(case) / "TRUTH.csv"
    if truth_file.is_file():
        truth_t, truth_poses = ev.read_truth(truth_file)
        row["first_pose_error_m"] = _first_pose_error(output / "trajectory.csv", truth_t, truth_poses)
        if smooth:
            metrics = summary.get("smoothed_truth") or _scores(output / "smoothed.csv", truth_t, truth_poses)
            row["smoothed"] = {key: metrics.get(key) for key in SCORES}
    return row


SCORES = ("position_rmse_m", "position_max_m", "heading_rmse_rad", "nees_inside_95", "compared_rows")
"""The scores of summary.json's "truth" that the table keeps."""


def _trajectory(path):
    """trajectory.csv (or smoothed.csv) as the localizer's trajectory rows."""
    from ..logs import events as ev

    t, poses, covariances, modes = ev.read_trajectory(path)
    return [
        (time, pose if mode == "tracking" else None, covariance if mode == "tracking" else None, mode)
        for time, pose, covariance, mode in zip(t, poses, covariances, modes)
    ]


def _scores(path, truth_t, truth_poses):
    from ..runtime.localizer import errors_against_truth

    return errors_against_truth(_trajectory(path), truth_t, truth_poses)[0]


def _first_pose_error(path, truth_t, truth_poses):
    """m: the first tracked pose's distance from the truth (None: none within its span)."""
    from ..runtime.localizer import errors_against_truth

    first = next((row for row in _trajectory(path) if row[1] is not None and truth_t[0] <= row[0]), None)
    if first is None:
        return None
    _, compared = errors_against_truth([first], truth_t, truth_poses)
    return None if compared is None else math.hypot(*map(float, compared[1][0, :2]))


def _number(value, digits):
    return "–" if value is None else f"{value:.{digits}f}"


def _bearing_noise_cell(noise):
    """The estimate ± sd of the bearing noise from the innovations, or its 95 % bound when
    the estimate is within 2 sd of zero or at the search's floor (runtime/localizer/noise.py);
    "–" without one."""
    if noise is None:
        return "–"
    sd = noise["sigma_sd"]
    if sd is not None and noise["sigma"] > 2.0 * sd:
        return f"{noise['sigma']:.4f} ± {sd:.4f}"
    return f"< {noise['sigma_upper_95']:.4f}"


def markdown_table(rows):
    """The markdown table of the rows (one per case, "–" where a score is missing)."""
    smoothed = any("smoothed" in row for row in rows)
    header = ["case", "filter", "ids", "delay (s)", "position RMSE (m)", "max (m)", "heading RMSE (rad)"]
    header += ["NEES in band", "lost", "starts", "first pose (s, m off)"]
    header += ["smoothed RMSE (m)"] * smoothed + ["bearing σ (rad)", "calibration"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['case']} | " + " | ".join(["–"] * (len(header) - 2)) + f" | error: {row['error']} |")
            continue
        band = row["nees_inside_95"]
        first = f"{_number(row['first_pose_after_s'], 1)}, {_number(row.get('first_pose_error_m'), 2)}"
        cells = [
            row["case"],
            row["filter"],
            "yes" if row["ids"] else "no",
            _number(row["odometry_delay"], 2),
            _number(row["position_rmse_m"], 3),
            _number(row["position_max_m"], 3),
            _number(row["heading_rmse_rad"], 3),
            "–" if band is None else f"{100 * band:.0f} %",
            str(row["lost"]),
            str(row["starts"]),
            first,
        ]
        if smoothed:
            cells.append(_number(row.get("smoothed", {}).get("position_rmse_m"), 3))
        cells.append(_bearing_noise_cell(row.get("bearing_noise")))
        calibration = row.get("calibration") or {}
        cells.append(", ".join(f"{k} {v:.3f} ± {s:.3f}" for k, (v, s) in calibration.items()) or "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def cmd_evaluate(args):
    from ..experiment import parallel
    from ..logs import events as ev
    from ..runtime import localizer as lz

    problems = [(case, case_problem(case)) for case in args.cases]
    problems = [(case, problem) for case, problem in problems if problem]
    if problems:
        case, problem = problems[0]
        print(f"anglestate evaluate: {case}: {problem}", file=sys.stderr)
        return 2
    try:
        names = case_names(args.cases)
        lz.LocalizerConfig.from_toml(args.config)
    except (ValueError, lz.ConfigError) as error:
        print(f"anglestate evaluate: {error}", file=sys.stderr)
        return 2
    folder = writable_folder(args.output)
    work = [
        (name, case, folder / name, localize_arguments(case, folder / name, args), args.smooth)
        for name, case in zip(names, args.cases)
    ]
    progress = None
    if not args.no_progress:
        from ..experiment.comparison import progress_bar

        progress = progress_bar(f"evaluate {len(work)} cases")
    jobs = min(args.jobs or parallel.default_jobs(), len(work))
    rows = [None] * len(work)
    with parallel.pool(jobs) as pool:
        if pool is None:
            for k, item in enumerate(work):
                rows[k] = run_case(*item)
                if progress:
                    progress(k + 1, len(work))
        else:
            import concurrent.futures

            futures = {pool.submit(run_case, *item): k for k, item in enumerate(work)}
            for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
                rows[futures[future]] = future.result()
                if progress:
                    progress(done, len(work))
    table = markdown_table(rows)
    (folder / "evaluate.md").write_text(table + "\n", encoding="utf-8")
    report = {"config": str(args.config), "filter": args.filter, "ids": not args.no_ids, "cases": rows}
    ev.write_summary(folder / "evaluate.json", report)
    print(table)
    failed = [row for row in rows if "error" in row]
    for row in failed:
        print(f"anglestate evaluate: {row['folder']}: {row['error']}", file=sys.stderr)
    print(f"wrote {folder / 'evaluate.md'}, {folder / 'evaluate.json'} and {len(rows) - len(failed)} case folder(s)")
    return 2 if failed else 0
