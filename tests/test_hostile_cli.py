"""Hostile inputs to `anglestate localize` (issue #24): each case a small log written here,
then one edit. Every case ends one of three ways, never a traceback, a silent success or a
half-written output:

    error    status 2, one line on stderr naming the bad value, no output folder created
    skip     status 0, the bad rows skipped and counted (bad_rows = "skip")
    verdict  status 3 (NOT_TRACKED), one line on stderr naming the likely cause, and a
             summary.json whose verdict says it failed

The list is docs/localize.md's "Hostile inputs"; the closed pipe, the full disk and SIGINT
are the subprocess tests at the end."""

import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from anglestate.cli.localize import NOT_TRACKED
from anglestate.cli.main import main
from anglestate.logs import events as ev
from anglestate.runtime import se2

LANDMARKS = np.array([[4.0, 0.0], [1.2, 3.8], [-3.3, 2.4], [-3.2, -2.5], [1.3, -3.8]])
IDS = [11, 12, 13, 14, 15]
SIGMA = 2e-3
CONFIG = (
    "[filter]\nbearing_sigma = 0.002\nlatency = 0.1\n"
    "[odometry]\nalong = 2e-4\ncross = 1e-4\nheading = 4e-4\nheading_per_second = 1e-5\n"
    "[initial]\npose = [1.5, 0.0, 1.5707963]\nsigma = [0.01, 0.01, 0.01]\n"
)


def _truth(t):
    angle = 0.4 / 1.5 * t
    return np.array([1.5 * math.cos(angle), 1.5 * math.sin(angle), angle + math.pi / 2])


def _write_log(folder, duration=4.0, seed=3):
    """A robot on a 1.5 m circle at 0.4 m/s: odometry at 50 Hz, a detection at 40 Hz of a
    random landmark (ids, SIGMA noise), the truth, the map and CONFIG."""
    rng = np.random.default_rng(seed)
    times = np.arange(0.0, duration + 1e-9, 0.02)
    rows = [ev.OdomRow(0.0, 0.0, 0.0, 0.0)]
    for a, b in zip(times[:-1], times[1:]):
        rows.append(ev.OdomRow(float(b), *map(float, se2.between(_truth(a), _truth(b)))))
    for t in np.arange(0.013, duration, 0.025):
        pose = _truth(t)
        k = int(rng.integers(len(IDS)))
        z = math.atan2(LANDMARKS[k, 1] - pose[1], LANDMARKS[k, 0] - pose[0]) - pose[2] + rng.normal(0.0, SIGMA)
        rows.append(ev.BearingRow(float(t), IDS[k], math.remainder(z, 2 * math.pi)))
    rows.sort(key=lambda r: (r.t, isinstance(r, ev.OdomRow)))
    ev.write_events(folder / "EVENTS.csv", rows)
    ev.write_landmarks(folder / "LANDMARKS.csv", IDS, LANDMARKS)
    ev.write_truth(folder / "TRUTH.csv", times, np.array([_truth(t) for t in times]))
    (folder / "CONFIG.toml").write_text(CONFIG)


# --------------------------------------------------------------------------------------
# Edits: each takes the folder and changes one file
# --------------------------------------------------------------------------------------


def _append(name, text):
    def edit(folder):
        with open(folder / name, "a", encoding="utf-8") as handle:
            handle.write(text)

    return edit


def _insert(text, after=None):
    """text as a row of EVENTS.csv: after line ``after``, else in time order (its time as
    Python reads it, before the first row that is later)."""

    def edit(folder):
        lines = (folder / "EVENTS.csv").read_text(encoding="utf-8").splitlines()
        at = after
        if at is None:
            t = float(text.split(",")[0])
            at = next((k for k, line in enumerate(lines) if float(line.split(",")[0]) > t), len(lines))
        lines.insert(at, text)
        (folder / "EVENTS.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")

    return edit


def _replace(name, old, new):
    def edit(folder):
        text = (folder / name).read_text(encoding="utf-8")
        assert old in text
        (folder / name).write_text(text.replace(old, new), encoding="utf-8")

    return edit


def _rows(change):
    """EVENTS.csv rewritten: change(row) -> a row, or None to drop it."""

    def edit(folder):
        rows = [change(r) for r in ev.read_events(folder / "EVENTS.csv")]
        ev.write_events(folder / "EVENTS.csv", [r for r in rows if r is not None])

    return edit


def _bearings(function):
    return _rows(lambda r: r._replace(bearing=function(r.bearing)) if type(r) is ev.BearingRow else r)


def _write(name, data):
    def edit(folder):
        (folder / name).write_bytes(data)

    return edit


def _config(text):
    """CONFIG.toml with a table appended (one CONFIG does not have)."""
    return _append("CONFIG.toml", text + "\n")


def _key(table_line, text):
    """CONFIG.toml with a line after ``table_line`` (a key that table does not have)."""
    return _replace("CONFIG.toml", table_line + "\n", f"{table_line}\n{text}\n")


def _skipping(text_edit):
    """An events edit, with bad_rows = "skip" (CONFIG's [filter] rewritten)."""

    def edit(folder):
        text = (folder / "CONFIG.toml").read_text().replace("latency = 0.1\n", 'latency = 0.1\nbad_rows = "skip"\n')
        (folder / "CONFIG.toml").write_text(text)
        text_edit(folder)

    return edit


def _landmarks(change):
    def edit(folder):
        ids, xy = ev.read_landmarks(folder / "LANDMARKS.csv")
        ev.write_landmarks(folder / "LANDMARKS.csv", *change(ids, xy))

    return edit


# (name, edit, outcome, what the line or the counts must say)
CASES = [
    # numbers: ASCII decimals only
    ("underscore in a number", _insert("0.5,odom,1_0,0.0,0.0"), "error", r"got '1_0' \(not an ASCII"),
    ("Arabic-Indic digits", _insert("٠.٥,odom,0.0,0.0,0.0"), "error", r"column 1, got '٠\.٥' \(not an"),
    ("full-width digits", _insert("0.5,bearing,11,０.１"), "error", r"got '０\.１' \(not an ASCII"),
    ("an id in other digits", _insert("0.5,bearing,١١,0.1"), "error", r"expected an integer landmark"),
    ("an exponent without digits", _insert("0.5,odom,1e,0,0"), "error", r"dx \(m\) in column 3"),
    ("a word for a number", _insert("0.5,odom,0.1,zero,0.0"), "error", r"got 'zero'$"),
    ("spaces inside a number", _insert("0.5,odom,0. 1,0,0"), "error", r"got '0\. 1'"),
    # impossible odometry
    ("dx = 1e6 in one row", _insert("0.81,odom,1e6,0.0,0.0"), "error", r"faster than odometry\.max_"),
    ("dx = 1e308", _insert("0.81,odom,1e308,0.0,0.0"), "error", r"moves 1e\+308 m"),
    ("a turn of 1 rad in 0.01 s", _insert("0.81,odom,0.0,0.0,1.0"), "error", r"turns 1 rad in 0\.01"),
    ("dpsi of pi or more", _insert("0.81,odom,0.0,0.0,4.0"), "error", r"\|dpsi\| must be below pi"),
    ("half a metre in 0.02 s", _insert("0.81,odom,0.5,0.0,0.0"), "error", r"moves 0\.5 m and turns 0 rad in"),
    ("dx = 1e6, skipped", _skipping(_insert("0.81,odom,1e6,0.0,0.0")), "skip", "skipped_implausible"),
    # impossible bearings, times, ids
    ("bearing = 2e9", _insert("0.81,bearing,11,2e9"), "error", r"bearing 2000000000\.0 is outside"),
    ("bearing = 2e9, skipped", _skipping(_insert("0.81,bearing,11,2e9")), "skip", "skipped_implausible"),
    ("bearings in degrees", _bearings(math.degrees), "error", r"outside \[-2 pi, 2 pi\] rad \(in degrees\?\)"),
    ("degrees, skipped", _skipping(_bearings(math.degrees)), "verdict", r"likely cause: bearings in degrees"),
    ("a bearing of nan", _insert("0.81,bearing,11,nan"), "error", r"non-finite time or bearing"),
    ("a time of inf", _insert("inf,odom,0,0,0", after=40), "error", r"non-finite value"),
    ("a time far in the future", _insert("1e300,bearing,11,0.1", after=40), "error", r"is before 1e\+300 s"),
    ("a time going back", _append("EVENTS.csv", "0.1,bearing,11,0.1\n"), "error", r"time 0\.1 s is before"),
    ("an id not on the map", _insert("0.5,bearing,99,0.1"), "error", r"landmark id 99 is not on"),
    ("an id of 1e20", _insert("0.5,bearing,1e20,0.1"), "error", r"expected an integer landmark id"),
    ("a fractional id", _insert("0.5,bearing,11.5,0.1"), "error", r"expected an integer landmark id"),
    ("a range that is a word", _insert("0.5,bearing,11,0.1,far"), "error", r"range \(m\) in column 5"),
    ("six columns of odometry", _insert("0.5,odom,0,0,0,0"), "error", r"expected 5 columns"),
    ("an empty bearing", _insert("0.5,bearing,11,"), "error", r"a bearing \(rad\) in column 4, got ''"),
    ("an unknown row kind", _insert("0.5,wheel,1,2"), "error", r"expected a row kind odom, bearing"),
    ("bytes that are not UTF-8", _write("EVENTS.csv", b"0.0,odom,0,0,0\n\xff\xfe\n"), "error", r"not UTF-8 text"),
    ("a folder for EVENTS.csv", lambda f: (f / "EVENTS.csv").unlink() or (f / "EVENTS.csv").mkdir(), "error", "folder"),
    # logs it cannot track
    ("an empty log", _write("EVENTS.csv", b""), "verdict", r"likely cause: the log has no rows"),
    ("a header and no rows", _write("EVENTS.csv", b"t,kind,a,b,c\n"), "verdict", r"the log has no rows"),
    ("only bearings", _rows(lambda r: None if type(r) is ev.OdomRow else r), "verdict", r"no odom rows"),
    ("only odometry", _rows(lambda r: None if type(r) is ev.BearingRow else r), "verdict", r"no detections"),
    ("bearings of the other sign", _bearings(lambda b: -b), "verdict", r"bearings of the other sign"),
    ("a map of other places", _landmarks(lambda i, xy: (i, xy[::-1] * 1.7)), "verdict", r"a map \(LANDMARKS\.csv\)"),
    # the map and the truth
    ("two landmarks", _write("LANDMARKS.csv", b"id,x,y\n1,0,0\n2,1,0\n"), "error", r"at least 3 landmarks, got 2"),
    ("a landmark at 1_0", _append("LANDMARKS.csv", "20,1_0,2.0\n"), "error", r"x \(m\) in column 2, got '1_0'"),
    ("a landmark at inf", _append("LANDMARKS.csv", "20,inf,2.0\n"), "error", r"a finite x \(m\)"),
    ("a landmark id twice", _append("LANDMARKS.csv", "11,1.0,2.0\n"), "error", r"landmark id 11 again"),
    ("a truth row of nan", _append("TRUTH.csv", "5.0,nan,0,0\n"), "error", r"TRUTH\.csv:\d+: expected a finite x"),
    ("a truth row of 3 columns", _append("TRUTH.csv", "5.0,0,0\n"), "error", r"expected 4 columns t,x,y,psi"),
    # the configuration
    ("bearing_sigma = -1", _replace("CONFIG.toml", "0.002", "-1.0"), "error", r"key filter\.bearing_sigma: expected a"),
    (
        "latency = nan",
        _replace("CONFIG.toml", "= 0.1\n", "= nan\n"),
        "error",
        r"key filter\.latency: expected a finite",
    ),
    ("range = [5, 1]", _config("[sensor]\nrange = [5, 1]"), "error", r"key sensor\.range: expected \[min, max\]"),
    ("field of view -1", _config("[sensor]\nfield_of_view = -1.0"), "error", r"key sensor\.field_of_view"),
    ("a mount yaw of 10 rad", _config("[sensor]\nmount = [0, 0, 10]"), "verdict", r"a wrong \[sensor\] mount yaw"),
    ("a mount yaw of 2e9 rad", _config("[sensor]\nmount = [0, 0, 2e9]"), "error", r"key sensor\.mount: expected a yaw"),
    ("max_speed = 0", _key("[odometry]", "max_speed = 0.0"), "error", r"key odometry\.max_speed"),
    ("max_turn_rate = inf", _key("[odometry]", "max_turn_rate = inf"), "error", r"key odometry\.max_turn_rate"),
    ("min_tracked = 1.5", _config("[verdict]\nmin_tracked = 1.5"), "error", r"key verdict\.min_tracked: expected a"),
    ("an unknown table", _config("[x]"), "error", r"CONFIG\.toml: unknown table \[x\]"),
    (
        "initial.sigma = 1e-200",
        _replace("CONFIG.toml", "[0.01, 0.01, 0.01]", "[1e-200, 1e-200, 1e-200]"),
        "error",
        r"key initial\.sigma: expected three positive",
    ),
    ("lost_after = 0", _key("[filter]", "lost_after = 0"), "error", r"key filter\.lost_after: expected a positive"),
    ("bad_rows = maybe", _key("[filter]", 'bad_rows = "maybe"'), "error", r'bad_rows: expected "error" or "skip"'),
]


def _arguments(folder, output=None, truth=True):
    """`localize` on the folder's files into output (default folder/out), no figures."""
    return [
        "localize",
        str(folder / "EVENTS.csv"),
        "--landmarks",
        str(folder / "LANDMARKS.csv"),
        "--config",
        str(folder / "CONFIG.toml"),
        "--output",
        str(output or folder / "out"),
        "--no-figures",
        "--no-progress",
        *(["--truth", str(folder / "TRUTH.csv")] if truth else []),
    ]


def _run(folder, output=None, truth=True):
    return main(_arguments(folder, output, truth))


@pytest.mark.parametrize("name, edit, outcome, expected", CASES, ids=[c[0] for c in CASES])
def test_a_hostile_input_is_an_error_a_counted_skip_or_the_verdict(tmp_path, capsys, name, edit, outcome, expected):
    _write_log(tmp_path)
    edit(tmp_path)
    status = _run(tmp_path)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    out_dir = tmp_path / "out"
    if outcome == "error":
        assert status == 2 and len(lines) == 1, err
        assert lines[0].startswith("anglestate localize: ") and re.search(expected, lines[0]), lines[0]
        assert not out_dir.exists()  # nothing created, nothing half-written
        return
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["events"] == str(tmp_path / "EVENTS.csv")
    if outcome == "skip":
        assert status == 0, err
        assert summary["counts"][expected] >= 1 and summary["verdict"]["passed"]
        return
    assert status == NOT_TRACKED and len(lines) == 1, err
    assert lines[0].startswith("anglestate localize: not tracked: ") and re.search(expected, lines[0]), lines[0]
    assert summary["verdict"]["passed"] is False and summary["verdict"]["reason"] in lines[0]


def test_at_least_forty_hostile_cases():
    assert len(CASES) >= 40


def test_the_clean_log_passes_its_verdict(tmp_path, capsys):
    _write_log(tmp_path)
    assert _run(tmp_path) == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    verdict = summary["verdict"]
    assert verdict["passed"] and verdict["tracked_share"] == 1.0 and verdict["accepted_share"] > 0.9
    assert summary["truth"]["position_rmse_m"] < 0.02
    assert [e["event"] for e in summary["track_events"]] == []  # known from the start: no start event


def test_an_output_folder_holding_an_input_is_refused_and_left_alone(tmp_path, capsys):
    _write_log(tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert _run(tmp_path, output=tmp_path) == 2
    assert "holds the input" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


@pytest.mark.parametrize(
    "output, expected",
    [
        ("EVENTS.csv", r"output folder .*EVENTS\.csv: it is a file, not a folder$"),
        ("EVENTS.csv/out", r"output folder .*EVENTS\.csv/out: .*EVENTS\.csv is not a writable folder$"),
    ],
)
def test_an_output_folder_that_cannot_be_one_is_refused(tmp_path, capsys, output, expected):
    _write_log(tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert _run(tmp_path, output=tmp_path / output) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and re.search(expected, line), line
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_previous_runs_files_are_replaced_or_removed(tmp_path, capsys):
    _write_log(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "error.png").write_bytes(b"an old figure")
    (out / "trajectory.csv").write_text("old\n")
    (out / "notes.txt").write_text("the user's\n")
    assert _run(tmp_path, output=out) == 0
    printed = capsys.readouterr().out
    assert f"removed a previous run's {out / 'error.png'}" in printed
    assert not (out / "error.png").exists() and (out / "notes.txt").read_text() == "the user's\n"
    assert (out / "trajectory.csv").read_text().startswith("t,x,y,psi")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.json", "trajectory.csv"]  # no staging


def test_a_verdict_with_a_laxer_share_passes(tmp_path, capsys):
    _write_log(tmp_path)
    _bearings(lambda b: -b)(tmp_path)
    _config("[verdict]\nmin_tracked = 0.0\nmin_accepted = 0.0")(tmp_path)
    assert _run(tmp_path) == 0, capsys.readouterr().err


def test_a_singular_covariance_scores_a_nan_nees_not_a_linalg_error():
    from anglestate.runtime.localizer import errors_against_truth

    zero = np.zeros((3, 3))
    trajectory = [(0.0, np.zeros(3), np.eye(3), "tracking"), (1.0, np.ones(3) * 0.1, zero, "tracking")]
    metrics, _ = errors_against_truth(trajectory, np.array([0.0, 1.0]), np.zeros((2, 3)))
    assert metrics["nees_singular_rows"] == 1 and metrics["nees_mean"] == 0.0


# --------------------------------------------------------------------------------------
# The process: a closed pipe, a full disk, SIGINT
# --------------------------------------------------------------------------------------


def _command(folder, output):
    return [sys.executable, "-m", "anglestate.cli", *_arguments(folder, output, truth=False)]


def test_a_closed_pipe_ends_quietly_with_the_runs_status(tmp_path):
    _write_log(tmp_path)
    read, write = os.pipe()
    os.close(read)  # `| head -n 0`: nobody reads stdout
    done = subprocess.run(_command(tmp_path, tmp_path / "out"), stdout=write, stderr=subprocess.PIPE, text=True)
    os.close(write)
    assert done.returncode == 0 and done.stderr == ""
    assert (tmp_path / "out" / "summary.json").exists()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_a_full_stdout_is_one_line(tmp_path):
    _write_log(tmp_path)
    with open("/dev/full", "w") as full:
        done = subprocess.run(_command(tmp_path, tmp_path / "out"), stdout=full, stderr=subprocess.PIPE, text=True)
    assert done.returncode == 2
    assert done.stderr.strip() == "anglestate localize: cannot write to standard output: No space left on device"


def test_sigint_while_writing_leaves_the_old_outputs_whole(tmp_path, capsys, monkeypatch):
    """Interrupted after this run's trajectory.csv is written and while its summary.json is
    (SIGINT is a KeyboardInterrupt there), the previous run's files are left as they were
    and no staging folder stays behind."""
    _write_log(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "trajectory.csv").write_text("the previous run\n")
    (out / "summary.json").write_text("{}\n")

    def interrupted(path, summary):
        assert path.parent != out and (path.parent / "trajectory.csv").stat().st_size > 0  # staged, not in out
        raise KeyboardInterrupt

    monkeypatch.setattr(ev, "write_summary", interrupted)
    assert _run(tmp_path, output=out) == 130
    assert "interrupted" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trajectory.csv"]
    assert (out / "trajectory.csv").read_text() == "the previous run\n" and (out / "summary.json").read_text() == "{}\n"


def test_convert_creates_nothing_when_it_fails(tmp_path, capsys):
    data = tmp_path / "data"
    data.mkdir()
    (data / "Barcodes.dat").write_text("# nothing else\n")
    target = tmp_path / "a" / "b" / "converted"
    assert main(["convert", "mrclam", str(data), "3", str(target)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]


# --------------------------------------------------------------------------------------
# Streaming: the log read a line at a time, the trajectory written as it goes
# --------------------------------------------------------------------------------------


def test_the_streamed_trajectory_is_the_kept_one(tmp_path, capsys):
    """Without --truth and figures the trajectory goes to the file row by row (never held);
    it is the same file, byte for byte, as the one written from the kept list."""
    _write_log(tmp_path)
    assert _run(tmp_path, output=tmp_path / "kept", truth=True) == 0
    assert _run(tmp_path, output=tmp_path / "streamed", truth=False) == 0
    kept = (tmp_path / "kept" / "trajectory.csv").read_bytes()
    assert kept == (tmp_path / "streamed" / "trajectory.csv").read_bytes() and kept.count(b"\n") == 202
    streamed = json.loads((tmp_path / "streamed" / "summary.json").read_text())
    assert streamed["verdict"] == json.loads((tmp_path / "kept" / "summary.json").read_text())["verdict"]


def test_events_are_read_as_they_are_taken():
    """iter_events yields the rows before a bad one, then raises at it (nothing is read
    ahead into memory)."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as name:
        path = Path(name) / "EVENTS.csv"
        path.write_text("t,kind,a,b,c\n0.0,odom,0,0,0\n0.1,bearing,11,0.5\n0.2,odom,x,0,0\n")
        rows = ev.iter_events(path)
        assert next(rows) == ev.OdomRow(0.0, 0.0, 0.0, 0.0, 2)
        assert next(rows) == ev.BearingRow(0.1, 11, 0.5, None, 3)
        with pytest.raises(ev.LogFormatError, match=r"EVENTS\.csv:4: expected dx \(m\) in column 3, got 'x'$"):
            next(rows)


def test_chunks_change_no_row_and_no_byte(tmp_path):
    _write_log(tmp_path)
    path = tmp_path / "EVENTS.csv"
    rows = ev.read_events(path)
    assert list(ev.iter_events(path, chunk=7)) == rows and len(rows) == 361
    odom = [r for r in rows if type(r) is ev.OdomRow][:50]
    trajectory = [(r.t, np.array([r.dx, r.dy, r.dpsi]), np.eye(3) * r.t, "tracking") for r in odom]
    trajectory[3] = (trajectory[3][0], None, None, "searching")
    ev.write_trajectory(tmp_path / "whole.csv", trajectory)
    with ev.TrajectoryWriter(tmp_path / "chunked.csv", chunk=4) as writer:
        for row in trajectory:
            writer.write(*row)
    assert (tmp_path / "whole.csv").read_bytes() == (tmp_path / "chunked.csv").read_bytes()
    t, poses, _, modes = ev.read_trajectory(tmp_path / "chunked.csv")
    assert len(t) == 50 and modes[3] == "searching" and np.isnan(poses[3]).all()
