"""What real logs exercise (issue 27, item 6): a sensor mounted off the robot's centre, an
odometry delay, a ±32° field of view and heavy-tailed bearing noise, on simulated logs
(tests/simulated_logs.py: a figure eight, so that speed and turn rate keep changing).

Each test fails when the localizer gets that feature wrong: the delay added with the wrong
sign (runtime/localizer/event_queue.py), or the mount left out of the association of
unidentified detections (runtime/localizer/associator.py) or of the start-up's window.
"""

import math

import numpy as np
import pytest
import simulated_logs as sl

from anglestate.logs import events as ev
from anglestate.runtime import se2
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.localizer import Localizer, errors_against_truth
from anglestate.runtime.localizer.delay import DelaySearchError, search_delay
from anglestate.runtime.triangulation import wrap_angle

START = {"pose": [float(v) for v in sl.truth(0.0)], "sigma": [0.05, 0.05, 0.03]}
"""[initial] at the true start, for the tests of tracking alone."""


def _run(rows, ids=True, **changes):
    """A finished Localizer on the log's configuration with {table: {key: value}} changes,
    fed ``rows``; with ``record`` the decisions (row = the rows' index)."""
    loc = Localizer(sl.LANDMARKS, sl.IDS, sl.CONFIG.updated(changes), record=True)
    for k, row in enumerate(rows):
        if type(row) is ev.OdomRow:
            loc.add_odometry(row.t, row.dx, row.dy, row.dpsi, row=k)
        else:
            loc.add_bearing(row.t, row.landmark, row.bearing, row=k)
    return loc.finish()


def _scored(loc, times, poses):
    metrics, _ = errors_against_truth(loc.trajectory, times, poses)
    return metrics


@pytest.mark.parametrize("filter", ["pose", "angular"])
def test_the_logs_delay_configured_tracks_and_none_or_its_opposite_does_not(filter):
    """Odometry leading the motion by 0.2 s: with delay = 0.2 the track stays within a few
    centimetres and gates almost nothing; at 0 or −0.2 the odometry turns at the wrong time,
    the heavy-tailed gate refuses half the detections and the error is several times larger."""
    rows, times, poses = sl.simulate(1)
    right = _run(rows, filter={"type": filter}, initial=START)
    m = _scored(right, times, poses)
    assert m["position_rmse_m"] < 0.05 and right.counts["lost"] == 0, m
    assert right.counts["gated"] < 0.03 * right.counts["bearing_rows"]
    for wrong in (0.0, -sl.DELAY):
        loc = _run(rows, filter={"type": filter}, odometry={"delay": wrong}, initial=START)
        assert _scored(loc, times, poses)["position_rmse_m"] > 4 * m["position_rmse_m"], wrong
        assert loc.counts["gated"] > 10 * max(right.counts["gated"], 1), wrong


@pytest.mark.parametrize("ids", [True, False])
def test_the_delay_search_finds_the_logs_delay_by_the_log_likelihood(ids):
    """The grid 0, 0.1, 0.2, 0.3 s, each a whole run from the start-up (no [initial]):
    0.2 s has the highest predictive log-likelihood, with ids and without them, and the
    chosen localizer is that run. min_inliers 24 as docs/configs/mrclam.toml: with 12 the
    start with ids at 0.2 s is taken 0.86 s in, 0.44 m off at σ 0.03 m, and its loss costs
    more nats than the delay (the start-up's fragility, issue 27 item 1, not the criterion's)."""
    rows, times, poses = sl.simulate(2, ids=ids)
    undelayed = sl.CONFIG.updated({"odometry": {"delay": 0.0}, "association": {"min_inliers": 24}})
    search = search_delay(sl.LANDMARKS, sl.IDS, undelayed, rows, (0, 0.1, 0.2, 0.3))
    scores = [c.log_likelihood for c in search.candidates]
    assert search.delay == sl.DELAY and scores.index(max(scores)) == 2, scores
    assert [c.delay for c in search.candidates] == [0.0, 0.1, 0.2, 0.3]
    assert scores[2] > scores[0] + 500, scores  # not a near tie: the wrong delay costs nats per detection
    alone = _run(rows, association={"min_inliers": 24})
    assert search.localizer.log_likelihood == alone.log_likelihood
    assert [r[0] for r in search.localizer.trajectory] == [r[0] for r in alone.trajectory]
    assert search.chosen.lost == 0 and _scored(search.localizer, times, poses)["position_rmse_m"] < 0.05
    counts = search.localizer.counts  # a candidate scores what it fused, gated or rejected while tracking
    assert search.chosen.scored == counts["accepted"] + counts["gated"] + counts["rejected"]
    assert ids or counts["rejected"] > 0  # without ids some are rejected: they count too


def test_the_delay_search_is_read_from_the_configuration_and_refuses_a_log_it_cannot_score():
    rows, *_ = sl.simulate(3, duration=20.0)
    config = sl.CONFIG.updated({"odometry": {"delay": 0.0, "delay_search": [0.2, 0.0]}})
    calls = []
    search = search_delay(sl.LANDMARKS, sl.IDS, config, rows, progress=lambda *done: calls.append(done), smooth=True)
    assert search.localizer.smoothing is not None  # the options reach every candidate's localizer
    assert calls == [(1, 2), (2, 2)]  # after each run: how many are done, of how many
    assert [c.delay for c in search.candidates] == [0.2, 0.0] and search.delay == 0.2
    assert search.summary()["chosen"] == 0.2 and len(search.summary()["candidates"]) == 2
    odometry_only = [r for r in rows if type(r) is ev.OdomRow]
    with pytest.raises(DelaySearchError, match=r"scored no detection: .*; set \[odometry\] delay instead$"):
        search_delay(sl.LANDMARKS, sl.IDS, config, odometry_only)
    with pytest.raises(ValueError, match=r"^search_delay needs at least one candidate delay$"):
        search_delay(sl.LANDMARKS, sl.IDS, config, rows, delays=())


def test_without_ids_the_association_looks_from_the_mounted_sensor():
    """No ids, a camera 0.27 m off the centre and turned 0.3 rad: the association predicts
    each landmark's bearing from the sensor, so nearly every detection is associated and
    the track holds; from the robot's centre the predictions miss by tenths of a radian and
    nearly every detection is rejected (measured: 1 of 471 associated, the track lost). The
    rejected ones are the log's gross errors and the t-tails beyond the gate (2 % + a few)."""
    rows, times, poses = sl.simulate(3, ids=False)
    loc = _run(rows, initial=START)
    counts = loc.counts
    assert counts["associated"] > 0.9 * counts["bearing_rows"] and counts["rejected"] < 0.05 * counts["bearing_rows"]
    assert counts["lost"] == 0 and _scored(loc, times, poses)["position_rmse_m"] < 0.05


@pytest.mark.parametrize("ids, within", [(True, 2.0), (False, 15.0)])
def test_the_start_up_through_a_narrow_view_from_a_mounted_sensor(ids, within):
    """No [initial]: with ids the start is triangulated from the window's detections as seen
    from the sensor; without ids the hypothesis search adopts the true pose. The first pose
    is inside its own covariance (NEES below the 99.9 % χ²₃ quantile) and the track then
    stays within a few centimetres."""
    rows, times, poses = sl.simulate(1, duration=40.0, ids=ids)
    loc = _run(rows)
    found = loc.summary()["first_pose_after_s"]
    assert found is not None and found < within, found
    t, pose, covariance, _ = next(r for r in loc.trajectory if r[1] is not None)
    error = pose - sl.truth(t)
    error[2] = wrap_angle(error[2])
    assert error @ np.linalg.solve(covariance, error) < chi2_quantile(0.999, 3), (t, error, covariance)
    assert loc.counts["lost"] == 0 and _scored(loc, times, poses)["position_rmse_m"] < 0.05


def _true_bearing_errors(rows):
    """Each bearing row's error against the bearing from the true sensor pose."""
    errors = {}
    for k, row in enumerate(rows):
        if type(row) is ev.BearingRow:
            sensor = se2.compose(sl.truth(row.t), np.array(sl.MOUNT))
            x, y = sl.LANDMARKS[sl.IDS.index(row.landmark)]
            errors[k] = float(wrap_angle(row.bearing - (math.atan2(y - sensor[1], x - sensor[0]) - sensor[2])))
    return errors


def test_heavy_tailed_bearings_are_gated_and_the_track_is_kept():
    """Student-t bearing noise (3 dof) and 2 % gross errors, at σ = 2× the noise's scale:
    the wild bearings (beyond 5σ) are gated, nearly all of the rest are taken, no loss is
    declared and the track stays within a few centimetres. (The NEES is not asserted: a
    Gaussian filter fed Student-t bearings is not χ²-consistent by construction.)"""
    rows, times, poses = sl.simulate(4, duration=60.0)
    errors = _true_bearing_errors(rows)
    sigma = sl.CONFIG.filter.bearing_sigma
    wild = {k for k, e in errors.items() if abs(e) > 5 * sigma}
    assert len(wild) >= 8  # the log has heavy tails to gate
    loc = _run(rows, initial=START)
    outcome = {row: decided for row, decided, _ in loc.decisions}
    assert sum(outcome[k] == "gated" for k in wild) >= 0.8 * len(wild)
    tame = [k for k in errors if k not in wild]
    assert sum(outcome[k] == "gated" for k in tame) <= 0.02 * len(tame)
    m = _scored(loc, times, poses)
    assert loc.counts["lost"] == 0 and m["position_rmse_m"] < 0.05, m


def test_at_a_tie_the_delay_search_keeps_the_first_in_its_grid():
    """Two candidates of one delay score alike: the first run is the one chosen."""
    rows, *_ = sl.simulate(3, duration=10.0)
    config = sl.CONFIG.updated({"odometry": {"delay": 0.0}})
    search = search_delay(sl.LANDMARKS, sl.IDS, config, rows, delays=(0.2, 0.2))
    first, second = search.candidates
    assert first.log_likelihood == second.log_likelihood
    assert search.chosen is first
