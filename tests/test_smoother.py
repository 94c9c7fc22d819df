"""The fixed-interval smoother (runtime.smoother, runtime/localizer/smoothing.py, `localize --smooth`):
the Rauch–Tung–Striebel pass is the batch least-squares posterior on a linear-Gaussian model (calibration
state appended mid-track, two tracks), lowers the error of both filters on simulated logs with its NEES in
band, leaves the filter's own trajectory untouched, smooths each track of a lost-and-found log on its own,
and refuses bad input with one line naming it.
"""

import json
import math
import sys

import numpy as np
import pytest
from test_localizer import BASE, IDS, LANDMARKS, _write_log, simulate

from anglestate.cli.main import main
from anglestate.logs import events as ev
from anglestate.runtime.localizer import Localizer, errors_against_truth
from anglestate.runtime.smoother import BYTES_PER_ENTRY, CHUNK, StepLog, joint_floats, padded_floats, rts

# ---- a linear-Gaussian model in the smoother's own form -------------------------------------------
#
# With Δ = (0, 0, c·u_k) the motion pose ⊕ Δ is linear: F = I, G = R(ψ), G D = (0, 0, u_k), and with
# Σ = diag(q, q, q_ψ) the noise G Σ Gᵀ does not depend on ψ. Measurements z = H x + v of the pose.
# The state x_k = (x, y, ψ[, c]): c (a scale on the turn) joins the state at step `joins`, at its
# prior N(C_PRIOR, S_PRIOR²), independent of the pose; before, the turn is taken at C_PRIOR.

Q_POSE = np.diag([2e-3, 2e-3, 1e-3])
WALK = 1e-4
C_PRIOR, S_PRIOR = 1.0, 0.2
R_MEAS = np.diag([0.05, 0.05, 0.02]) ** 2


def _linear_track(rng, steps, joins):
    """(StepLog entries as tuples, factors for the batch): one track of a Kalman filter."""
    truth_c = C_PRIOR + 0.1
    x_true = np.array([0.3, -0.2, 0.1])
    mean, cov = np.array([0.25, -0.15, 0.12]), np.diag([0.05, 0.05, 0.03]) ** 2
    names = [("x", 0)]
    factors = [([("x", 0, np.eye(3))], mean.copy(), cov.copy())]  # the prior on x_0
    entries = []
    for k in range(steps + 1):
        h = rng.normal(size=(3, 3))
        z = h @ x_true + rng.multivariate_normal(np.zeros(3), R_MEAS)
        factors.append(([("x", k, h)], z, R_MEAS))
        n = len(mean)
        hj = np.zeros((3, n))
        hj[:, :3] = h
        s = hj @ cov @ hj.T + R_MEAS
        gain = cov @ hj.T @ np.linalg.inv(s)
        mean = mean + gain @ (z - hj @ mean)
        cov = (np.eye(n) - gain @ hj) @ cov
        if k == joins:
            mean = np.append(mean, C_PRIOR)
            grown = np.zeros((4, 4))
            grown[:3, :3], grown[3, 3] = cov, S_PRIOR**2
            cov = grown
            names.append(("c", k))
            factors.append(([("c", k, np.eye(1))], np.array([C_PRIOR]), np.array([[S_PRIOR**2]])))
        calibration = None if len(mean) == 3 else (mean[3:], cov[3:, 3:], cov[:3, 3:])
        if k == steps:
            entries.append(("end", mean[:3], cov[:3, :3], calibration))
            break
        u = rng.uniform(-0.3, 0.3)
        x_true = x_true + np.array([0.0, 0.0, truth_c * u]) + rng.multivariate_normal(np.zeros(3), Q_POSE)
        names.append(("x", k + 1))
        a = np.eye(len(mean))
        q = np.zeros((len(mean), len(mean)))
        q[:3, :3] = Q_POSE
        if len(mean) == 3:
            delta = np.array([0.0, 0.0, C_PRIOR * u])
            entries.append(("step", mean, cov, None, delta, Q_POSE, None, None))
            factors.append(([("x", k + 1, np.eye(3)), ("x", k, -np.eye(3))], delta, Q_POSE))
        else:
            delta = np.array([0.0, 0.0, mean[3] * u])
            jacobian = np.array([[0.0], [0.0], [u]])
            entries.append(("step", mean[:3], cov[:3, :3], calibration, delta, Q_POSE, jacobian, [[WALK]]))
            a[2, 3] = u
            q[3, 3] = WALK
            factors.append(([("x", k + 1, np.eye(3)), ("x", k, -np.eye(3)), ("c", k, -jacobian)], np.zeros(3), Q_POSE))
            factors.append(([("c", k + 1, np.eye(1)), ("c", k, -np.eye(1))], np.zeros(1), np.array([[WALK]])))
            names.append(("c", k + 1))
        mean = a @ mean + (delta if len(mean) == 3 else 0.0)
        cov = a @ cov @ a.T + q
    return entries, factors, names


def _batch(factors, names):
    """The Gaussian posterior of the stacked variables: {name: (mean, covariance block)}."""
    size = {"x": 3, "c": 1}
    offset, total = {}, 0
    for name in names:
        offset[name] = total
        total += size[name[0]]
    information, vector = np.zeros((total, total)), np.zeros(total)
    for blocks, residual, covariance in factors:
        rows = np.zeros((len(residual), total))
        for kind, k, block in blocks:
            o = offset[(kind, k)]
            rows[:, o : o + size[kind]] = block
        weight = np.linalg.inv(covariance)
        information += rows.T @ weight @ rows
        vector += rows.T @ weight @ residual
    covariance = np.linalg.inv(information)
    mean = covariance @ vector
    return {
        n: (mean[o : o + size[n[0]]], covariance[o : o + size[n[0]], o : o + size[n[0]]]) for n, o in offset.items()
    }


@pytest.mark.parametrize("joins", [0, 7, 10**6])
def test_rts_is_the_batch_least_squares_posterior_of_a_linear_gaussian_model(joins):
    """Two tracks (segments) of 25 and 12 steps, the calibration state from the start, joining at
    step 7, or never: every entry's smoothed mean and covariance (pose, c, their cross term) equal
    the batch posterior's to rounding; the states not in use are zero."""
    rng = np.random.default_rng(4)
    log, expected = StepLog(), []
    for steps in (25, 12):
        entries, factors, names = _linear_track(rng, steps, joins)
        posterior = _batch(factors, names)
        for k, entry in enumerate(entries):
            state = joint_floats(*entry[1:4])
            if entry[0] == "end":
                log.end(state)
            else:
                delta, sigma, jacobian, walk = entry[4:]
                count = 0 if jacobian is None else 1
                log.step(
                    state, delta, sigma.reshape(9), padded_floats(jacobian, 3, count), padded_floats(walk, count, count)
                )
            expected.append((posterior[("x", k)], posterior.get(("c", k))))
    assert log.segments == 2 and len(log) == 26 + 13
    states, covariances = rts(log)
    for i, ((pose, pose_cov), calibration) in enumerate(expected):
        np.testing.assert_allclose(states[i, :3], pose, rtol=0, atol=1e-9)
        np.testing.assert_allclose(covariances[i, :3, :3], pose_cov, rtol=0, atol=1e-11)
        if calibration is None:
            assert log.count[i] == 0 and not states[i, 3:].any() and not covariances[i, 3:].any()
        else:
            np.testing.assert_allclose(states[i, 3], calibration[0][0], rtol=0, atol=1e-9)
            np.testing.assert_allclose(covariances[i, 3, 3], calibration[1][0, 0], rtol=0, atol=1e-11)
    # the filtered estimate at a segment's end is its smoothed one; elsewhere the smoother moved it
    last = np.flatnonzero(log.last)
    np.testing.assert_array_equal(states[last, :3], log.pose[last])
    assert np.abs(states[:25, :3] - log.pose[:25]).max() > 1e-3


def test_the_log_grows_in_chunks_and_says_its_bytes_per_entry():
    log, state = StepLog(), joint_floats(np.zeros(3), np.eye(3))
    for _ in range(CHUNK + 1):
        log.step(state, [0.0] * 3, [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4])
    log.end(state)
    assert len(log) == CHUNK + 2 and log.nbytes == 2 * CHUNK * BYTES_PER_ENTRY
    assert BYTES_PER_ENTRY == 510


# ---- the localizer's smoothed trajectory on simulated logs ---------------------------------------


def _run(rows, smooth=True, **changes):
    loc = Localizer(LANDMARKS, IDS, BASE.updated(changes), smooth=smooth)
    for k, row in enumerate(rows):
        if isinstance(row, ev.OdomRow):
            loc.add_odometry(row.t, row.dx, row.dy, row.dpsi, row=k)
        else:
            loc.add_bearing(row.t, row.landmark, row.bearing, row=k)
    return loc.finish()


@pytest.mark.parametrize("kind", ["pose", "angular"])
@pytest.mark.parametrize("calibration", ["none", "speed_law"])
def test_smoothing_lowers_the_error_with_its_nees_in_band(kind, calibration):
    """Simulated logs (the filter's own noise model), sparse detections so that the filter
    dead-reckons between them: over five seeds the smoothed position RMSE is below 0.75× the
    filter's, and the smoothed NEES is consistent (inside its 95 % band on at least 85 % of the
    rows, mean within 3 ± 1)."""
    filtered, smoothed, inside, means = [], [], [], []
    for seed in range(5):
        rows, times, poses, _ = simulate(seed, duration=30.0, detection_rate=4.0)
        loc = _run(rows, filter={"type": kind}, calibration={"model": calibration})
        f, _ = errors_against_truth(loc.trajectory, times, poses)
        s, _ = errors_against_truth(loc.smoothed(), times, poses)
        filtered.append(f["position_rmse_m"])
        smoothed.append(s["position_rmse_m"])
        inside.append(s["nees_inside_95"])
        means.append(s["nees_mean"])
    assert np.mean(smoothed) < 0.75 * np.mean(filtered), (smoothed, filtered)
    assert np.mean(inside) >= 0.85 and 2.0 <= np.mean(means) <= 4.0, (inside, means)


def test_recording_leaves_the_filter_untouched_and_each_row_maps_to_its_step():
    """With smooth=True the filter's trajectory is bit for bit the one without; the smoothed
    trajectory has its rows and times, and at the track's end it is the filter's."""
    rows, times, poses, _ = simulate(3, duration=10.0, detection_rate=4.0)
    plain, smoothing = _run(rows, smooth=False), _run(rows)
    assert len(plain.trajectory) == len(smoothing.trajectory)
    for (t0, p0, c0, s0), (t1, p1, c1, s1) in zip(plain.trajectory, smoothing.trajectory):
        assert t0 == t1 and s0 == s1
        np.testing.assert_array_equal(p0, p1)
        np.testing.assert_array_equal(c0, c1)
    smoothed = smoothing.smoothed()
    assert [r[0] for r in smoothed] == [r[0] for r in smoothing.trajectory]
    log = smoothing.smoothing.log
    assert log.segments == 1 and len(log.entry) == smoothing.counts["accepted"]
    np.testing.assert_allclose(smoothed[-1][1], smoothing.trajectory[-1][1], rtol=0, atol=1e-12)
    assert smoothing.smoothing.entries[-1] == len(log) - 1


def test_a_suspect_track_and_its_inflated_remake_are_smoothed_each_on_its_own():
    """A kidnapped robot (1 m sideways in the odometry at 8 s): the track is suspect and
    remade with its covariance inflated (issue 27: kept, not lost), which opens a segment;
    the rows keep their states, and the smoothed pose at the end of each segment is the
    filter's there."""
    rows, times, poses, _ = simulate(21, duration=20.0)
    k = next(i for i, r in enumerate(rows) if isinstance(r, ev.OdomRow) and r.t >= 8.0)
    rows[k] = rows[k]._replace(dy=rows[k].dy + 1.0)  # 50 m/s: above the default odometry.max_speed
    loc = _run(rows, odometry={"max_speed": 100.0})
    assert loc.counts["suspicions"] >= 1
    smoothed = loc.smoothed()
    states = [r[3] for r in loc.trajectory]
    assert [r[3] for r in smoothed] == states
    log = loc.smoothing.log
    assert log.segments >= loc.counts["initializations"] + 1
    entries = loc.smoothing.entries
    for last in np.flatnonzero(log.last):
        at = np.flatnonzero(entries == last)
        if len(at):
            np.testing.assert_allclose(smoothed[at[-1]][1], loc.trajectory[at[-1]][1], rtol=0, atol=1e-12)
    found, _ = errors_against_truth(loc.trajectory[-100:], times, poses)
    again, _ = errors_against_truth(smoothed[-100:], times, poses)
    assert again["position_rmse_m"] < 0.05 and found["position_rmse_m"] < 0.05


def test_cli_smooth_writes_smoothed_csv_and_its_summary_rows(tmp_path, capsys):
    _write_log(tmp_path, seed=5, duration=20.0)
    out = tmp_path / "out"
    arguments = ["localize", str(tmp_path / "EVENTS.csv"), "--landmarks", str(tmp_path / "LANDMARKS.csv")]
    arguments += ["--config", str(tmp_path / "CONFIG.toml"), "--truth", str(tmp_path / "TRUTH.csv")]
    arguments += ["--filter", "pose"]
    status = main(arguments + ["--output", str(out), "--no-figures", "--smooth"])
    assert status == 0, capsys.readouterr().err
    trajectory, smoothed = (out / "trajectory.csv").read_text(), (out / "smoothed.csv").read_text()
    assert smoothed.splitlines()[0] == trajectory.splitlines()[0]
    t, estimate, covariance, modes = ev.read_trajectory(out / "trajectory.csv")
    ts, smoothed_estimate, smoothed_covariance, smoothed_modes = ev.read_trajectory(out / "smoothed.csv")
    np.testing.assert_array_equal(t, ts)
    assert smoothed_modes == modes and not np.array_equal(estimate, smoothed_estimate)
    summary = json.loads((out / "summary.json").read_text())
    filter_rmse, smoothed_rmse = summary["truth"]["position_rmse_m"], summary["smoothed_truth"]["position_rmse_m"]
    assert smoothed_rmse < filter_rmse and summary["smoothed_truth"]["compared_rows"] == len(t)
    assert summary["smoothing"]["entries"] >= len(t) and summary["smoothing"]["segments"] == 1
    stdout = capsys.readouterr().out
    assert "smoothed position RMSE" in stdout and "smoothed.csv" in stdout
    status = main(arguments + ["--output", str(tmp_path / "plain"), "--no-figures"])
    assert status == 0 and not (tmp_path / "plain" / "smoothed.csv").exists()
    assert "smoothed_truth" not in json.loads((tmp_path / "plain" / "summary.json").read_text())


# ---- bad input -------------------------------------------------------------------------------------


def _one_step_log():
    log = StepLog()
    log.step(joint_floats(np.zeros(3), np.eye(3)), [0.0] * 3, [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4])
    return log


def test_a_segment_without_its_end_is_refused_naming_the_entry():
    with pytest.raises(ValueError, match="entry 0 is a prediction with no state after it"):
        rts(_one_step_log())


def test_a_non_finite_entry_is_refused_naming_it():
    log = _one_step_log()
    log.end(joint_floats(np.array([0.0, math.nan, 0.0]), np.eye(3)))
    with pytest.raises(ValueError, match="entry 1: pose is not finite"):
        rts(log)


SIGMA_9 = [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4]


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: joint_floats(np.zeros(2), np.eye(3)), "pose must have shape \\(3,\\).*got \\(2,\\)"),
        (lambda: joint_floats(np.zeros(3), np.eye(3), (np.zeros(4), np.eye(4), np.zeros((3, 4)))), "k <= 3"),
        (lambda: joint_floats(np.zeros(3), np.eye(3), (np.zeros(2), np.eye(2), np.zeros((2, 3)))), "got shapes"),
        (lambda: StepLog().step(joint_floats(np.zeros(3), np.eye(3)), [0.0] * 4, SIGMA_9), "got 64 floats"),
        (lambda: StepLog().step(joint_floats(np.zeros(3), np.eye(3)), [0.0] * 3, SIGMA_9[:8]), "got 62 floats"),
        (lambda: StepLog().step(joint_floats(np.zeros(3), np.eye(3)), [0.0, "x", 0.0], SIGMA_9), "entry 0: could not"),
    ],
)
def test_a_wrongly_shaped_step_is_refused_naming_it(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_a_refused_step_is_not_recorded():
    log = StepLog()
    with pytest.raises(ValueError):
        log.step(joint_floats(np.zeros(3), np.eye(3)), [0.0, "x", 0.0], SIGMA_9)
    assert len(log) == 0


def test_smoothed_needs_smooth_true():
    with pytest.raises(ValueError, match="smooth=True"):
        Localizer(LANDMARKS, IDS, BASE).smoothed()


# ---- the GTSAM peer (bench/smooth_peer.py, the smooth-peer extra) --------------------------------


def test_the_gtsam_peer_is_skipped_with_its_reason_without_gtsam(monkeypatch):
    from anglestate.bench import smooth_peer

    monkeypatch.setitem(sys.modules, "gtsam", None)
    assert "gtsam is not installed" in smooth_peer.available()
    assert smooth_peer.main(["somewhere"]) == 2


def test_the_gtsam_peer_solves_the_same_steps_near_the_rts_answer():
    """The batch over the recorded steps (the MAP of the smoother's own model) starts at the
    RTS poses and stays within a millimetre of them on a log of the filter's own noise model,
    with an error below the filter's."""
    pytest.importorskip("gtsam")
    from anglestate.bench import smooth_peer

    rows, times, poses, _ = simulate(5, duration=20.0, detection_rate=4.0)
    loc = _run(rows, filter={"type": "pose"}, calibration={"model": "speed_law"})
    loc.smoothing.finish()
    states, _ = rts(loc.smoothing.log)
    peer, _, iterations, _ = smooth_peer.solve(loc.smoothing.log, states)
    assert iterations >= 1 and np.abs(peer[:, :2] - states[:, :2]).max() < 1e-3
    trajectory = loc.smoothing.trajectory(loc.trajectory, peer, None)
    trajectory = [(t, p, None if p is None else np.eye(3), m) for t, p, _, m in trajectory]
    solved, _ = errors_against_truth(trajectory, times, poses)
    filtered, _ = errors_against_truth(loc.trajectory, times, poses)
    assert solved["position_rmse_m"] < filtered["position_rmse_m"]
