"""Odom rows taken in runs (issue 24): the pose filter program's predict_odometry and the
localizer's add_odometry_run are the same steps as one row at a time, to the bit.

- predict_odometry (derive/programs/pose_filter.py) against predict of each row with
  odometry_covariance of its twist, in both backends; its refusals (a row it stops at,
  the filter as after the rows before; a count, a noise out of range);
- odometry_covariance against the model written independently here with numpy;
- the localizer fed its log in runs (logs.events.iter_events(runs=True)) against the same
  log one row at a time: the same trajectory file, byte for byte, the same counts and
  likelihood, with detections, bad rows skipped or raised, a latency, a field of view;
- TrajectoryWriter.write_rows against write_floats, and the written text reading back as
  the same doubles.
"""

import json
import math

import numpy as np
import pytest
import simulated_logs as sl
from cbuild import missing
from test_localizer import BASE, IDS, LANDMARKS, simulate

from anglestate.logs import events as ev
from anglestate.runtime import cbuild, se2
from anglestate.runtime.filters import PoseEKF
from anglestate.runtime.localizer import Localizer, LocalizerError, OdometryNoise
from anglestate.runtime.localizer.replay import run
from anglestate.runtime.localizer.rows import OdomRun

NOISE = (2e-3, 5e-4, 1e-3, 1e-5)  # along, cross, heading, heading_per_second
BACKENDS = ["python", "c"]


def _compiler():
    if cbuild.compiler() is None:
        missing("no C compiler ($CC or cc) for the C backend")


def _filter(backend):
    if backend == "c":
        _compiler()
    return PoseEKF(LANDMARKS, [1.0, -0.5, 0.3], np.diag([1e-3, 2e-3, 1e-3]), 0.01, landmark_ids=IDS, backend=backend)


def _rows(seed, count):
    """(times, deltas) of count odom rows after t = 1 s: small random displacements over
    random intervals of about 20 ms (one of them 0)."""
    rng = np.random.default_rng(seed)
    deltas = np.column_stack(
        [rng.normal(0.01, 0.005, count), rng.normal(0.0, 0.002, count), rng.normal(0, 0.01, count)]
    )
    steps = rng.uniform(0.01, 0.03, count)
    steps[count // 2] = 0.0
    return (1.0 + np.cumsum(steps)).tolist(), deltas.ravel().tolist()


def _model(twist, dt, noise):
    """The [odometry] model written here on its own: Σ = along L u uᵀ + cross L (I − u uᵀ),
    heading |ξψ| + heading_per_second dt (docs/localize.md)."""
    along, cross, heading, per_second = noise
    length = math.hypot(twist[0], twist[1])
    sigma = np.zeros((3, 3))
    if length > 0:
        u = np.array(twist[:2]) / length
        sigma[:2, :2] = along * length * np.outer(u, u) + cross * length * (np.eye(2) - np.outer(u, u))
    sigma[2, 2] = heading * abs(twist[2]) + per_second * max(dt, 0.0)
    return sigma


@pytest.mark.parametrize("backend", BACKENDS)
def test_predict_odometry_is_predict_of_each_row_to_the_bit(backend):
    count = PoseEKF.ODOMETRY_RUN - 3
    times, deltas = _rows(1, count)
    run_filter, row_filter = _filter(backend), _filter(backend)
    taken, states = run_filter._predict_odometry(1.0, times, deltas, NOISE)
    assert taken == count
    program, previous, width = row_filter._program, 1.0, PoseEKF.ODOMETRY_ROW
    for k in range(count):
        delta = deltas[3 * k : 3 * k + 3]
        twist = se2.log(np.array(delta)).tolist()
        status, sigma = program.odometry_covariance(twist, times[k] - previous, NOISE)
        previous = times[k]
        assert status == 0
        row_filter._predict_floats(delta, sigma)
        pose, covariance = row_filter.pose_and_covariance_floats()
        row = states[width * k : width * (k + 1)]
        assert row[0] == times[k] and list(row[1:4]) == list(pose) and list(row[4:13]) == list(covariance)
        assert list(row[13:]) == [sigma[0], sigma[4], sigma[8]]
    assert list(states[width * count :]) == [0.0] * (width * 3)
    assert run_filter.pose_and_covariance_floats() == row_filter.pose_and_covariance_floats()


def test_predict_odometry_gives_the_same_bits_in_c_and_python():
    times, deltas = _rows(2, PoseEKF.ODOMETRY_RUN)
    c, python = _filter("c"), _filter("python")
    assert c._predict_odometry(0.5, times, deltas, NOISE) == python._predict_odometry(0.5, times, deltas, NOISE)


@pytest.mark.parametrize("backend", BACKENDS)
def test_odometry_covariance_is_the_model(backend):
    program = _filter(backend)._program
    rng = np.random.default_rng(3)
    for twist in [(0.0, 0.0, 0.0), (0.0, 0.0, -0.2), (1e-170, -3e-171, 0.0), (3e200, 4e200, 0.1)] + [
        tuple(rng.normal(0.0, 0.1, 3)) for _ in range(20)
    ]:
        dt = float(rng.uniform(0.0, 0.1))
        status, sigma = program.odometry_covariance(list(twist), dt, NOISE)
        expected = _model(twist, dt, NOISE)
        assert status == 0
        np.testing.assert_allclose(np.reshape(sigma, (3, 3)), expected, rtol=1e-14, atol=0.0)
    assert program.odometry_covariance([0.1, 0.0, 0.0], -1.0, NOISE)[1][8] == 0.0  # max(dt, 0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_odometry_covariance_refuses_what_is_not_a_model(backend):
    program = _filter(backend)._program
    assert program.odometry_covariance([0.1, 0.0, 0.0], 0.1, (1e-3, -1e-9, 0.0, 0.0))[0] == 3  # ERR_ARGUMENT
    assert program.odometry_covariance([0.1, 0.0, 0.0], 0.1, (1e-3, math.nan, 0.0, 0.0))[0] == 1  # ERR_NONFINITE
    assert program.odometry_covariance([math.inf, 0.0, 0.0], 0.1, NOISE)[0] == 1
    assert program.odometry_covariance([0.1, 0.0, 0.0], math.nan, NOISE)[0] == 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_predict_odometry_stops_at_the_row_it_refuses(backend):
    times, deltas = _rows(4, 30)
    whole, first = _filter(backend), _filter(backend)
    bad = list(deltas)
    bad[3 * 17 + 2] = 2e9  # |dpsi| beyond MAX_ANGLE: predict refuses it
    taken, states = whole._predict_odometry(1.0, times, bad, NOISE)
    assert taken == 17
    assert first._predict_odometry(1.0, times[:17], deltas[: 3 * 17], NOISE)[1] == states
    assert whole.pose_and_covariance_floats() == first.pose_and_covariance_floats()
    nonfinite = list(deltas)
    nonfinite[3 * 5] = math.nan
    assert _filter(backend)._predict_odometry(1.0, times, nonfinite, NOISE)[0] == 5
    program, state = whole._program, whole._state
    assert program.predict_odometry(state, PoseEKF.ODOMETRY_RUN + 1, 1.0, times, deltas, NOISE)[:2] == (3, 0)
    assert program.predict_odometry(state, 2, 1.0, times, deltas, (1e-3, 1e-3, -1.0, 0.0))[:2] == (3, 0)
    assert whole.pose_and_covariance_floats() == first.pose_and_covariance_floats()  # untouched
    assert program.predict_odometry(state, 2, 1.0, [1.02, math.inf], deltas, NOISE)[:2] == (1, 1)


def test_the_localizer_noise_is_the_programs():
    noise = OdometryNoise(BASE.odometry)
    status, sigma = PoseEKF(
        LANDMARKS, [0, 0, 0], np.eye(3) * 1e-3, 0.01, backend="python"
    )._program.odometry_covariance([0.03, -0.01, 0.02], 0.02, noise.variances)
    assert status == 0 and tuple(sigma) == tuple(noise.flat(0.03, -0.01, 0.02, 0.02))


def _write(path, rows):
    with open(path, "w", encoding="utf-8") as handle:
        handle.write("t,kind,a,b,c\n")
        for row in rows:
            handle.write(ev._event_line(row) + "\n")


def _localized(events, landmarks, ids, config, runs, one_by_one, path):
    """(the localizer, trajectory.csv's bytes) of the log read in runs or row by row, with
    the run path switched off when ``one_by_one``."""
    with ev.TrajectoryWriter(path) as writer:
        localizer = Localizer(landmarks, ids, config, sink=writer.write_floats, sink_rows=writer.write_rows)
        if one_by_one:
            localizer._odometry_run = lambda *_: 0
        run(localizer, ev.iter_events(events, runs=runs))
    return localizer, path.read_bytes()


def _same_either_way(tmp_path, events, landmarks, ids, config):
    fast, text = _localized(events, landmarks, ids, config, True, False, tmp_path / "fast.csv")
    slow, reference = _localized(events, landmarks, ids, config, False, True, tmp_path / "slow.csv")
    assert text == reference
    assert fast.summary() == slow.summary() and fast.log_likelihood == slow.log_likelihood
    return fast


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_log_in_runs_is_the_log_row_by_row(tmp_path, backend):
    rows, *_ = simulate(5, duration=20.0)
    rows.insert(400, ev.OdomRow(rows[399].t + 1e-3, 50.0, 0.0, 0.0))  # implausible: skipped, counted
    rows.insert(700, ev.OdomRow(rows[699].t - 5.0, 0.01, 0.0, 0.0))  # late: skipped, counted
    events = tmp_path / "EVENTS.csv"
    _write(events, rows)
    if backend == "c":
        _compiler()
    config = BASE.updated(
        {"filter": {"latency": 0.0, "backend": backend, "bad_rows": "skip"}, "odometry": {"max_speed": 5.0}}
    )
    fast = _same_either_way(tmp_path, events, LANDMARKS, IDS, config)
    counts = fast.counts
    assert counts["skipped_implausible"] == 1 and counts["skipped_late"] == 1
    assert counts["odom_rows"] == sum(isinstance(r, ev.OdomRow) for r in rows)


def test_runs_are_taken_in_one_call_where_nothing_else_needs_the_rows(tmp_path):
    rows, *_ = simulate(6, duration=20.0, detection_rate=5.0)
    events = tmp_path / "EVENTS.csv"
    _write(events, rows)
    config = BASE.updated({"filter": {"latency": 0.0, "type": "pose"}})
    localizer = Localizer(LANDMARKS, IDS, config, sink=lambda *_: None, sink_rows=lambda *_: None)
    calls = []
    original = localizer._odometry_run
    localizer._odometry_run = lambda *a: calls.append(original(*a)) or calls[-1]
    run(localizer, ev.iter_events(events, runs=True))
    odom = localizer.counts["odom_rows"]
    assert sum(calls) > 0.8 * odom  # most rows: all but those that end an interval with a detection
    assert max(calls) <= PoseEKF.ODOMETRY_RUN
    assert localizer.recorder.tracked_rows == odom  # every row with a pose (an [initial] pose)
    for changes in ({"filter": {"latency": 0.2}}, {"filter": {"type": "angular"}}):  # rows held; no such call
        other = Localizer(LANDMARKS, IDS, config.updated(changes), sink=lambda *_: None, sink_rows=lambda *_: None)
        calls.clear()
        other._odometry_run = lambda *a, other=other: calls.append(type(other)._odometry_run(other, *a)) or calls[-1]
        run(other, ev.iter_events(events, runs=True))
        assert calls and not any(calls)


def test_a_bad_row_in_a_run_raises_what_it_raises_row_by_row(tmp_path):
    rows, *_ = simulate(7, duration=10.0)
    rows.insert(300, ev.OdomRow(rows[299].t + 1e-3, 50.0, 0.0, 0.0))
    events = tmp_path / "EVENTS.csv"
    _write(events, rows)
    config = BASE.updated({"filter": {"latency": 0.0, "bad_rows": "error"}, "odometry": {"max_speed": 5.0}})
    messages = []
    for runs in (True, False):
        with pytest.raises(LocalizerError) as raised:
            run(Localizer(LANDMARKS, IDS, config, sink=lambda *_: None, sink_rows=lambda *_: None),
                ev.iter_events(events, runs=runs))  # fmt: skip
        messages.append(str(raised.value))
    assert messages[0] == messages[1] and "row 302" in messages[0]  # the header is line 1


def test_a_mounted_sensor_with_a_field_of_view_in_runs(tmp_path):
    """The real features' simulated log (a mount, ±32°, heavy tails; no [initial]: the start
    found; its odometry delay not modelled, as latency 0 allows none), with the run path
    open once the track runs."""
    rows, *_ = sl.simulate(8, duration=30.0)
    events = tmp_path / "EVENTS.csv"
    _write(events, rows)
    config = sl.CONFIG.updated({"filter": {"latency": 0.0}, "odometry": {"delay": 0.0}})
    fast = _same_either_way(tmp_path, events, sl.LANDMARKS, sl.IDS, config)
    assert fast.counts["initializations"] >= 1


def test_runs_expand_to_the_rows_read_one_by_one(tmp_path):
    rows, *_ = simulate(9, duration=5.0)
    events = tmp_path / "EVENTS.csv"
    _write(events, rows)
    for chunk in (7, 16384):
        expanded = []
        for item in ev.iter_events(events, runs=True, chunk=chunk):
            expanded.extend(item.rows() if type(item) is OdomRun else [item])
        assert expanded == list(ev.iter_events(events, chunk=chunk))


@pytest.mark.parametrize("ending", ["\n", "\r\n"])
def test_runs_read_what_rows_read_around_odd_lines(tmp_path, ending):
    """Stretches of odom lines broken by what the reader takes line by line: a bearing, a
    blank line, spaces around a number, exponents, a last line without its newline; and
    a field float() refuses or a sixth field (the same error at its line either way)."""
    lines = ["t,kind,a,b,c", "0.0,odom,0,0,0", "0.1,odom,1e-3,-2E-4,0.5", "0.2,odom, 0.01 ,0,0", "0.2,bearing,3,0.25",
             "0.3,odom,0.02,0,0", "", "0.4,odom,0.02,0,0", "0.5,odom,0.02,0,0", "0.6,odom,0.03,0.0,-1e-2"]  # fmt: skip
    path = tmp_path / "EVENTS.csv"
    for bad in (None, "0.45,odom,0.02,x,0", "0.45,odom,0.02,0,0,7", ",odom,0,0,0"):
        body = lines if bad is None else [*lines[:8], bad, *lines[8:]]
        path.write_bytes(ending.join(body).encode())
        outcomes = []
        for runs, worker in ((True, False), (False, False), (True, True), (False, True)):
            read = []
            try:
                for item in ev.iter_events(path, runs=runs, chunk=4, worker=worker):
                    read.extend(item.rows() if type(item) is OdomRun else [item])
            except ev.LogFormatError as error:
                read.append(str(error))
            outcomes.append(read)
        assert outcomes[0] == outcomes[1] == outcomes[2] == outcomes[3]
        assert (bad is None) == (type(outcomes[0][-1]) is not str)


def test_the_reader_process_gives_the_rows_and_the_errors_of_one_process(tmp_path):
    rows, *_ = simulate(11, duration=5.0)
    rows.append(ev.BearingRow(rows[-1].t, None, 0.5, 3.25))  # unidentified, with a range
    rows.append(ev.BearingRow(rows[-1].t, -7, 0.5))  # a negative id
    path = tmp_path / "EVENTS.csv"
    _write(path, rows)
    for finite in (False, True):
        assert list(ev.iter_events(path, runs=True, worker=True, finite=finite)) == list(
            ev.iter_events(path, runs=True, finite=finite)
        )
    for absent in (tmp_path / "none.csv", tmp_path):
        messages = []
        for worker in (False, True):
            with pytest.raises(ev.LogFormatError) as raised:
                list(ev.iter_events(absent, worker=worker))
            messages.append(str(raised.value))
        assert messages[0] == messages[1]
    stopped = ev.iter_events(path, runs=True, worker=True)
    next(stopped)
    stopped.close()  # the reader process is stopped, not left behind


@pytest.mark.parametrize("worker", [False, True])
def test_write_rows_writes_what_write_floats_writes(tmp_path, worker):
    rng = np.random.default_rng(10)
    width = PoseEKF.ODOMETRY_ROW
    rows = rng.normal(0.0, 1.0, (40, width))
    rows[:, 0] = np.cumsum(rng.uniform(0.0, 0.1, 40))
    states = rows.ravel().tolist()
    with ev.TrajectoryWriter(tmp_path / "a.csv", chunk=16, worker=worker) as writer:
        writer.write_rows(states[: width * 25], 25, width, "tracking")
        writer.write_floats(9.0, None, None, "lost")
        writer.write_rows(states[width * 25 :], 15, width, "tracking")
    with ev.TrajectoryWriter(tmp_path / "b.csv", chunk=16) as writer:
        for k, row in enumerate(rows.tolist()):
            writer.write_floats(row[0], row[1:4], row[4:13], "tracking")
            if k == 24:
                writer.write_floats(9.0, None, None, "lost")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    t, poses, covariances, modes = ev.read_trajectory(tmp_path / "a.csv")
    assert np.isnan(poses[25]).all() and modes[25] == "lost" and modes.count("tracking") == 40
    kept = np.delete(np.arange(41), 25)
    assert t[kept].tolist() == rows[:, 0].tolist()
    assert (poses[kept] == rows[:, 1:4]).all()  # 17 significant digits read back as the same doubles
    upper = covariances[kept][:, [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
    assert (upper == rows[:, [4, 5, 6, 8, 9, 12]]).all()


def test_a_worker_that_cannot_write_is_one_error(tmp_path):
    writer = ev.TrajectoryWriter(tmp_path / "missing" / "a.csv", worker=True)
    writer.write_floats(1.0, None, None, "lost")
    with pytest.raises(OSError, match="a.csv: No such file or directory"):
        writer.close()
    with pytest.raises(FileNotFoundError):
        ev.TrajectoryWriter(tmp_path / "missing" / "b.csv")


def test_localize_in_three_processes_writes_what_one_writes(tmp_path, monkeypatch):
    """`anglestate localize` on a log above PARALLEL_BYTES (lowered here) reads it and writes
    its trajectory in two more processes: the same trajectory.csv and counts as in one."""
    from anglestate.cli import localize
    from anglestate.cli.main import main

    rows, *_ = simulate(12, duration=10.0, detection_rate=5.0)
    events = tmp_path / "EVENTS.csv"
    _write(events, rows)
    landmarks = tmp_path / "LANDMARKS.csv"
    ev.write_landmarks(landmarks, IDS, LANDMARKS)
    config = tmp_path / "CONFIG.toml"
    config.write_text(
        '[filter]\ntype = "pose"\nlatency = 0.0\n[initial]\npose = [1.5, 0.0, 1.5707963267948966]\n'
        "sigma = [0.01, 0.01, 0.01]\n"
    )
    outputs = []
    for limit in (1 << 40, 0):
        monkeypatch.setattr(localize, "PARALLEL_BYTES", limit)
        folder = tmp_path / f"out{limit}"
        arguments = ["localize", str(events), "--landmarks", str(landmarks), "--config", str(config)]
        assert main([*arguments, "--output", str(folder), "--no-figures", "--no-progress"]) == 0
        summary = json.loads((folder / "summary.json").read_text())
        outputs.append(((folder / "trajectory.csv").read_bytes(), summary["counts"]))
    assert outputs[0] == outputs[1] and outputs[0][1]["odom_rows"] == 501


def test_the_program_takes_a_run_of_no_rows_and_a_variance_of_zero():
    """The pose program's predict_odometry takes count 0 (nothing predicted, OK) and
    refuses -1; its noise check takes each of the four variances at exactly 0 and refuses
    each one just below it (the others positive)."""
    f = _filter("python")
    program = f._program
    assert program.predict_odometry(f._state, 0, 1.0, [], [], NOISE)[:2] == (program.OK, 0)
    assert program.predict_odometry(f._state, -1, 1.0, [], [], NOISE)[0] == program.ERR_ARGUMENT
    for k in range(4):
        noise = list(NOISE)
        noise[k] = 0.0
        assert program.checked_noise(tuple(noise)) == program.OK, noise
        noise[k] = -1e-12
        assert program.checked_noise(tuple(noise)) == program.ERR_ARGUMENT, noise


def test_a_row_older_than_a_run_s_last_is_late():
    """After a run of three odom rows taken in one program call (latency 0, a pose track), a row
    stamped between the run's last two is late, refused naming the run's last time (not the
    one before it)."""
    loc = Localizer(LANDMARKS, IDS, BASE.updated({"filter": {"latency": 0.0, "type": "pose"}}))
    loc.add_odometry(1.0, 0.0, 0.0, 0.0)
    loc.add_odometry_run([1.1, 1.2, 1.3], [0.01, 0.0, 0.001] * 3)
    assert loc.counts["odom_rows"] == 4
    with pytest.raises(LocalizerError, match=r"time 1\.25 s is before 1\.3 s"):
        loc.add_odometry(1.25, 0.01, 0.0, 0.0)


def _spaced_rows(seed, count):
    """_rows' displacements with their rows 20 ms apart after t = 1 s (no interval of 0 s:
    the queue refuses a move in it)."""
    _, deltas = _rows(seed, count)
    return (1.0 + 0.02 * np.arange(1, count + 1)).tolist(), deltas


RUN_PATH = BASE.updated({"filter": {"latency": 0.0, "type": "pose", "backend": "python"}})
"""A pose track at latency 0: the run path applies."""


def _run_and_row_by_row(seed, count, options):
    """Two localizers on RUN_PATH (options("run") and options("row") their keywords),
    after a still first row at 1 s, fed the same _spaced_rows: one as one
    add_odometry_run, the other by add_odometry of each."""
    times, deltas = _spaced_rows(seed, count)
    run_loc, row_loc = (Localizer(LANDMARKS, IDS, RUN_PATH, **options(way)) for way in ("run", "row"))
    for loc in (run_loc, row_loc):
        loc.add_odometry(1.0, 0.0, 0.0, 0.0)
    run_loc.add_odometry_run(times, deltas)
    for k, t in enumerate(times):
        row_loc.add_odometry(t, *deltas[3 * k : 3 * k + 3])
    return run_loc, row_loc


def test_the_run_path_s_trajectory_is_the_one_row_at_a_time_trajectory():
    """A pose track at latency 0 fed 40 odom rows as one add_odometry_run records, row for
    row, the times, poses and covariances that add_odometry of each row records (the run's
    rows written from the program's states, Recorder.rows)."""
    run_loc, row_loc = _run_and_row_by_row(4, 40, options=lambda way: {})
    a, b = run_loc.trajectory, row_loc.trajectory
    assert len(a) == len(b) == 41
    for (ta, pa, ca, ma), (tb, pb, cb, mb) in zip(a, b):
        assert (ta, ma) == (tb, mb) and pa.tolist() == pb.tolist() and ca.tolist() == cb.tolist()


def test_the_run_path_s_rows_reach_a_sink_as_one_row_at_a_time_s():
    """With a sink (and no sink_rows) the run's rows are passed to it one by one, each
    (t, pose 3 floats, covariance 9 floats, "tracking") as add_odometry of each row passes
    them."""
    got = {"run": [], "row": []}
    _run_and_row_by_row(5, 30, options=lambda way: {"sink": lambda *row: got[way].append(row)})
    assert len(got["run"]) == len(got["row"]) == 31
    for (ta, pa, ca, ma), (tb, pb, cb, mb) in zip(got["run"], got["row"]):
        assert (ta, ma) == (tb, mb) == (ta, "tracking")
        assert list(pa) == list(pb) and len(pa) == 3 and list(ca) == list(cb) and len(ca) == 9


def test_the_run_path_holds_a_run_under_a_latency_and_takes_a_first_run():
    """With a latency the queue holds a run like any row (a detection between the run's
    rows, within the latency, is taken in time order: no late row, the run not taken at
    once); a run as the log's first rows is taken (latency 0, a pose track)."""
    times, deltas = _spaced_rows(6, 20)
    held = Localizer(LANDMARKS, IDS, BASE.updated({"filter": {"latency": 0.5, "type": "pose"}}))
    held.add_odometry(1.0, 0.0, 0.0, 0.0)
    held.add_odometry_run(times, deltas)
    held.add_bearing(1.05, IDS[0], 0.3)  # between the run's rows, 0.35 s before its last
    held.finish()
    assert held.counts["skipped_late"] == 0 and held.counts["with_id"] == 1
    first = Localizer(LANDMARKS, IDS, BASE.updated({"filter": {"latency": 0.0, "type": "pose"}}))
    first.add_odometry_run([1.0, *times], [0.0, 0.0, 0.0, *deltas])  # the log's first row: no interval, no move
    assert first.counts["odom_rows"] == len(times) + 1


def test_the_queue_takes_no_run_before_its_first_row_nor_under_a_latency():
    """EventQueue.run_release: None (one by one) before any row was taken, and at a latency
    even with nothing held; a run after a first row at latency 0 is released with its times,
    shifted by the queue's delay."""
    from anglestate.runtime.localizer.event_queue import EventQueue

    def queue(latency, delay=0.0):
        return EventQueue(latency, delay, "error", {}, {"odom_rows": 0}, lambda *a: None, lambda *a: None)

    times, deltas = [1.02, 1.04], [0.01, 0.0, 0.001] * 2
    assert queue(0.0).run_release(times, deltas, 0, 2) is None  # no row taken yet
    later = queue(0.5)
    later._last_key, later._previous_odom_t = (1.0, 1), 1.0  # as after a first odom row, nothing held
    assert later.run_release(times, deltas, 0, 2) is None
    now = queue(0.0)
    now._last_key, now._previous_odom_t = (1.0, 1), 1.0
    assert now.run_release(times, deltas, 0, 2) == times
    shifted = queue(0.0, delay=0.2)  # a queue's own delay (the configuration keeps it within the latency)
    shifted._last_key, shifted._previous_odom_t = (1.0, 1), 1.0
    assert shifted.run_release(times, deltas, 0, 2) == [t + 0.2 for t in times]
