"""`anglestate bench [--quick] [--output FILE.json]`: the benchmark suite.

Groups (``--only`` picks some):
  c        C, Pierlot layout with heading: generated anglestate_triangulate(_with_jacobian)
           and the unchecked kernels against the plain C ToTal, casadi's C of the same
           model; -O2 and -O3 -march=native (bench/c/harness.c, timed inside C).
  numpy    runtime triangulate, triangulate_with_jacobian, pose_covariance against a plain
           NumPy ToTal chunked and in place as the runtime is (bench/numpy_total.py; the
           whole-batch ToTal beside it), and the peak memory of each call.
  filters  Python predict + update per step of both filters, backend python, c and the
           default, n = 3 and 8, beside filterpy's EKF on each filter's model (Python
           against Python) and the hand-written filters of 6395f2f (C against C).
  localize runtime.Localizer over a MRCLAM-sized simulated log, both filters, backend
           python and c, each beside the same filter's calls alone.
  smooth   the same log's fixed-interval smoother: the localizer recording its steps and
           the RTS pass beside the localizer alone, GTSAM's batch over the same steps (the
           smooth-peer extra); their RMSE, bytes per entry, peak memory.
  simulate `anglestate simulate` (the README's main job) as a command, beside --jobs 1.
  plan     `anglestate plan`'s planner on the embedded warehouse (a small room with --quick)
           on a LocalCluster of 2 workers, beside 1.
  generate `anglestate generate --check` as a command, cold and warm, beside the generator of
           4487cff (before the cache, issue 17); the cold run in process.
  ops      op counts per generated function before/after CSE; casadi's and SymForce's.

Every timing group runs its baseline and candidates alternately in one process.
"""

import argparse
import contextlib
import functools
import importlib.util
import math
import platform
import statistics
import sys
import tempfile
import time
import tracemalloc

import numpy as np

from . import c_bench, inputs, numpy_total, ops
from .options import GROUPS, OutputError, add_arguments, check_output_file
from .timing import Row, alternate, constant_row, format_table, rows_from_samples, write_json

SIZES = {
    # elements / steps / passes for the full run and for --quick
    "full": dict(
        c_n=1_000_000,
        c_passes=11,
        c_flags=("O2", "O3-native"),
        numpy_n=1_000_000,
        numpy_rounds=11,
        py_steps=1000,
        py_rounds=5,
        cfilter_steps=200_000,
        cfilter_passes=11,
        generate_rounds=9,
        memory_n=1_000_000,
        localize_seconds=887.0,
        localize_rounds=3,
        simulate_rounds=3,
        simulate_arguments=[],
        plan_site="warehouse",
        plan_rounds=3,
    ),
    "quick": dict(
        c_n=100_000,
        c_passes=5,
        c_flags=("O2", "O3-native"),
        numpy_n=100_000,
        numpy_rounds=3,
        py_steps=150,
        py_rounds=3,
        cfilter_steps=20_000,
        cfilter_passes=5,
        generate_rounds=1,
        memory_n=1_000_000,
        localize_seconds=60.0,
        localize_rounds=1,
        simulate_rounds=1,
        simulate_arguments=["--runs", "2"],
        plan_site="room",
        plan_rounds=1,
    ),
}

MEMORY_METHOD = (
    "tracemalloc peak during one call, inputs allocated before (NumPy reports "
    "its array buffers to tracemalloc); MB = 1e6 bytes"
)


def run(args):
    """Run the suite for parsed arguments; print the table; return the exit status."""
    if args.output:  # before any timing: a bad path fails now, not after the whole run
        try:
            check_output_file(args.output)
        except OutputError as error:
            print(f"anglestate bench: error: {error}", file=sys.stderr)
            return 2
    sizes = dict(SIZES["quick" if args.quick else "full"])
    sizes.update(getattr(args, "sizes", None) or {})
    rows, meta = run_suite(
        sizes,
        getattr(args, "only", GROUPS),
        quick=args.quick,
        progress=lambda text: print(text, file=sys.stderr, flush=True),
    )
    print(format_table(rows))
    if args.output:
        write_json(args.output, rows, meta)
        print(f"wrote {args.output}")
    missed = [r.name for r in rows if r.goal_met is False]
    if missed:
        print(f"goals missed: {', '.join(missed)}", file=sys.stderr)
    return 0


def main(argv=None):
    parser = add_arguments(
        argparse.ArgumentParser(prog="python -m anglestate.bench", description=__doc__.splitlines()[0])
    )
    return run(parser.parse_args(argv))


def _meta(sizes, quick):
    return {
        "quick": quick,
        "sizes": {k: list(v) if isinstance(v, tuple) else v for k, v in sizes.items()},
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "platform": platform.platform(),
        "machine": platform.machine(),
        "compiler": c_bench.compiler_version(),
        "memory": MEMORY_METHOD,
        "time": "medians over alternating rounds; C timed with clock_gettime inside C",
    }


def run_suite(sizes, groups=GROUPS, quick=False, progress=None):
    """(rows, meta) for the selected groups."""
    progress = progress or (lambda text: None)
    rows = []
    for group in GROUPS:
        if group not in groups:
            continue
        progress(f"bench: {group}")
        start = time.perf_counter()
        rows.extend(GROUP_FUNCTIONS[group](sizes))
        progress(f"bench: {group} done ({time.perf_counter() - start:.1f} s)")
    return rows, _meta(sizes, quick)


# ---- groups -----------------------------------------------------------------------------


def _skipped(name, reason):
    return Row(name, "-", float("nan"), float("nan"), float("nan"), note=f"skipped: {reason}")


def bench_c(sizes):
    try:
        c_bench.compiler()
    except c_bench.Unavailable as error:
        reason = f"needs a C compiler: {error} (install gcc, or set CC)"
        return [_skipped("C triangulation", reason), _skipped("C filter", reason)]
    bearings, landmarks, _ = inputs.pierlot_inputs(sizes["c_n"])
    runs = c_bench.filter_runs(sizes["cfilter_steps"])
    rows = []
    with tempfile.TemporaryDirectory(prefix="anglestate-bench-") as folder:
        for label in sizes["c_flags"]:
            executable = c_bench.build(folder, c_bench.FLAG_SETS[label])
            rows.extend(c_bench.triangulation_rows(executable, label, bearings, landmarks, sizes["c_passes"]))
            rows.extend(c_bench.filter_rows(executable, label, runs, sizes["cfilter_passes"]))
    return rows


def _peak_mb(function):
    tracemalloc.start()
    try:
        function()
        return tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


def bench_numpy(sizes):
    from .. import runtime

    bearings, landmarks, _ = inputs.pierlot_inputs(sizes["numpy_n"])
    candidates = [
        ("total_numpy_chunked", lambda: numpy_total.total_numpy_chunked(bearings, landmarks)),
        ("total_numpy", lambda: numpy_total.total_numpy(bearings, landmarks)),
        ("triangulate", lambda: runtime.triangulate(bearings, landmarks)),
        ("triangulate_with_jacobian", lambda: runtime.triangulate_with_jacobian(bearings, landmarks)),
        ("pose_covariance", lambda: runtime.pose_covariance(bearings, landmarks, 1e-3)),
    ]
    n = len(bearings)
    samples = alternate(candidates, sizes["numpy_rounds"], scale=1e9 / n)
    rows = rows_from_samples(
        samples,
        "ns/elem",
        baseline="total_numpy_chunked",
        prefix="numpy ",
        goals={"triangulate": "ratio <= 1.0", "triangulate_with_jacobian": "ratio <= 2.0"},
        notes={
            "total_numpy_chunked": "plain NumPy ToTal in chunks of 8192 rows, in place in a reused workspace,"
            " as the runtime evaluates its kernels (bench/numpy_total.py): the baseline",
            "total_numpy": "the same ToTal on the whole batch at once (10^6-row temporaries)",
            "triangulate": "anglestate.runtime.triangulate (validation, chunks, NaN rows)",
        },
    )
    memory_n = sizes["memory_n"]
    if memory_n != n:
        bearings, landmarks, _ = inputs.pierlot_inputs(memory_n)
    peaks = {}
    for name, _ in candidates:
        function = dict(candidates)[name]
        peaks[name] = _peak_mb(function)
    for name, peak in peaks.items():
        goal = "median < 300" if name == "triangulate" else None
        rows.append(
            constant_row(
                f"numpy {name} peak memory",
                "MB",
                peak,
                ratio=peak / peaks["total_numpy_chunked"],
                baseline="numpy total_numpy_chunked peak memory",
                goal=goal,
                note=f"{memory_n} elements; {MEMORY_METHOD}",
            )
        )
    return rows


def _peak_bytes(function):
    tracemalloc.start()
    try:
        function()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _c_backend():
    """None when the filters' C backend (runtime/cbuild.py) builds and loads here, else
    why not (the backend="c" rows are then skipped)."""
    from ..runtime import cbuild

    try:
        cbuild.library()  # built (or found in the cache) before any timing
    except cbuild.CBuildError as error:
        return str(error).splitlines()[0]
    return None


FILTERPY = {
    "PoseEKF": "filterpy ExtendedKalmanFilter, pose model",
    "AngularStateEKF": "filterpy ExtendedKalmanFilter, angular-state model",
}
"""The filterpy anchor of each filter's n = 3 rows (bench/filter_anchors.py)."""


def _filter_candidates(filters, label, run, run8, c_ok):
    """(name, callable) for both filters of the module ``filters`` on run (n = 3) and run8
    (n = 8, mount), backend python and, when c_ok, c; names end in ``label``."""
    candidates = []
    for cls in (filters.PoseEKF, filters.AngularStateEKF):
        backends = ("python", "c") if c_ok else ("python",)
        for backend in backends:
            make = functools.partial(cls, backend=backend)
            suffix = "" if backend == "python" else " (backend c)"
            candidates.append((f"{cls.__name__} predict+update{suffix}{label}", lambda m=make: run.run(m)))
            candidates.append(
                (f"{cls.__name__} predict+update, n = 8, mount{suffix}{label}", lambda m=make: run8.run(m))
            )
    return candidates


def _default_candidates(filters, run):
    """(name, callable) for both filters built without a backend argument (the default,
    "auto"), n = 3: what a user who chooses nothing gets; the name says the backend."""
    candidates = []
    for cls in (filters.PoseEKF, filters.AngularStateEKF):
        chosen = run.run(cls).backend
        candidates.append((f"{cls.__name__} predict+update (default backend: {chosen})", lambda c=cls: run.run(c)))
    return candidates


def _filter_row(name, values, medians, base, goal, note):
    ratio = medians[name] / medians[base] if base else None
    return Row(
        "python " + name,
        "us/step",
        medians[name],
        min(values),
        max(values),
        ratio,
        "python " + base if base else None,
        goal,
        None,
        note,
    ).check_goal()


def bench_filters(sizes):
    """Python predict + update per step, backend against backend, all in the same
    alternating rounds:

    - filterpy's ExtendedKalmanFilter on each filter's model (bench/filter_anchors.py: the
      same scalar kernels, each evaluated once per step, the same run), n = 3: the anchor
      of the scalar Python backend's n = 3 rows (Python against Python) and of the default
      backend's rows (a filter built without a backend argument: C through ctypes when a
      compiler is there, the row says which), goal <= 0.5;
    - the hand-written filters of bench/baseline.BASELINE_FILTERS on the same runs, both
      backends: the anchor of today's C backend rows (C against C) and of the n = 8 rows
      with the mount, goal <= 1.1 (issue 23: no step slower by more than 10 %)."""
    from ..runtime import filters
    from . import baseline, filter_anchors

    run = inputs.FilterRun(sizes["py_steps"])
    run8 = inputs.MountedFilterRun(sizes["py_steps"], 8)
    unavailable = _c_backend()
    before = f" (hand-written, {baseline.BASELINE_FILTERS})"
    with contextlib.ExitStack() as stack:
        try:
            old = stack.enter_context(baseline.baseline_runtime())
            before_reason = None
        except baseline.Unavailable as error:
            old, before_reason = None, str(error)
        candidates = _filter_candidates(filters, "", run, run8, unavailable is None)
        candidates += _default_candidates(filters, run)
        if old is not None:
            candidates += _filter_candidates(old, before, run, run8, unavailable is None)
        anchors = {"PoseEKF": filter_anchors.pose_ekf(run), "AngularStateEKF": filter_anchors.angular_ekf(run)}
        if anchors["PoseEKF"] is not None:
            candidates = [(FILTERPY[k], anchors[k]) for k in FILTERPY] + candidates
        for _, function in candidates:
            function()  # the C libraries built and loaded, the modules imported, before any timing
        samples = alternate(candidates, sizes["py_rounds"], scale=1e6 / run.steps)
    medians = {name: statistics.median(values) for name, values in samples.items()}
    have_filterpy = anchors["PoseEKF"] is not None
    rows = []
    for name, values in samples.items():
        if name in FILTERPY.values():
            note = "anchor (Python): the same scalar kernels, each model once per step (bench/filter_anchors.py)"
            rows.append(_filter_row(name, values, medians, None, None, note))
            continue
        hand_written = name.endswith(before)
        case = name[: -len(before)] if hand_written else name
        cls_name = case.split()[0]
        backend = "c" if "(backend c)" in case or "(default backend: c)" in case else "python"
        mounted = "n = 8" in case
        note = (
            ("C backend (ctypes)" if backend == "c" else "scalar Python backend")
            + (", 8 landmarks, mount (0.2, 0.05, 0.1)" if mounted else ", 3 landmarks, no mount")
            + "; includes construction"
        )
        fair = FILTERPY[cls_name] if have_filterpy and not mounted else None
        same = case + before if old is not None and "default backend" not in case else None
        if hand_written:
            base, goal = (fair, None) if backend == "python" else (None, None)
            note = f"anchor: the hand-written filter of {baseline.BASELINE_FILTERS}; " + note
        elif "default backend" in case:
            base, goal = fair, "ratio <= 0.5"
            note = "the default backend (auto), against filterpy in Python: what a user who picks none gets; " + note
        elif backend == "python" and not mounted:
            base, goal = fair, "ratio <= 0.5"
        else:
            base, goal = same, "ratio <= 1.1"
        if same and base != same and not hand_written:
            note += f"; {medians[name] / medians[same]:.2f}x the hand-written filter"
        if fair and base != fair and not hand_written:
            note += f"; {medians[name] / medians[fair]:.3f}x filterpy (Python)"
        if old is None and not hand_written:
            note += f"; no hand-written anchor: {before_reason}"
        rows.append(_filter_row(name, values, medians, base, goal if base else None, note))
    if not have_filterpy:
        rows.append(
            constant_row("python filterpy anchor", "us/step", float("nan"), note="needs filterpy (bench extra)")
        )
    if unavailable is not None:
        for cls in (filters.PoseEKF, filters.AngularStateEKF):
            for suffix in ("", ", n = 8, mount"):
                rows.append(_skipped(f"python {cls.__name__} predict+update{suffix} (backend c)", unavailable))
    long_run = inputs.FilterRun(4 * sizes["py_steps"])
    memory = [
        (cls.__name__, functools.partial(cls, backend="python")) for cls in (filters.PoseEKF, filters.AngularStateEKF)
    ]
    if unavailable is None:
        memory += [
            (f"{cls.__name__} (backend c)", functools.partial(cls, backend="c"))
            for cls in (filters.PoseEKF, filters.AngularStateEKF)
        ]
    for name, cls in memory:
        short, long = _peak_bytes(lambda c=cls: run.run(c)), _peak_bytes(lambda c=cls: long_run.run(c))
        rows.append(
            constant_row(
                f"python {name} peak memory",
                "kB",
                long / 1e3,
                note=f"tracemalloc peak of a {long_run.steps}-step run; {short / 1e3:.1f} kB at {run.steps} steps",
            )
        )
    return rows


def bench_localize(sizes):
    """`Localizer` over a MRCLAM-sized simulated log (bench/localize_bench.py), both filters,
    backend python and c, each beside the same filter making the same calls alone (the
    anchor: the localizer's own cost is the ratio), all in the same alternating rounds."""
    from ..runtime.filters import AngularStateEKF, PoseEKF
    from ..runtime.localizer import Localizer
    from ..runtime.localizer import run as run_log
    from . import localize_bench as lb

    rows_in, initial = lb.mrclam_sized_log(duration=sizes["localize_seconds"])
    calls = lb.filter_calls(rows_in)
    xy, ids = lb.landmarks()
    unavailable = _c_backend()
    backends = ("python",) if unavailable is not None else ("python", "c")
    kinds = {"pose": PoseEKF, "angular": AngularStateEKF}
    candidates = []
    for name, cls in kinds.items():
        for backend in backends:

            def localize(name=name, backend=backend):
                run_log(Localizer(xy, ids, lb.localizer_config(name, backend)), rows_in)

            def alone(cls=cls, backend=backend):
                pose, covariance = initial
                ekf = cls(
                    xy, pose, covariance, lb.BEARING_SIGMA, gate_probability=lb.GATE, landmark_ids=ids, backend=backend
                )
                lb.run_calls(ekf, calls)

            candidates.append((f"localize {name} ({backend})", localize))
            candidates.append((f"localize {name} ({backend}) anchor: the filter alone", alone))
    samples = alternate(candidates, sizes["localize_rounds"], scale=1e6 / len(rows_in))
    rows = []
    for name in kinds:
        for backend in backends:
            row, anchor = f"localize {name} ({backend})", f"localize {name} ({backend}) anchor: the filter alone"
            goal = "median <= 20" if backend == "python" else "median <= 2"
            events = len(rows_in)
            rows += rows_from_samples(
                {anchor: samples[anchor], row: samples[row]},
                "us/event",
                baseline=anchor,
                goals={row: goal},
                notes={
                    row: f"{events} rows ({sizes['localize_seconds']:g} s of log); goal "
                    + ("50 000" if backend == "python" else "500 000")
                    + " events/s",
                    anchor: f"{len(calls)} predict/update calls, precomputed, through the public checked API",
                },
            )
    if unavailable is not None:
        for name in kinds:
            rows.append(_skipped(f"localize {name} (c)", unavailable))
    return rows


def bench_simulate(sizes):
    """The README's main job, `anglestate simulate` (default scenario, all cores, figures
    included), as a command, beside the same with --jobs 1, alternately."""
    import subprocess

    def command(*extra):
        def run():
            with tempfile.TemporaryDirectory() as folder:
                arguments = [sys.executable, "-m", "anglestate.cli", "simulate", "--output", folder, *extra]
                arguments += sizes["simulate_arguments"]
                subprocess.run(arguments, check=True, capture_output=True)

        return run

    candidates = [("simulate --jobs 1", command("--jobs", "1")), ("simulate (all cores)", command())]
    samples = alternate(candidates, sizes["simulate_rounds"])
    return rows_from_samples(
        samples,
        "s",
        baseline="simulate --jobs 1",
        goals={"simulate (all cores)": "median <= 20"},
        notes={
            "simulate (all cores)": "wall time of the command, "
            + (" ".join(sizes["simulate_arguments"]) or "the default scenario, 20 runs, figures")
        },
        prefix="",
    )


def bench_plan(sizes):
    """`planner.plan` (the search and its checks, no validation) on a LocalCluster of one
    worker (the baseline) and of two, alternately; the clusters started before the rounds."""
    from ..plan import engine, planner

    if not engine.available():
        return [_skipped("plan", "needs dask.distributed (the plan extra)")]
    from . import plan_bench

    target = plan_bench.site(sizes["plan_site"])
    with plan_bench.engines((1, 2)) as engines:
        one, two = f"plan {target.name}, 1 worker", f"plan {target.name}, 2 workers"
        candidates = [(one, plan_bench.planning(target, engines[1])), (two, plan_bench.planning(target, engines[2]))]
        samples = alternate(candidates, sizes["plan_rounds"])
    goals = {two: "median <= 120"} if target.name == "warehouse" else {}
    note = f"planner.plan wall time: sightings, {planner.RESTARTS} restarts, refinement, walls, exhaustive when small"
    return rows_from_samples(samples, "s", baseline=one, goals=goals, notes={one: note, two: note})


def bench_generate(sizes):
    """`anglestate generate --check` as a command, cold (an empty cache folder each run) and
    warm (nothing changed), beside the generator of generate_bench.BASELINE (before
    issue 17) run the same way, alternately in the same rounds; and the cold run in
    process."""
    from ..derive import generate
    from . import generate_bench as gb

    rounds = sizes["generate_rounds"]
    cli = ["-m", "anglestate.cli", "generate", "--check"]
    entry_point = ["-m", "anglestate.derive.generate", "--check"]
    statuses, cpu = {}, {}

    def timed(name, function):
        def run():
            status, seconds = function()
            statuses.setdefault(name, set()).add(status)
            cpu.setdefault(name, []).append(seconds)

        return name, run

    rows = []
    baseline = f"cold, baseline {gb.BASELINE}"
    with contextlib.ExitStack() as stack:
        fresh = stack.enter_context(gb.empty_cache())
        warm = fresh()
        gb.command(entry_point, cache=warm)()  # fills the warm cache (and compiles what is not yet)
        candidates = [
            timed("cold", lambda: gb.command(entry_point, cache=fresh())()),
            timed("cold --jobs 1", lambda: gb.command(entry_point + ["--jobs", "1"], cache=fresh())()),
            timed("warm", gb.command(entry_point, cache=warm)),
            timed("warm, anglestate generate --check", gb.command(cli, cache=warm)),
        ]
        try:
            if not sizes.get("generate_baseline", True):
                raise gb.Unavailable("not run at these sizes")
            path = stack.enter_context(gb.baseline_path())
            folder = stack.enter_context(tempfile.TemporaryDirectory(prefix="anglestate-baseline-cwd-"))
            candidates.insert(0, timed(baseline, gb.command(entry_point, python_path=path, cwd=folder)))
        except gb.Unavailable as error:
            rows.append(_skipped(f"generate {baseline}", f"{error}; the other generate rows have no ratio"))
        samples = alternate(candidates, rounds)
    notes = {
        baseline: f"python -m anglestate.derive.generate --check of {gb.BASELINE}'s derive/ and templates/",
        "cold": "python -m anglestate.derive.generate --check, an empty cache folder each run"
        " (derive, CSE, print, render, write the cache)",
        "cold --jobs 1": "the same, rendering in one process",
        "warm": "python -m anglestate.derive.generate --check, nothing changed since the cache was written",
        "warm, anglestate generate --check": "the same through the CLI (whose parser imports numpy)",
    }
    for name, codes in statuses.items():
        if codes != {0}:
            notes[name] += f"; exit {sorted(codes)}: generated/ is STALE or the run failed"
    goals = {"cold": "ratio <= 0.33", "warm": "ratio <= 0.1", "warm, anglestate generate --check": "ratio <= 0.1"}
    rows.extend(rows_from_samples(samples, "s", baseline=baseline, goals=goals, notes=notes, prefix="generate "))
    cpu_notes = {baseline: "user + system CPU of the same runs: what a shared machine's load does not inflate"}
    rows.extend(rows_from_samples(cpu, "s CPU", baseline=baseline, notes=cpu_notes, prefix="generate CPU "))
    in_process = []
    for _ in range(rounds):
        diff, _, seconds = generate.run(generate.GENERATED_ROOT, check=True, use_cache=False)
        in_process.append(seconds)
    rows.append(
        Row(
            "generate (in process)",
            "s",
            statistics.median(in_process),
            min(in_process),
            max(in_process),
            goal="median < 5",
            note="derive.generate.run(check=True, use_cache=False): derive, CSE, print, render, compare"
            + ("; generated/ is STALE" if diff else ""),
        ).check_goal()
    )
    return rows


NEEDS = {
    ": casadi": ("casadi", "needs casadi, in the derive extra: pip install 'anglestate[derive]'"),
    ": symforce": ("symforce", "needs symforce 0.12.0, in the bench extra: pip install 'anglestate[bench]'"),
}
"""Row-name suffix: (module, what a row measured as NaN needs when the module is missing)."""


def _name_what_is_missing(rows):
    """A NaN row of a missing optional tool says which extra brings it."""
    for row in rows:
        for suffix, (module, needs) in NEEDS.items():
            if row.name.endswith(suffix) and math.isnan(row.median) and importlib.util.find_spec(module) is None:
                row.note = needs
    return rows


def bench_smooth(sizes):
    """The fixed-interval smoother over the MRCLAM-sized simulated log (pose filter, C backend
    when it builds): the localizer recording its steps (smooth=True) and the RTS pass
    (runtime.smoother.rts), beside the localizer without smoothing (the anchor), and GTSAM's
    Levenberg–Marquardt batch over the same recorded steps (bench/smooth_peer.py, the
    smooth-peer extra) in the same rounds; the position RMSE of the filter, the smoother and
    the peer on this log, the bytes recorded and the RTS pass's tracemalloc peak."""
    from ..runtime.localizer import Localizer, OdomRow, errors_against_truth
    from ..runtime.localizer import run as run_log
    from ..runtime.smoother import BYTES_PER_ENTRY, BYTES_PER_MEASUREMENT, rts
    from . import localize_bench as lb
    from . import smooth_peer

    rows_in, _ = lb.mrclam_sized_log(duration=sizes["localize_seconds"])
    xy, ids = lb.landmarks()
    backend = "c" if _c_backend() is None else "python"
    config = lb.localizer_config("pose", backend)
    recorded = {}

    def recording():
        localizer = Localizer(xy, ids, config, smooth=True)
        run_log(localizer, rows_in)
        localizer.smoothing.finish()
        recorded["localizer"] = localizer

    recording()
    log = recorded["localizer"].smoothing.log
    smoothed = rts(log)
    peak = _peak_bytes(lambda: rts(log))
    unavailable = smooth_peer.available()
    anchor = f"smooth: localize pose ({backend}) anchor: no smoothing"
    names = {
        "recording": f"smooth: localize pose ({backend}) recording the steps",
        "rts": "smooth: RTS pass",
        "peer": "smooth: GTSAM LM batch (same steps)",
    }
    candidates = [
        (anchor, lambda: run_log(Localizer(xy, ids, config), rows_in)),
        (names["recording"], recording),
        (names["rts"], lambda: rts(log)),
    ]
    if unavailable is None:
        candidates.append((names["peer"], lambda: recorded.update(peer=smooth_peer.solve(log, smoothed[0]))))
    samples = alternate(candidates, sizes["localize_rounds"])
    entries = len(log)
    rows = rows_from_samples(
        samples,
        "s",
        baseline=anchor,
        notes={
            anchor: f"{len(rows_in)} rows ({sizes['localize_seconds']:g} s of log)",
            names["recording"]: f"{entries} entries, {len(log.entry)} detections recorded",
            names["rts"]: f"{entries} entries",
            names["peer"]: f"{entries} Pose2, {entries - log.segments} between and {len(log.entry)} bearing factors",
        },
    )
    if unavailable is not None:
        rows.append(_skipped(names["peer"], unavailable))
    times = np.array([row.t for row in rows_in if type(row) is OdomRow])
    truth = (times, lb._truth(times))
    localizer = recorded["localizer"]
    scored = {"filter": localizer.trajectory, "RTS": localizer.smoothing.trajectory(localizer.trajectory, *smoothed)}
    if unavailable is None:
        scored["GTSAM LM"] = localizer.smoothing.trajectory(localizer.trajectory, recorded["peer"][0], None)
    for name, trajectory in scored.items():
        trajectory = [(t, p, np.eye(3) if c is None and p is not None else c, m) for t, p, c, m in trajectory]
        metrics, _ = errors_against_truth(trajectory, *truth)
        rows.append(constant_row(f"smooth: position RMSE, {name}", "m", metrics["position_rmse_m"]))
    rows.append(
        constant_row(
            "smooth: bytes recorded per entry",
            "B",
            BYTES_PER_ENTRY,
            note=f"{BYTES_PER_ENTRY} per step, {BYTES_PER_MEASUREMENT} per detection",
        )
    )
    rows.append(
        constant_row("smooth: RTS pass peak memory", "MB", peak / 1e6, note=f"{peak / entries:.0f} B per entry")
    )
    return rows


def bench_ops(sizes):
    return _name_what_is_missing(ops.generated_rows() + ops.model_rows())


GROUP_FUNCTIONS = {
    "c": bench_c,
    "numpy": bench_numpy,
    "filters": bench_filters,
    "localize": bench_localize,
    "smooth": bench_smooth,
    "simulate": bench_simulate,
    "plan": bench_plan,
    "generate": bench_generate,
    "ops": bench_ops,
}
