"""`anglestate plan SITE.toml|warehouse [--output DIR]` (issue 26; docs/plan.md)."""

import sys
import time
from pathlib import Path

USAGE = "plan where the reflectors go (the worst-case σ, on Dask)"


def add_arguments(parser, integer):
    parser.add_argument("site", metavar="SITE.toml|warehouse", help="a site file, or an embedded site (warehouse)")
    parser.add_argument(
        "--output", default="plan-out", metavar="DIR", help="folder for layout.csv, report.json, sigma_map.png"
    )
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", help="a dask.distributed scheduler to run on (default: a LocalCluster)"
    )
    parser.add_argument(
        "--workers", type=integer(1, "a positive number of workers"), metavar="N",
        help="LocalCluster worker processes (default: one per core)",
    )  # fmt: skip
    parser.add_argument(
        "--restarts", type=integer(1, "a positive number of starts"), metavar="N",
        help="searches from different starts, one task each (default 4: the greedy and three seeded GRASP starts)",
    )  # fmt: skip
    parser.add_argument(
        "--seed", type=integer(0, "a non-negative integer"), default=0, help="seed of the restarts and the validation"
    )
    parser.add_argument(
        "--runs", type=integer(0, "a non-negative number of runs"), metavar="N",
        help="validation runs (default: [validation] runs of the site; 0: no validation)",
    )  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    parser.set_defaults(func=cmd_plan)


def register(sub, command, integer):
    """The `plan` subcommand on build_parser's subparsers (command: main._command)."""
    add_arguments(command(sub, "plan", USAGE), integer)


class _Progress:
    """One line on stderr per phase, rewritten as its tasks finish."""

    def __init__(self, stream=sys.stderr):
        self.stream, self.label, self.started = stream, None, time.perf_counter()

    def __call__(self, label, done, total):
        if label != self.label and self.label is not None:
            self.stream.write("\n")
        self.label = label
        seconds = time.perf_counter() - self.started
        self.stream.write(f"\r{label}: {done}/{total} tasks ({seconds:.0f} s)")
        self.stream.flush()

    def close(self):
        if self.label is not None:
            self.stream.write("\n")
            self.stream.flush()


def cmd_plan(args):
    from ..plan import engine, planner, report, validation
    from ..plan.site import EMBEDDED, SiteError, embedded_site, load_site
    from .folders import writable_folder

    try:
        embedded = args.site in EMBEDDED and not Path(args.site).exists()
        site = embedded_site(args.site) if embedded else load_site(args.site)
        planner.prepare(site)  # the goal against the candidates, before a cluster starts
    except SiteError as error:
        print(f"anglestate plan: {error}", file=sys.stderr)
        return 2
    folder = writable_folder(args.output)

    if not engine.available():
        sys.exit("anglestate plan: needs dask.distributed; install it with: pip install 'anglestate[plan]'")

    progress = None if args.no_progress else _Progress()
    checked = path = None
    try:
        with engine.connect(args.scheduler, args.workers) as client:
            work = engine.Engine(client, progress)
            result = planner.plan(site, work, restarts=args.restarts or planner.RESTARTS, seed=args.seed)
            runs = site.validation.runs if args.runs is None else args.runs
            if runs:
                checked, path = validation.validate(work, site, result.model, result.layout, runs, args.seed)
            cluster = {"scheduler": args.scheduler or "LocalCluster", "workers": work.workers}
    except OSError as error:
        if not args.scheduler:
            raise
        if progress:
            progress.close()
        print(f"anglestate plan: cannot reach the scheduler {args.scheduler}: {error}", file=sys.stderr)
        return 2
    if progress:
        progress.close()
    files = report.write(folder, result, checked, path, cluster)
    stats = report.floor_stats(result.floor.poses, result.evaluation, result.point_sigma, site.goal.percentile)
    walls = report.floor_stats(
        result.floor.poses, result.walls["evaluation"], result.walls["point_sigma"], site.goal.percentile
    )
    print(f"{site.name}: {len(result.layout)} reflectors of {result.model.count} candidate mounts ({site.source})")
    print(
        f"sigma over {stats['points']} floor points (worst heading): worst {stats['worst_m'] * 1e3:.2f} mm, "
        f"95 % {stats['p95_m'] * 1e3:.2f} mm, median {stats['median_m'] * 1e3:.2f} mm; "
        f"{stats['share_fewer_than_three']:.1%} see fewer than three"
    )
    print(
        f"evenly spaced along the walls: worst {walls['worst_m'] * 1e3:.2f} mm, 95 % {walls['p95_m'] * 1e3:.2f} mm, "
        f"median {walls['median_m'] * 1e3:.2f} mm; {walls['share_fewer_than_three']:.1%} see fewer than three"
    )
    if result.exhaustive:
        ex = result.exhaustive
        print(
            f"exhaustive over {ex['layouts']} layouts: optimum {ex['optimum'][0] * 1e3:.3f} mm, "
            f"planned {ex['planned'][0] * 1e3:.3f} mm ({ex['planned'][0] / ex['optimum'][0]:.4f}x)"
        )
    if checked:
        scan = checked["estimators"]["scan"]
        ekf = checked["estimators"]["angular_ekf"]
        print(
            f"validation ({checked['runs']} runs): one-scan fixes {scan['major_axis_rmse_m'] * 1e3:.2f} mm RMS "
            f"along sigma's axis against sigma {scan['predicted_sigma_rms_m'] * 1e3:.2f} mm "
            f"({scan['major_axis_rmse_over_sigma']:.3f}x); angular-state EKF {ekf['position_rmse_m'] * 1e3:.2f} mm "
            f"RMSE against its PCRLB {ekf['predicted_position_rms_m'] * 1e3:.2f} mm "
            f"({ekf['position_rmse_over_predicted']:.3f}x)"
            + (f", stopped in {len(ekf['stopped'])} runs" if ekf["stopped"] else "")
        )
    print(f"planned in {result.seconds['total']:.1f} s; wrote " + ", ".join(str(f) for f in files))
    return 0
