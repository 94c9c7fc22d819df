"""`anglestate localize` against the log's length (issue #24): events/s and peak RSS.

    python -m anglestate.bench.long_log --rows 1000000,2000000 --baseline OTHER/anglestate

The log: bench.localize_bench's MRCLAM-sized simulated log over a whole number of laps
(20 laps of its 1.5 m circle at 0.2 m/s, 69.5 k rows), repeated with its times shifted by
the lap span until it has the rows asked for (the pose at t and t + 20 laps is the same, so
the copies join without a jump; each copy starts with a zero odom row). Written to a
temporary folder, never committed. Each command (this one, and ``--baseline``, another
installation's `anglestate` executable, the code before the change) runs in a fresh process
on the same files, one after the other: wall time, CPU time (user + system, of the
process and its children: on a shared machine the steadier of the two), events/s
(summary.json) and the process's peak RSS (getrusage of a fresh parent), with the
baseline's over this one's.
"""

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LAPS = 20


def _base_log():
    from ..logs.events import _event_line
    from . import localize_bench

    lap = 2.0 * math.pi * 1.5 / 0.2
    rows, _ = localize_bench.mrclam_sized_log(duration=LAPS * lap)
    return LAPS * lap, rows, _event_line


def write_log(folder, count):
    """EVENTS.csv of ``count`` rows, LANDMARKS.csv and CONFIG.toml (pose filter, C backend,
    ids, [initial]) in folder."""
    from ..logs.events import write_landmarks
    from . import localize_bench

    span, rows, line = _base_log()
    xy, ids = localize_bench.landmarks()
    write_landmarks(folder / "LANDMARKS.csv", ids, xy)
    config = localize_bench.localizer_config("pose", "c")
    odometry = config.odometry
    lines = [
        "[filter]",
        'type = "pose"',
        'backend = "c"',
        f"bearing_sigma = {config.filter.bearing_sigma!r}",
        f"gate_probability = {config.filter.gate_probability!r}",
        "latency = 0.0",
        "[odometry]",  # the keys the baseline knows too
        *(f"{k} = {getattr(odometry, k)!r}" for k in ("along", "cross", "heading", "heading_per_second")),
        "[sensor]",
        f"range = {list(config.sensor.range)}",
        f"field_of_view = {config.sensor.field_of_view!r}",
        "[initial]",
        f"pose = {list(config.initial.pose)}",
        f"sigma = {list(config.initial.sigma)}",
    ]
    (folder / "CONFIG.toml").write_text("\n".join(lines) + "\n")
    written = 0
    with open(folder / "EVENTS.csv", "w", encoding="utf-8") as handle:
        copy = 0
        while written < count:
            shift = copy * span
            for row in rows[: count - written]:
                handle.write(line(row._replace(t=row.t + shift)) + "\n")
            written += min(len(rows), count - written)
            copy += 1
    return written


_MEASURE = (
    "import resource, subprocess, sys, time; start = time.perf_counter(); timeout = float(sys.argv[1]) or None\n"
    "try:\n    rc = subprocess.run(sys.argv[2:], stdout=subprocess.DEVNULL, timeout=timeout).returncode\n"
    "except subprocess.TimeoutExpired:\n    rc = 'timeout'\n"
    "usage = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
    "print(rc, time.perf_counter() - start, usage.ru_utime + usage.ru_stime, usage.ru_maxrss)"
)


def measure(executable, folder, output, extra=(), timeout=None):
    """(status, wall s, CPU s, events/s, peak RSS MB) of one localize run in a fresh process;
    extra arguments after the others; the status None when it ran longer than ``timeout`` s
    (the run stopped; its CPU and peak RSS until then)."""
    command = [
        executable,
        "localize",
        str(folder / "EVENTS.csv"),
        "--landmarks",
        str(folder / "LANDMARKS.csv"),
        "--config",
        str(folder / "CONFIG.toml"),
        "--output",
        str(output),
        "--no-figures",
        "--no-progress",
        *extra,
    ]
    limit = str(timeout or 0.0)
    done = subprocess.run([sys.executable, "-c", _MEASURE, limit, *command], capture_output=True, text=True, check=True)
    status, wall, cpu, rss_kb = done.stdout.split()
    summary = output / "summary.json"
    rate = json.loads(summary.read_text())["events_per_second"] if summary.exists() else math.nan
    return None if status == "timeout" else int(status), float(wall), float(cpu), rate, int(rss_kb) / 1024.0


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m anglestate.bench.long_log", description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default="1000000,2000000", help="comma list of log lengths (rows)")
    parser.add_argument("--baseline", help="another installation's anglestate executable (the code before)")
    parser.add_argument("--anglestate", default=str(Path(sys.executable).with_name("anglestate")))
    args = parser.parse_args(argv)
    print("rows | command | status | wall (s) | CPU (s) | events/s | peak RSS (MB) | baseline/this: wall, CPU, RSS")
    for count in (int(n) for n in args.rows.split(",")):
        with tempfile.TemporaryDirectory(prefix="anglestate-long-log-") as name:
            folder = Path(name)
            started = time.perf_counter()
            write_log(folder, count)
            print(f"# {count} rows written in {time.perf_counter() - started:.1f} s", flush=True)
            results = {}
            for label, executable in (("this", args.anglestate), ("baseline", args.baseline)):
                if executable:
                    results[label] = measure(executable, folder, folder / f"out-{label}")
            for label, (status, wall, cpu, rate, rss) in results.items():
                ratio = ""
                if label == "this" and "baseline" in results:
                    base = results["baseline"]
                    ratio = f"{base[1] / wall:.2f}x, {base[2] / cpu:.2f}x, {base[4] / rss:.2f}x"
                row = f"{count} | {label} | {status} | {wall:.1f} | {cpu:.1f} | {rate:.0f} | {rss:.0f} | {ratio}"
                print(row, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
