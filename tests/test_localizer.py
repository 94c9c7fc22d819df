"""The time-stamped localizer (runtime.localizer, issue #13), its parts composed: exactness for in-order data,
the latency window, bad rows, the odometry split, association of identical reflectors
with clutter, start-up without a pose, and `anglestate localize` end to end.

The logs are simulated here, in closed form: a robot driving a circle inside a ring of
reflectors, odometry rows whose noise is drawn from the localizer's own [odometry] model
(so the filter's model is the truth's), a rotating laser's detections with Gaussian noise,
and, for the clutter tests, spurious detections: reflections from shiny surfaces where no
landmark is. A reflection that lines up within 0.05 rad with a landmark's true bearing is
indistinguishable from it by bearing alone; the simulated ones here are kept clear of that
(tests/test_clutter.py draws them uniformly, near the true bearings too).
"""

import json
import math

import numpy as np
import pytest

from anglestate.cli.main import main
from anglestate.logs import events as ev
from anglestate.runtime import se2
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.filters import AngularStateEKF, PoseEKF
from anglestate.runtime.localizer import (
    FilterConfig,
    InitialConfig,
    Localizer,
    LocalizerConfig,
    LocalizerError,
    OdometryConfig,
    OdometryNoise,
    split_interval,
)
from anglestate.runtime.triangulation import wrap_angle

LANDMARKS = np.array([[4.0, 0.0], [1.2, 3.8], [-3.3, 2.4], [-3.2, -2.5], [1.3, -3.8]])
IDS = [11, 12, 13, 14, 15]
ODOMETRY = OdometryConfig(along=2e-4, cross=1e-4, heading=4e-4, heading_per_second=1e-5)
NOISE = OdometryNoise(ODOMETRY)
SIGMA = 2e-3
BASE = LocalizerConfig(
    filter=FilterConfig(bearing_sigma=SIGMA, gate_probability=0.99, latency=0.2),
    odometry=ODOMETRY,
    initial=InitialConfig(pose=(1.5, 0.0, math.pi / 2), sigma=(0.01, 0.01, 0.01)),
)
"""The tests' configuration: the simulation's noise, the true start known to 1 cm, 0.01 rad."""
CLEARANCE = 0.05  # rad: how far a simulated spurious reflection is from every true bearing


SPEED, RADIUS = 0.4, 1.5  # the simulated robot drives a circle about the origin


def truth(t):
    """The simulated robot's pose at time t (closed form)."""
    angle = SPEED / RADIUS * t
    return np.array([RADIUS * math.cos(angle), RADIUS * math.sin(angle), wrap_angle(angle + math.pi / 2)])


def simulate(
    seed,
    duration=30.0,
    odom_rate=50.0,
    detection_rate=40.0,
    clutter=0.0,
    ids=True,
    landmarks=LANDMARKS,
    max_range=None,
    clearance=CLEARANCE,
    near_share=0.0,
):
    """(rows in time order, truth times, truth poses, the indices of the spurious rows);
    max_range: only landmarks this near are detected. A spurious detection is uniform over
    the bearings at least ``clearance`` from every true one (0: uniform over the circle);
    with probability ``near_share`` it is uniform within CLEARANCE of a random true bearing
    instead."""
    rng = np.random.default_rng(seed)
    rows, spurious = [], {}
    t_odom = np.arange(0.0, duration + 1e-9, 1.0 / odom_rate)
    rows.append(ev.OdomRow(0.0, 0.0, 0.0, 0.0))
    for a, b in zip(t_odom[:-1], t_odom[1:]):
        true = se2.between(truth(a), truth(b))
        covariance = NOISE.covariance(se2.log(true), b - a)
        noisy = true + rng.multivariate_normal(np.zeros(3), covariance)
        rows.append(ev.OdomRow(float(b), *map(float, noisy)))
    t = 0.013
    while t < duration:
        pose = truth(t)
        bearings = wrap_angle(np.arctan2(landmarks[:, 1] - pose[1], landmarks[:, 0] - pose[0]) - pose[2])
        near = np.flatnonzero(np.hypot(*(landmarks - pose[:2]).T) <= (math.inf if max_range is None else max_range))
        if rng.random() < clutter:
            while True:
                z = rng.uniform(-math.pi, math.pi)
                if near_share and rng.random() < near_share:  # (no draw when 0: the runs as before)
                    z = bearings[rng.integers(len(bearings))] + rng.uniform(-CLEARANCE, CLEARANCE)
                if np.abs(wrap_angle(z - bearings)).min() > clearance:
                    break
            rows.append(ev.BearingRow(float(t), None, float(z)))
            spurious[id(rows[-1])] = True
        else:
            k = int(near[rng.integers(len(near))])
            z = bearings[k] + rng.normal(0.0, SIGMA)
            rows.append(ev.BearingRow(float(t), IDS[k] if ids else None, float(wrap_angle(z))))
        t += rng.exponential(1.0 / detection_rate)
    rows.sort(key=lambda r: (r.t, isinstance(r, ev.OdomRow)))
    spurious = {k for k, r in enumerate(rows) if id(r) in spurious}
    times = t_odom
    return rows, times, np.array([truth(s) for s in times]), spurious


def _localizer(record=False, landmarks=LANDMARKS, ids=IDS, **changes):
    """A Localizer on BASE with {table: {key: value}} changes (initial=None: no [initial])."""
    return Localizer(landmarks, ids, BASE.updated(changes), record=record)


def _feed(loc, rows, lines=None):
    for k, row in enumerate(rows):
        line = k if lines is None else lines[k]
        if isinstance(row, ev.OdomRow):
            loc.add_odometry(row.t, row.dx, row.dy, row.dpsi, row=line)
        else:
            loc.add_bearing(row.t, row.landmark, row.bearing, row=line)
    return loc.finish()


def _plain_loop(rows, cls):
    """The reference: sorted rows, each odometry interval cut at its detections' times by
    the constant twist, predict then update; one pose per odom row."""
    ekf = cls(
        LANDMARKS, [1.5, 0.0, math.pi / 2], np.diag([1e-4, 1e-4, 1e-4]), SIGMA, gate_probability=0.99, landmark_ids=IDS
    )
    poses, pending, previous = [], [], None
    for row in rows:
        if isinstance(row, ev.BearingRow):
            pending.append(row)
            continue
        if previous is None:
            delta = np.array([row.dx, row.dy, row.dpsi])
            ekf.predict(delta, NOISE.covariance(se2.log(delta), 0.0))
            for d in pending:
                ekf.update(d.landmark, d.bearing)
        else:
            delta = np.array([row.dx, row.dy, row.dpsi])
            dt = row.t - previous
            twist = se2.log(delta)
            if not pending:
                ekf.predict(delta, NOISE.covariance(twist, dt))
            done = 0.0
            for d in pending:
                s = (d.t - previous) / dt
                if s < 1.0:
                    ekf.predict(se2.exp(twist * (s - done)), NOISE.covariance(twist * (s - done), dt * (s - done)))
                    done = s
                elif done < 1.0:  # at the odom row's time: after the whole interval
                    ekf.predict(
                        se2.exp(twist * (1.0 - done)), NOISE.covariance(twist * (1.0 - done), dt * (1.0 - done))
                    )
                    done = 1.0
                ekf.update(d.landmark, d.bearing)
            if pending and done < 1.0:
                ekf.predict(se2.exp(twist * (1.0 - done)), NOISE.covariance(twist * (1.0 - done), dt * (1.0 - done)))
        pending, previous = [], row.t
        poses.append(ekf.pose_and_covariance())
    return poses


@pytest.mark.parametrize("cls, name", [(AngularStateEKF, "angular"), (PoseEKF, "pose")])
def test_in_order_data_equals_a_plain_predict_update_loop_exactly(cls, name):
    rows, *_ = simulate(1, duration=8.0)
    reference = _plain_loop(rows, cls)
    for latency in (0.0, 0.3):
        loc = _feed(_localizer(filter={"type": name, "latency": latency}), rows)
        assert len(loc.trajectory) == len(reference)
        for (_, pose, cov, state), (ref_pose, ref_cov) in zip(loc.trajectory, reference):
            assert state == "tracking"
            assert np.array_equal(pose, ref_pose) and np.array_equal(cov, ref_cov)


def test_shuffled_within_the_latency_window_gives_the_in_order_result():
    rows, *_ = simulate(2, duration=8.0)
    in_order = _feed(_localizer(filter={"latency": 0.15}), rows)
    rng = np.random.default_rng(5)
    arrival = [r.t + (rng.uniform(0.0, 0.1) if isinstance(r, ev.BearingRow) else 0.0) for r in rows]
    order = np.argsort(arrival, kind="stable")
    shuffled = [rows[k] for k in order]
    assert shuffled != rows
    out = _feed(_localizer(filter={"latency": 0.15}), shuffled)
    assert len(out.trajectory) == len(in_order.trajectory)
    for a, b in zip(out.trajectory, in_order.trajectory):
        assert a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])


def test_late_beyond_the_window_is_an_error_naming_the_row_or_a_counted_skip():
    rows, *_ = simulate(3, duration=3.0)
    late = ev.BearingRow(1.0, IDS[0], 0.1)
    position = next(k for k, r in enumerate(rows) if r.t > 2.0)
    bad = rows[:position] + [late] + rows[position:]
    with pytest.raises(LocalizerError, match=rf"^row {position}: time 1.0 s is before"):
        _feed(_localizer(filter={"latency": 0.5}), bad)
    loc = _feed(_localizer(filter={"latency": 0.5, "bad_rows": "skip"}), bad)
    assert loc.counts["skipped_late"] == 1
    assert loc.counts["bearing_rows"] == sum(isinstance(r, ev.BearingRow) for r in bad)


@pytest.mark.parametrize(
    "row, count, message",
    [
        (ev.BearingRow(0.5, IDS[0], math.nan), "skipped_nonfinite", "non-finite"),
        (ev.OdomRow(math.nan, 0.0, 0.0, 0.0), "skipped_nonfinite", "non-finite"),
        (ev.BearingRow(0.5, 99, 0.1), "skipped_unknown_id", "landmark id 99 is not on the map"),
    ],
)
def test_nan_and_unknown_ids_are_an_error_naming_the_row_or_a_counted_skip(row, count, message):
    rows, *_ = simulate(4, duration=2.0)
    bad = rows[:10] + [row] + rows[10:]
    with pytest.raises(LocalizerError, match=f"^row 10: .*{message}"):
        _feed(_localizer(), bad)
    loc = _feed(_localizer(filter={"bad_rows": "skip"}), bad)
    assert loc.counts[count] == 1


def test_split_interval_composes_to_the_whole_and_its_variances_add_up():
    delta = np.array([0.05, 0.01, 0.08])
    parts = split_interval(delta, 0.1, [0.25, 0.6], NOISE)
    assert len(parts) == 3
    pose = np.zeros(3)
    for part, _, _ in parts:
        pose = se2.compose(pose, part)
    assert np.allclose(pose, delta, atol=1e-15)
    whole = NOISE.covariance(se2.log(delta), 0.1)
    total = sum(c for _, c, _ in parts)
    assert np.allclose(total, whole, rtol=1e-12, atol=0)
    assert math.isclose(sum(dt for *_, dt in parts), 0.1)
    (only,) = split_interval(delta, 0.1, [], NOISE)
    assert only[0] is not None and np.array_equal(only[0], delta)


def _nees_inside(loc, times, poses):
    index = {t: k for k, t in enumerate(times.tolist())}
    low, high = chi2_quantile(0.025, 3), chi2_quantile(0.975, 3)
    inside = []
    for t, pose, cov, _ in loc.trajectory:
        if pose is None:
            continue
        e = pose - poses[index[t]]
        e[2] = wrap_angle(e[2])
        nees = float(e @ np.linalg.solve(cov, e))
        inside.append(low <= nees <= high)
    return np.mean(inside), len(inside)


@pytest.mark.parametrize("name", ["angular", "pose"])
def test_unidentified_reflectors_with_clutter_and_latency(name):
    """10 % spurious detections, no ids, detections up to 0.1 s late: none of the spurious
    ones associated, and the NEES inside its 95 % band at least 90 % of the time."""
    for seed in (10, 11):
        rows, times, poses, spurious = simulate(seed, duration=40.0, clutter=0.1, ids=False)
        rng = np.random.default_rng(seed)
        arrival = [r.t + (rng.uniform(0.0, 0.1) if isinstance(r, ev.BearingRow) else 0.0) for r in rows]
        order = np.argsort(arrival, kind="stable")
        loc = _localizer(filter={"type": name, "latency": 0.1}, record=True)
        _feed(loc, [rows[k] for k in order], lines=[int(k) for k in order])
        outcomes = {row: (outcome, index) for row, outcome, index in loc.decisions}
        assert len(spurious) > 50
        assert all(outcomes[row][0] in ("rejected", "ambiguous") for row in spurious)
        true = [row for row in outcomes if row not in spurious]
        associated = [row for row in true if outcomes[row][0] == "associated"]
        assert len(associated) > 0.9 * len(true)
        assert loc.counts["associated"] == len(associated) and loc.counts["lost"] == 0
        share, count = _nees_inside(loc, times, poses)
        assert count == len(times) and share >= 0.9, share


@pytest.mark.parametrize("ids", [True, False])
def test_start_up_without_an_initial_pose_finds_it(ids):
    rows, times, poses, _ = simulate(20, duration=20.0, ids=ids)
    loc = _feed(_localizer(initial=None, association={"min_inliers": 8}), rows)
    assert loc.counts["initializations"] == 1 and loc.counts["lost"] == 0
    found = loc.summary()["first_pose_after_s"]
    assert found is not None and found < 2.0
    states = [s for *_, s in loc.trajectory]
    assert states[0] == "searching" and states[-1] == "tracking"
    tracked = [(t, p) for t, p, _, s in loc.trajectory if s == "tracking"]
    index = {t: k for k, t in enumerate(times.tolist())}
    errors = [np.hypot(*(p[:2] - poses[index[t], :2])) for t, p in tracked]
    assert max(errors) < 0.05
    share, _ = _nees_inside(loc, times, poses)
    assert share >= 0.85


SYMMETRIC = np.array([[4.0, 0.0], [1.0, 3.5], [-2.5, 2.0], [-4.0, 0.0], [-1.0, -3.5], [2.5, -2.0]])
"""Symmetric under a half turn about the origin: a pose and its half-turned twin see the
same bearings, and with the same odometry keep seeing them."""


@pytest.mark.parametrize("odd", [False, True])
def test_the_start_up_without_ids_waits_while_two_poses_explain_the_detections(odd):
    """Without ids, on a map symmetric under a half turn, the truth and its twin explain
    every detection equally well: the start-up must not pick one. One more landmark, in
    range (5 m) only from t ≈ 4 s, breaks the tie: the start then comes after its first
    detection, at the true pose."""
    landmarks = np.vstack([SYMMETRIC, [[0.0, 6.2]]]) if odd else SYMMETRIC
    rows, times, poses, _ = simulate(22, duration=14.0, ids=False, landmarks=landmarks, max_range=5.0)
    loc = _localizer(
        landmarks=landmarks,
        ids=None,
        filter={"type": "pose"},
        sensor={"range": [0.0, 5.0]},
        association={"min_inliers": 8},
        initial=None,
    )
    _feed(loc, rows)
    if not odd:
        assert loc.counts["initializations"] == 0
        assert loc.counts["while_searching"] == loc.counts["bearing_rows"]
        assert {s for *_, s in loc.trajectory} == {"searching"}
        return
    tie_broken = min(
        r.t
        for r in rows
        if isinstance(r, ev.BearingRow) and abs(r.bearing - _bearing_to(poses, times, r.t, landmarks[-1])) < 5 * SIGMA
    )
    assert tie_broken > 3.0
    found = loc.first_pose_time
    assert loc.counts["initializations"] == 1 and loc.counts["lost"] == 0
    assert found > tie_broken
    tracked = [(t, p) for t, p, _, s in loc.trajectory if s == "tracking"]
    index = {t: k for k, t in enumerate(times.tolist())}
    assert max(np.hypot(*(p[:2] - poses[index[t], :2])) for t, p in tracked) < 0.05


def _symmetric_start(**association):
    landmarks = np.vstack([SYMMETRIC, [[0.0, 6.2]]])
    rows, times, poses, _ = simulate(22, duration=14.0, ids=False, landmarks=landmarks, max_range=5.0)
    loc = _localizer(
        landmarks=landmarks,
        ids=None,
        filter={"type": "pose"},
        sensor={"range": [0.0, 5.0]},
        association={"min_inliers": 8, **association},
        initial=None,
    )
    return loc, rows


def test_a_larger_lead_waits_longer_and_is_not_cut_short_by_the_pruning():
    """lead = 30 nats is above the pruning distance (20): the runner-up must be kept until
    the best leads by 30, so the start comes later than with lead = 20."""
    starts = {}
    for lead in (20.0, 30.0):
        loc, rows = _symmetric_start(lead=lead)
        _feed(loc, rows)
        assert loc.counts["initializations"] == 1
        starts[lead] = loc.first_pose_time
    assert starts[30.0] > starts[20.0]


def test_a_candidate_whose_filter_fails_is_dropped_and_the_start_up_goes_on():
    loc, rows = _symmetric_start()
    half = next(k for k, r in enumerate(rows) if r.t > 2.0)
    _feed_part = rows[:half]
    for k, row in enumerate(_feed_part):
        if isinstance(row, ev.OdomRow):
            loc.add_odometry(row.t, row.dx, row.dy, row.dpsi, row=k)
        else:
            loc.add_bearing(row.t, row.landmark, row.bearing, row=k)
    assert len(loc.search.candidates) >= 2 and loc.filter is None
    broken = loc.search.candidates[0].filter

    def fail(*_):
        raise ValueError("a filter that cannot go on")

    broken._predict_floats = fail
    for k, row in enumerate(rows[half:], start=half):
        if isinstance(row, ev.OdomRow):
            loc.add_odometry(row.t, row.dx, row.dy, row.dpsi, row=k)
        else:
            loc.add_bearing(row.t, row.landmark, row.bearing, row=k)
    loc.finish()
    assert all(c.filter is not broken for c in loc.search.candidates) and loc.filter is not broken
    assert loc.counts["initializations"] == 1


def _bearing_to(poses, times, t, landmark):
    pose = poses[min(np.searchsorted(times, t), len(times) - 1)]
    return math.atan2(landmark[1] - pose[1], landmark[0] - pose[0]) - pose[2]


@pytest.mark.parametrize("ids", [True, False])
def test_a_lost_track_is_found_again(ids):
    """The odometry jumps 1 m sideways (a kidnapped robot): detections are refused in a row,
    the track is suspect (issue 27: not dropped), and it, inflated, or a rival that replaces
    it (without ids: the hypothesis search's candidates) finds the pose again."""
    rows, times, poses, _ = simulate(21, duration=20.0, ids=ids)
    k = next(i for i, r in enumerate(rows) if isinstance(r, ev.OdomRow) and r.t >= 8.0)
    rows[k] = rows[k]._replace(dy=rows[k].dy + 1.0)  # 50 m/s: above the default odometry.max_speed
    loc = _feed(_localizer(odometry={"max_speed": 100.0}), rows)
    assert loc.counts["suspicions"] >= 1 and loc.counts["initializations"] == 1 + loc.counts["lost"]
    t, pose, _, state = loc.trajectory[-1]
    assert state == "tracking" and np.hypot(*(pose[:2] - poses[-1, :2])) < 0.05


# ---- the CLI --------------------------------------------------------------------------------


def _write_log(folder, seed=30, duration=6.0, ids=True):
    rows, times, poses, _ = simulate(seed, duration=duration, ids=ids)
    ev.write_events(folder / "EVENTS.csv", rows)
    ev.write_landmarks(folder / "LANDMARKS.csv", IDS, LANDMARKS)
    ev.write_truth(folder / "TRUTH.csv", times, poses)
    (folder / "CONFIG.toml").write_text(
        "[filter]\nbearing_sigma = 0.002\nlatency = 0.1\n"
        "[odometry]\nalong = 2e-4\ncross = 1e-4\nheading = 4e-4\nheading_per_second = 1e-5\n"
        "[initial]\npose = [1.5, 0.0, 1.5707963]\nsigma = [0.01, 0.01, 0.01]\n"
    )
    return rows


@pytest.mark.parametrize("options", [[], ["--filter", "pose", "--no-ids", "--no-initial"]])
def test_cli_end_to_end(tmp_path, capsys, options):
    rows = _write_log(tmp_path)
    out = tmp_path / "out"
    status = main(
        [
            "localize",
            str(tmp_path / "EVENTS.csv"),
            "--landmarks",
            str(tmp_path / "LANDMARKS.csv"),
            "--config",
            str(tmp_path / "CONFIG.toml"),
            "--truth",
            str(tmp_path / "TRUTH.csv"),
            "--output",
            str(out),
            *options,
        ]
    )
    assert status == 0, capsys.readouterr().err
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t,x,y,psi,cov_xx")
    t, poses, covs, modes = ev.read_trajectory(out / "trajectory.csv")
    assert len(t) == sum(isinstance(r, ev.OdomRow) for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    counts = summary["counts"]
    assert counts["odom_rows"] == len(t) and counts["bearing_rows"] == len(rows) - len(t)
    assert summary["truth"]["position_rmse_m"] < 0.02
    assert summary["filter"] == ("pose" if options else "angular")
    if options:
        assert counts["associated"] > 0 and counts["with_id"] == 0
    else:
        assert counts["accepted"] > 0 and counts["associated"] == 0
    stdout = capsys.readouterr().out
    assert "position RMSE" in stdout
    assert (out / "trajectory.png").stat().st_size > 0 and (out / "error.png").stat().st_size > 0


def _cli_error(tmp_path, capsys, edit):
    _write_log(tmp_path, duration=2.0)
    edit(tmp_path)
    status = main(
        [
            "localize",
            str(tmp_path / "EVENTS.csv"),
            "--landmarks",
            str(tmp_path / "LANDMARKS.csv"),
            "--config",
            str(tmp_path / "CONFIG.toml"),
            "--output",
            str(tmp_path / "out"),
            "--no-figures",
        ]
    )
    err = capsys.readouterr().err
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def _append(name, text):
    def edit(folder):
        with open(folder / name, "a") as handle:
            handle.write(text)

    return edit


@pytest.mark.parametrize(
    "edit, expected",
    [
        (
            _append("EVENTS.csv", "1.0,odom,0.1,zero,0.0\n"),
            r"EVENTS\.csv:\d+: expected dy \(m\) in column 4, got 'zero'",
        ),
        (_append("EVENTS.csv", "1.0,wheel,1,2\n"), r"EVENTS\.csv:\d+: expected a row kind odom, bearing or twist"),
        (_append("EVENTS.csv", "1.0,bearing,6.5,0.1\n"), r"EVENTS\.csv:\d+: expected an integer landmark id"),
        (_append("EVENTS.csv", "1.0,odom,0.1,0.0\n"), r"EVENTS\.csv:\d+: expected 5 columns t,odom,dx,dy,dpsi, got 4"),
        (_append("EVENTS.csv", "1.0,bearing,99,0.1\n"), r"EVENTS\.csv: row \d+: landmark id 99 is not on the map"),
        (_append("EVENTS.csv", "0.1,bearing,11,0.1\n"), r"EVENTS\.csv: row \d+: time 0\.1 s is before"),
        (_append("EVENTS.csv", "1.0,bearing,11,nan\n"), r"EVENTS\.csv: row \d+: bearing row has a non-finite"),
        (_append("LANDMARKS.csv", "20,1.0\n"), r"LANDMARKS\.csv:\d+: expected 3 columns id,x,y, got 2"),
        (_append("LANDMARKS.csv", "11,1.0,2.0\n"), r"LANDMARKS\.csv:\d+: landmark id 11 again"),
        (_append("CONFIG.toml", "[filter2]\n"), r"CONFIG\.toml: unknown table \[filter2\]"),
        (_append("CONFIG.toml", "[sensor]\nrange = 5\n"), r"CONFIG\.toml: key sensor\.range: expected a list of 2"),
        (_append("CONFIG.toml", "[sensor]\nfov = 1.0\n"), r"CONFIG\.toml: unknown key sensor\.fov"),
        (_append("CONFIG.toml", "x = = 1\n"), r"CONFIG\.toml: not valid TOML"),
        (lambda folder: (folder / "LANDMARKS.csv").unlink(), r"LANDMARKS\.csv: no such file"),
    ],
)
def test_a_malformed_file_or_key_is_one_line_naming_it(tmp_path, capsys, edit, expected):
    import re

    line = _cli_error(tmp_path, capsys, edit)
    assert line.startswith("anglestate localize: ") and re.search(expected, line), line


def test_joint_compatibility_resolves_a_cluster_seen_at_one_instant():
    """Three close reflectors seen in one image with a heading known only to 0.05 rad: each
    detection alone has the three in its gate (ambiguous); jointly only the assignment that
    keeps their spacing fits, and a spurious fourth detection is left out."""
    from anglestate.runtime.association import bearings_and_jacobian, joint_associations

    cluster = np.array([[7.0, -0.15], [7.0, 0.0], [7.1, 0.2], [0.0, 6.0]])
    pose = np.array([0.0, 0.0, 0.0])
    covariance = np.diag([1e-4, 1e-4, 0.05**2])
    beta, _, _ = bearings_and_jacobian(pose + [0, 0, 0.04], (0.0, 0.0, 0.0), cluster)
    gate = lambda dof: chi2_quantile(0.99, dof)  # noqa: E731
    args = (cluster, (0.0, 0.0, 0.0))
    alone = joint_associations(pose, covariance, *args, beta[:1], 1e-6, gate, (0.0, 30.0), 2 * math.pi)
    assert alone == [("ambiguous", None)]
    together = joint_associations(pose, covariance, *args, beta[:3], 1e-6, gate, (0.0, 30.0), 2 * math.pi)
    assert together == [("associated", 0), ("associated", 1), ("associated", 2)]
    spurious = joint_associations(pose, covariance, *args, np.r_[beta[:3], 2.5], 1e-6, gate, (0.0, 30.0), 2 * math.pi)
    assert spurious[:3] == together and spurious[3] == ("rejected", None)


@pytest.mark.parametrize("name", ["angular", "pose"])
def test_the_c_backend_localizes_as_the_python_one(name):
    """`[filter] backend = "c"` (localize --backend c): the same trajectory, to the bit,
    from the C filters through ctypes (both print one program); the same counts."""
    from cbuild import missing

    from anglestate.runtime import cbuild

    if cbuild.compiler() is None:
        missing("no C compiler ($CC or cc) for the C backend")
    rows, *_ = simulate(3, duration=8.0)
    python = _feed(_localizer(filter={"type": name, "backend": "python"}), rows)
    c = _feed(_localizer(filter={"type": name, "backend": "c"}), rows)
    assert len(c.trajectory) == len(python.trajectory) > 300
    for (t, pose, cov, state), (t_py, pose_py, cov_py, state_py) in zip(c.trajectory, python.trajectory):
        assert t == t_py and state == state_py
        assert pose.tobytes() == pose_py.tobytes() and cov.tobytes() == cov_py.tobytes()
    assert c.counts == python.counts
