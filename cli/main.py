"""The `anglestate` command line: simulate, errormap, bench, verify, generate, convert, localize, evaluate, plan."""

import argparse
import json
import math
import sys
from pathlib import Path

from . import convert, evaluate, localize, plan, stdout
from .folders import writable_folder


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``anglestate simulate: error: ...`` and no usage block."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _need_derive(command):
    try:
        from ..derive import generate  # noqa: F401  (sympy, jinja2)
    except ImportError as error:
        sys.exit(
            f"anglestate {command}: needs the derive extra ({error.name} is missing); "
            "install it with: pip install 'anglestate[derive]'"
        )


def cmd_generate(args):
    if args.output:  # before the derive import: a bad path costs nothing
        generate_folder(args.output, write=not args.check)
    _need_derive("generate")
    from ..derive import generate

    root = Path(args.output) if args.output else generate.GENERATED_ROOT
    diff, count, seconds = generate.run(root, check=args.check, jobs=args.jobs, use_cache=not args.no_cache)
    if args.check:
        if diff:
            sys.stdout.write(diff)
            print(f"generated code in {root} is stale; regenerate with: anglestate generate", file=sys.stderr)
            return 1
        print(f"{root}: {count} files up to date ({seconds:.2f} s)")
        return 0
    print(f"{root}: {count} files, {'updated' if diff else 'unchanged'} ({seconds:.2f} s)")
    return 0


def cmd_verify(args):
    """Exit 0 when every row passed, 1 when one failed, 2 when none failed but one could
    not run (casadi missing, say): a check that did not run is not a pass."""
    from ..verify import checks, rows

    print(f"anglestate verify: seed {args.seed} (--seed to vary), {args.samples} samples per check")
    table = checks.run_all(samples=args.samples, seed=args.seed, monte_carlo=args.monte_carlo)
    print(rows.format_table(table))
    failed = [r for r in table if r.passed is False]
    skipped = [r for r in table if r.passed is None]
    if failed:
        print(f"{len(failed)} check(s) failed: {', '.join(r.name for r in failed)}", file=sys.stderr)
    if skipped:
        print(f"{len(skipped)} check(s) could not run: {', '.join(r.name for r in skipped)}", file=sys.stderr)
    return 1 if failed else 2 if skipped else 0


def generate_folder(path, write=True):
    """`generate --output DIR`: DIR must be a folder (created when writing), never a file."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        sys.exit(f"anglestate generate: error: --output {folder} is a file; it must be a folder (of c/ and py/)")
    if write:
        writable_folder(folder)
    return folder


def _speeds(text):
    """--speeds: a comma list of positive finite speeds (m/s); an error names the bad item."""
    speeds = []
    for position, item in enumerate(text.split(","), 1):
        item = item.strip()
        if not item:
            raise argparse.ArgumentTypeError(f"item {position} of {text!r} is empty; expected speeds like 0.25,0.5,1.0")
        try:
            speed = float(item)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{item!r} (item {position}) is not a number; expected a speed in m/s"
            ) from None
        if not (math.isfinite(speed) and speed > 0):
            raise argparse.ArgumentTypeError(f"{item!r} (item {position}): a speed must be positive and finite (m/s)")
        if speed >= 100:
            raise argparse.ArgumentTypeError(f"{item!r} (item {position}): a speed must be below 100 m/s")
        speeds.append(speed)
    return speeds


def _integer(minimum, expected):
    """An argparse type: an integer of at least ``minimum``, else one line saying what was
    ``expected``."""

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


_jobs = _integer(1, "a positive number of processes")
_seed = _integer(0, "a non-negative integer")
_positive_int = _integer(1, "a positive integer")


def _table(metrics):
    """The comparison table: one row per method, then the bound (pcrlb) when there is one,
    with each method's RMSEs over the bound's (``/bound``) and the fraction of scored ticks
    with the run-averaged NEES inside its 95 % band (``in band``)."""
    bound = "pcrlb" in metrics
    header = (
        f"{'method':<16}{'pos RMSE (mm)':>15}{'pos max (mm)':>14}{'head RMSE (mrad)':>18}{'NEES mean':>11}"
        f"{'in band':>9}{'lost':>6}" + (f"{'pos/bound':>11}{'head/bound':>12}" if bound else "")
    )
    rows = [header, "-" * len(header)]
    for method, m in metrics.items():
        if method == "pcrlb":
            continue
        row = (
            f"{method:<16}{m['position_rmse_m'] * 1e3:>15.3f}{m['position_max_m'] * 1e3:>14.3f}"
            f"{m['heading_rmse_rad'] * 1e3:>18.3f}{m['nees_mean']:>11.3g}{m['nees_inside_band']:>9.2f}"
            f"{m['lost_runs']:>6d}"
        )
        if bound:
            row += f"{m['position_rmse_over_pcrlb']:>11.3f}{m['heading_rmse_over_pcrlb']:>12.3f}"
        rows.append(row)
    if bound:
        m = metrics["pcrlb"]
        rows.append(
            f"{'pcrlb':<16}{m['position_rmse_m'] * 1e3:>15.3f}{'':>14}{m['heading_rmse_rad'] * 1e3:>18.3f}"
            f"{'':>11}{'':>9}{'':>6}{1.0:>11.3f}{1.0:>12.3f}"
        )
    return "\n".join(rows)


def _calibration_table(table):
    """The calibration states at the last tick (ExperimentResult.calibration_metrics): per
    method and state the mean estimate ± the filter's σ (RMS over runs), the RMS error over
    the runs, the truth and the augmented bound's σ."""
    bound = table.get("pcrlb", {})
    header = f"{'method':<16}{'state':<16}{'estimate':>11}{'± sigma':>11}{'RMS error':>11}{'truth':>9}{'bound':>11}"
    rows = [header, "-" * len(header)]
    for method, states in table.items():
        if method == "pcrlb":
            continue
        for name, m in states.items():
            shown = f"{bound[name]['sigma']:>11.2e}" if name in bound else ""
            rows.append(
                f"{method:<16}{name:<16}{m['estimate_mean']:>11.5f}{m['sigma']:>11.2e}{m['error_rmse']:>11.2e}"
                f"{m['truth']:>9g}{shown}"
            )
    return "\n".join(rows)


def cmd_simulate(args):
    from ..experiment import comparison, parallel, plots
    from ..experiment.scenario import EMBEDDED, ScenarioError, default_scenario, embedded_scenario, load_scenario

    try:
        if not args.scenario:
            scenario = default_scenario()
        elif args.scenario in EMBEDDED and not Path(args.scenario).exists():
            scenario = embedded_scenario(args.scenario)
        else:
            scenario = load_scenario(args.scenario)
    except ScenarioError as error:
        print(f"anglestate simulate: {error}", file=sys.stderr)
        return 2
    if args.seed is not None:
        import dataclasses

        scenario = dataclasses.replace(scenario, seed=args.seed)
    folder = writable_folder(args.output)
    progress = None if args.no_progress else comparison.progress_bar
    base_speed = scenario.trajectory["speed"]
    jobs = min(args.jobs or parallel.default_jobs(), args.runs)
    results = {}
    with comparison.worker_pool(jobs) as pool:  # one pool for every speed
        for speed in dict.fromkeys([base_speed] + (args.speeds or [])):
            label = f"{scenario.name} at {speed:g} m/s"
            results[speed] = comparison.run_experiment(
                scenario.with_speed(speed), args.runs, progress and progress(label), pool=pool, peers=not args.no_peers
            )
    base = results[base_speed]
    metrics = base.metrics()
    print(f"{scenario.name}: {args.runs} runs at {base_speed:g} m/s ({scenario.source})")
    print(_table(metrics))
    calibration = base.calibration_metrics()
    if calibration:
        print(
            "pcrlb: the posterior Cramer-Rao bound along the truth with the simulator's odometry and bearing noise, "
            "for the pose and the wheel radius errors (the EKFs' augmented state); in band: NEES averaged over the "
            "runs inside its 95 % band"
        )
        print(f"\ncalibration states at the end of the run (mean over {args.runs} runs):")
        print(_calibration_table(calibration))
    else:
        print(
            "pcrlb: the posterior Cramer-Rao bound along the truth with the simulator's odometry and bearing noise "
            "(not its wheel-radius error, which no bound covers); in band: NEES averaged over the runs inside its "
            "95 % band"
        )
    counts = base.counts()
    print(
        f"{counts['landmarks']} landmarks; the visible set changes {counts['visible_set_changes']} times over "
        f"{counts['ticks']} ticks, {counts['ticks_with_at_most_two_visible']} of them with at most two in view"
    )
    summary = {
        "scenario": scenario.name,
        "runs": args.runs,
        "speed_mps": base_speed,
        "source": str(scenario.source),
        "methods": metrics,
        "counts": counts,
        "nees_band_95": list(comparison.nees_band(args.runs)),
        "peers": not args.no_peers,
    }
    files = [
        plots.trajectories(base, folder / "trajectories.png"),
        plots.position_error(base, folder / "position_error.png"),
        plots.nees(base, folder / "nees.png", comparison.nees_band(args.runs)),
    ]
    if calibration:
        summary["calibration"] = calibration
        files.append(plots.calibration(base, folder / "calibration.png"))
    if args.speeds:
        sweep = [(speed, results[speed].metrics()) for speed in args.speeds]
        for speed, m in sweep:
            print(f"\nat {speed:g} m/s")
            print(_table(m))
        summary["speed_sweep"] = [{"speed_mps": speed, "methods": m} for speed, m in sweep]
        files.append(plots.speed_sweep(sweep, folder / "speed_sweep.png"))
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    files.append(folder / "summary.json")
    print("\nwrote " + ", ".join(str(f) for f in files))
    return 0


def cmd_bench(args):
    _need_derive("bench")  # the generate and op-count rows, and casadi's C, need the derive extra
    from .. import bench

    return bench.run(args)


class _Formatter(argparse.HelpFormatter):
    """Help without the subcommands' placeholder line: one line per command."""

    def _format_action(self, action):
        text = super()._format_action(action)
        if isinstance(action, argparse._SubParsersAction):
            text = text.split("\n", 1)[1]
        return text


def _command(sub, name, summary, description=None):
    """A subcommand: ``summary`` is its line in `anglestate --help` (kept to one line)."""
    return sub.add_parser(name, help=summary, description=description or summary)


SUMMARIES = {"verify": "check the generated code against independent references"}
"""Lines of `anglestate --help` for commands whose help is longer than one line there; the
longer help becomes the command's own description (`anglestate verify --help`)."""


def _one_line_summaries(sub):
    for action in sub._choices_actions:
        summary = SUMMARIES.get(action.dest)
        if summary and action.help != summary:
            command = sub.choices[action.dest]
            command.description = command.description or action.help
            action.help = summary


def _version():
    from importlib import metadata

    try:
        return metadata.version("anglestate")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown (not installed)"


def cmd_errormap(args):
    from ..experiment import errormap

    return errormap.run(args)


def build_parser():
    parser = _Parser(
        prog="anglestate",
        formatter_class=_Formatter,
        description="Landmark-bearing localization: generated, verified NumPy and C99 code, and the "
        "angular-state EKF of Font-Llagunes & Batlle (2009) against the pose EKF on simulated runs.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", title="commands")
    sim = _command(
        sub,
        "simulate",
        "the estimators beside their lower bound on Monte Carlo runs",
        "compare naive triangulation, the pose EKF, the angular-state EKF, an iterated EKF, a UKF and "
        "dead reckoning on simulated runs against the posterior Cramer-Rao bound; print a table, write "
        "summary.json and figures",
    )
    sim.add_argument(
        "scenario",
        nargs="?",
        help="an embedded scenario (default, differential, warehouse, camera, bad-start, fast, fast-4hz, "
        "noisy-bearings, self-calibration) or a scenario TOML file "
        "(default: the paper's setting)",
    )
    sim.add_argument("--runs", type=_positive_int, default=20, help="Monte Carlo runs (default 20)")
    sim.add_argument(
        "--output",
        default="simulate-out",
        metavar="DIR",
        help="folder for summary.json and figures (default simulate-out)",
    )
    sim.add_argument(
        "--speeds", type=_speeds, metavar="V1,V2,...", help="also run at these speeds (m/s) and plot RMSE against speed"
    )
    sim.add_argument("--seed", type=_seed, help="override the scenario's seed (a non-negative integer)")
    sim.add_argument(
        "--jobs",
        type=_jobs,
        metavar="N",
        help="processes for the Monte Carlo runs (default: all cores); the results do not depend on it",
    )
    sim.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    sim.add_argument(
        "--no-peers",
        action="store_true",
        help="leave out the peers (iterated EKF and UKF on the pose, rows iekf and ukf): about half the time",
    )
    sim.set_defaults(func=cmd_simulate)
    gen = _command(sub, "generate", "regenerate generated/ from the sympy models in derive/")
    gen.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 with a unified diff when generated/ is stale"
    )
    gen.add_argument("--output", metavar="DIR", help="generate into DIR instead of generated/")
    gen.add_argument(
        "--jobs", type=_positive_int, metavar="N", help="processes that render modules (default: the idle processors)"
    )
    gen.add_argument(
        "--no-cache",
        action="store_true",
        help="neither read nor write the cache ($ANGLESTATE_CACHE_DIR, else $XDG_CACHE_HOME/anglestate, "
        "else ~/.cache/anglestate)",
    )
    gen.set_defaults(func=cmd_generate)
    err = _command(
        sub,
        "errormap",
        "predicted pose-error maps beside Monte Carlo on Pierlot's grid",
        "maps of the predicted pose error (generated covariance and bias) beside Monte Carlo, "
        "on the Pierlot protocol grid",
    )
    from ..experiment import errormap_options

    errormap_options.add_arguments(err)
    err.set_defaults(func=cmd_errormap)
    from .. import bench  # light: imports no numpy

    ben = _command(
        sub,
        "bench",
        "time the generated C and NumPy against plain ToTal; op counts",
        "benchmark the generated C and NumPy against plain ToTal, the filters and code generation",
    )
    bench.add_arguments(ben)
    ben.set_defaults(func=cmd_bench)
    convert.register(sub, _command)
    ver = sub.add_parser(
        "verify",
        help="check the generated code against independent references (exit 1: a check failed, 2: one could not run)",
    )
    ver.add_argument("--samples", type=_positive_int, default=2000, help="random configurations per check")
    ver.add_argument(
        "--monte-carlo",
        type=_positive_int,
        default=1_000_000,
        metavar="N",
        help="noise samples per Monte Carlo configuration",
    )
    ver.add_argument("--seed", type=_seed, default=1, help="random seed (default 1: the same table every run; printed)")
    ver.set_defaults(func=cmd_verify)
    localize.register(sub, _command)
    evaluate.register(sub, _command, _jobs)
    plan.register(sub, _command, _integer)
    _one_line_summaries(sub)
    return parser


def main(argv=None):
    """Run a command; a closed stdout ends its output quietly (the command's own status),
    a stdout that cannot be written is one line and status 2 (cli/stdout.py)."""
    args = build_parser().parse_args(argv)
    try:
        status = args.func(args)
        sys.stdout.flush()
        return status
    except KeyboardInterrupt:
        print(f"\nanglestate {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # a command that was still printing: quiet, 128 + SIGPIPE as a shell reports it
        stdout.silence()
        return 141
    except (stdout.StdoutError, OSError) as error:
        stdout.silence()
        message = error if isinstance(error, stdout.StdoutError) else f"cannot write: {error.strerror or error}"
        print(f"anglestate {args.command}: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
