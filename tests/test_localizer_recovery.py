"""Recovery that never hurts (issue 27; runtime/localizer/recovery.py, search.py beside a track):
a suspect track is kept (inflated with ids), rivals run beside it and beside every young track,
one replaces it only with a likelihood lead; suspicions and losses recorded before any
inflation, false losses counted against the truth; a kidnapped robot recovers.

The logs are test_localizer's simulated circle inside a ring of reflectors."""

import math

import numpy as np
import pytest
from test_localizer import IDS, LANDMARKS, SIGMA, _feed, _localizer, simulate
from test_localizer_parts import _Filter, _ScriptedAssociator

from anglestate.logs import events as ev
from anglestate.runtime.filters import PoseEKF
from anglestate.runtime.localizer import LocalizerConfig, errors_against_truth
from anglestate.runtime.localizer.associator import Associator
from anglestate.runtime.localizer.landmarks import LandmarkMap
from anglestate.runtime.localizer.recovery import Recovery
from anglestate.runtime.localizer.search import CLUTTER, PRUNE, HypothesisSearch
from anglestate.runtime.triangulation import wrap_angle

NEVER = {"lost_after": 10**6, "nis_window": 10**6}
"""[filter] keys under which the monitor never doubts a track."""


def kidnapped(rows, t0, length):
    """The log with its odom rows in [t0, t0 + length) cut out: the robot drives on, its
    odometry reports nothing (detections kept), as if carried away."""
    return [r for r in rows if not (isinstance(r, ev.OdomRow) and t0 <= r.t < t0 + length)]


def _errors(loc, times, poses):
    """(t, position error) of the tracked rows."""
    index = {t: k for k, t in enumerate(times.tolist())}
    tracked = [(t, p) for t, p, _, s in loc.trajectory if s == "tracking" and t in index]
    return np.array([t for t, _ in tracked]), np.array([np.hypot(*(p[:2] - poses[index[t], :2])) for t, p in tracked])


def _filter_at(pose, covariance):
    return PoseEKF(LANDMARKS, pose, covariance, SIGMA, gate_probability=0.99, landmark_ids=IDS)


# ---- the recovery part alone -------------------------------------------------------------------


def _recovery(**recovery):
    config = LocalizerConfig().updated({"recovery": recovery})
    fused = []

    def fuse(filter, index, bearing):
        fused.append((filter, index, bearing))
        return filter.update(IDS[index], bearing)

    return Recovery(config, _filter_at, fuse), fused


def test_a_suspicion_on_an_identified_detection_inflates_the_track_at_the_same_pose():
    recovery, _ = _recovery(inflate=[0.3, 0.2, 0.1])
    track = _filter_at([1.5, 0.0, 1.0], np.diag([1e-4, 2e-4, 1e-5]))
    inflated, (pose, covariance) = recovery.suspect(track, identified=True)
    assert inflated is not track
    now, now_covariance = inflated.pose_and_covariance()
    assert np.array_equal(now, pose) and np.allclose(now_covariance, covariance + np.diag([0.09, 0.04, 0.01]))
    assert np.allclose(covariance, np.diag([1e-4, 2e-4, 1e-5]))  # recorded before the inflation


@pytest.mark.parametrize("identified, inflate", [(False, [0.25, 0.25, 0.1]), (True, [0.0, 0.0, 0.0])])
def test_without_an_id_or_an_inflation_the_suspect_track_goes_on_as_it_is(identified, inflate):
    recovery, _ = _recovery(inflate=inflate)
    track = _filter_at([1.5, 0.0, 1.0], np.diag([1e-4, 1e-4, 1e-5]))
    same, (pose, covariance) = recovery.suspect(track, identified)
    assert same is track and np.allclose(covariance, np.diag([1e-4, 1e-4, 1e-5]))
    assert recovery.before_inflation(track)[1] is not None and recovery._uninflated is None


def test_after_an_inflation_the_track_is_recorded_as_it_would_be_without_it():
    """The uninflated copy takes the same odometry and identified detections as the track:
    at a loss it, not the inflated track, says where the track was and how sure."""
    recovery, fused = _recovery()
    track = _filter_at([1.5, 0.0, 1.0], np.diag([1e-4, 1e-4, 1e-5]))
    inflated, _ = recovery.suspect(track, identified=True)
    reference = _filter_at([1.5, 0.0, 1.0], np.diag([1e-4, 1e-4, 1e-5]))
    delta, sigma = [0.1, 0.0, 0.05], [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4]
    for filter in (inflated, reference):
        filter._predict_floats(delta, sigma)
    recovery.predict(delta, sigma)
    bearing = math.atan2(0.0 - 0.005, 4.0 - 1.6) - 1.05
    recovery.follow(0, bearing)
    recovery.follow(None, 0.3)  # an unidentified detection: the copy does not take it
    reference.update(IDS[0], bearing)
    assert [(i, b) for _, i, b in fused] == [(0, bearing)]
    pose, covariance = recovery.before_inflation(inflated)
    assert np.array_equal(pose, reference.pose) and np.array_equal(covariance, reference.pose_covariance)
    assert np.trace(covariance) < 0.1 * np.trace(inflated.pose_covariance)


def test_rivals_are_sought_for_the_watch_after_a_start_or_a_suspicion():
    recovery, _ = _recovery(watch=3)
    assert not recovery.seeking(rivals=False)  # no track yet
    recovery.started()
    assert [recovery.seeking(rivals=False) for _ in range(5)] == [True, True, True, False, False]
    track = _filter_at([1.5, 0.0, 1.0], np.diag([1e-4, 1e-4, 1e-5]))
    recovery.suspect(track, identified=True)
    assert recovery._uninflated is not None
    assert [recovery.seeking(rivals=True) for _ in range(4)] == [True, True, True, False]
    assert recovery._uninflated is not None  # a rival still runs: it may yet replace the track
    assert not recovery.seeking(rivals=False) and recovery._uninflated is None


# ---- the search beside a track -----------------------------------------------------------------


def _beside(confirm=3, lead=5.0, lifetime=200, poses=((2.0, 0.0, 0.0),)):
    config = LocalizerConfig().updated(
        {"association": {"confirm": confirm, "lead": lead}, "recovery": {"rival_lifetime": lifetime}}
    )
    associator = _ScriptedAssociator()
    search = HypothesisSearch(LandmarkMap(LANDMARKS, IDS), config, associator)
    search.clear(beside_track=True)
    search.track_score = -7.0  # the track's score so far: a rival starts level with it
    rivals = [_Filter(pose) for pose in poses]
    for rival in rivals:
        search.add(rival)
    return search, associator, _Filter((0.0, 0.0, 0.0)), rivals


def test_a_rival_replaces_the_track_only_when_it_leads_the_track_by_the_lead():
    search, script, track, (rival,) = _beside(confirm=3, lead=5.0)
    assert search.candidates[0].log_likelihood == -7.0
    script.script = {id(rival): (-1.0, "accepted")}
    assert search.verify(0, 0.1, track=(track, -2.0)) is None  # 1 association, 1 nat ahead
    assert search.verify(0, 0.1, track=(track, -3.0)) is None  # 2, 3 nats
    assert search.verify(0, 0.1, track=(track, -3.0)) is rival  # 3, 5 nats: not alone, it must lead the track
    search, script, track, (rival,) = _beside(confirm=3, lead=5.0)
    script.script = {id(rival): (-1.0, "accepted")}
    for _ in range(10):  # level with the track: never
        assert search.verify(0, 0.1, track=(track, -1.0)) is None


def test_a_rival_dies_behind_the_track_old_or_on_meeting_it():
    search, script, track, (rival,) = _beside(confirm=100, lead=5.0)
    script.script = {id(rival): (-(PRUNE + 1.0), "accepted")}
    search.verify(0, 0.1, track=(track, 0.0))
    assert search.candidates == []  # more than PRUNE nats behind the track
    search, script, track, (rival,) = _beside(confirm=100, lifetime=4)
    script.script = {id(rival): (0.0, "accepted")}
    for _ in range(4):
        search.verify(0, 0.1, track=(track, 0.0))
    assert len(search.candidates) == 1
    search.verify(0, 0.1, track=(track, 0.0))
    assert search.candidates == []  # older than rival_lifetime
    search, script, track, (rival,) = _beside(confirm=100, poses=((0.1, 0.0, 0.05),))
    script.script = {id(rival): (5.0, "accepted")}
    search.verify(0, 0.1, track=(track, 0.0))
    assert search.candidates == []  # it met the track: one hypothesis, the track's


def test_with_an_id_a_detection_is_scored_by_that_landmark_alone():
    config = LocalizerConfig().updated({"filter": {"bearing_sigma": SIGMA}})
    map = LandmarkMap(LANDMARKS, IDS)
    search = HypothesisSearch(map, config, Associator(map, config))
    track = _filter_at([0.0, 0.0, 0.0], np.diag([1e-4, 1e-4, 1e-5]))
    bearing = math.atan2(LANDMARKS[1, 1], LANDMARKS[1, 0])  # landmark 1 exactly
    seen, other = search.score(track, 1, bearing), search.score(track, 2, bearing)
    assert seen > 3.0 and other == pytest.approx(math.log(CLUTTER / (2 * math.pi)))
    uniform = CLUTTER / (2 * math.pi)
    density = (math.exp(seen) - uniform) / (1 - CLUTTER)  # of landmark 1; the others' are nil
    assert search.score(track, None, bearing) == pytest.approx(math.log(uniform + (1 - CLUTTER) * density / 5))


# ---- the localizer ------------------------------------------------------------------------------


def _wild(rows, t0, count, offset=0.6):
    """count identified detections from t0 on with their bearings offset (a burst of bad
    bearings, reflections: refused in a row by a track that is fine)."""
    out, done = [], 0
    for row in rows:
        if isinstance(row, ev.BearingRow) and row.t >= t0 and done < count:
            row = row._replace(bearing=float(wrap_angle(row.bearing + offset)))
            done += 1
        out.append(row)
    return out


def test_a_burst_of_refusals_makes_the_track_suspect_not_lost():
    """25 wild bearings (0.6 rad off) on a track that is fine: suspicions, the track kept and
    inflated (no loss), each suspicion recorded with the covariance before the inflation and
    counted false against the truth; the track ends where the robot is. (The inflated gate,
    0.2 rad in psi, admits some of the burst: a second suspicion follows.)"""
    rows, times, poses, _ = simulate(31, duration=16.0)
    loc = _feed(_localizer(), _wild(rows, 6.0, 25))
    assert loc.counts["suspicions"] >= 1 and loc.counts["lost"] == 0 and loc.counts["initializations"] == 1
    summary = loc.summary()
    suspicion = summary["suspicions"][0]
    assert summary["losses"] == [] and 6.0 < suspicion["t"] < 8.0
    for recorded in summary["suspicions"]:
        assert np.sqrt(np.max(np.diag(recorded["covariance"])[:2])) < 0.02  # not the inflated 0.5 m
    after = next(c for t, _, c, _ in loc.trajectory if t > suspicion["t"])
    assert np.sqrt(after[0, 0]) > 0.3  # the track went on inflated
    metrics, _ = errors_against_truth(loc.trajectory, times, poses, summary=summary)
    assert metrics["false_suspicions"] == loc.counts["suspicions"] and metrics["false_losses"] == 0
    t, error = _errors(loc, times, poses)
    assert error[t > 12.0].max() < 0.05


def test_without_ids_a_suspect_track_is_not_inflated():
    rows, times, poses, _ = simulate(31, duration=16.0, ids=False)
    loc = _localizer(record=True)
    _feed(loc, _wild(rows, 6.0, 40, offset=0.4))
    summary = loc.summary()
    assert loc.counts["suspicions"] >= 1 and loc.counts["lost"] == 0
    t0 = summary["suspicions"][0]["t"]
    before = [c for t, _, c, _ in loc.trajectory if t <= t0][-1]
    after = next(c for t, _, c, _ in loc.trajectory if t > t0)
    assert np.trace(after) < np.trace(before) + 1e-3  # no 0.25 m added
    t, error = _errors(loc, times, poses)
    assert error[t > 12.0].max() < 0.05


@pytest.mark.parametrize("ids", [True, False])
def test_a_kidnapped_robot_recovers(ids):
    """2 s of odometry cut out at 8 s (the robot drives 0.8 m and turns 0.53 rad unseen):
    the track is doubted; it, or a rival that replaced it (both do, with ids and without),
    is back within 5 cm of the truth 2 s after the cut's end and stays there."""
    rows, times, poses, _ = simulate(21, duration=20.0, ids=ids)
    loc = _feed(_localizer(), kidnapped(rows, 8.0, 2.0))
    assert loc.counts["suspicions"] >= 1
    t, error = _errors(loc, times, poses)
    assert error[t > 12.0].max() < 0.05
    summary = loc.summary()
    metrics, _ = errors_against_truth(loc.trajectory, times, poses, summary=summary)
    assert metrics["false_losses"] == 0


def test_a_start_that_is_wrong_is_a_candidate_a_rival_replaces():
    """[initial] 0.4 m off and sure of itself (1 cm), the monitor switched off: a rival, a
    start from the window of the young track, leads it and replaces it; the loss is not
    false (the track was 40σ off)."""
    rows, times, poses, _ = simulate(20, duration=12.0)
    loc = _feed(_localizer(filter=NEVER, initial={"pose": [1.5, 0.4, math.pi / 2], "sigma": [0.01, 0.01, 0.01]}), rows)
    assert loc.counts["lost"] == 1 and loc.counts["suspicions"] == 0 and loc.counts["initializations"] == 2
    summary = loc.summary()
    (loss,) = summary["losses"]
    truth = [np.interp(loss["t"], times, poses[:, k]) for k in (0, 1)]
    assert loss["t"] < 3.0 and abs(math.dist(loss["pose"][:2], truth) - 0.4) < 0.05
    metrics, _ = errors_against_truth(loc.trajectory, times, poses, summary=summary)
    assert metrics["false_losses"] == 0
    t, error = _errors(loc, times, poses)
    assert error[t > loss["t"] + 0.5].max() < 0.05


def test_calibration_states_go_on_through_an_inflation():
    """With [calibration] speed_law the track carries (a, T); a suspicion remakes the filter,
    which carries them on, with their covariance, from its next detection."""
    rows, _, _, _ = simulate(31, duration=10.0)
    loc = _localizer(calibration={"model": "speed_law"})
    states = []  # (suspicions so far, the track, its calibration state)
    for row in _wild(rows, 5.0, 25, offset=1.0):  # outside the inflated gate: one suspicion
        if isinstance(row, ev.OdomRow):
            loc.add_odometry(row.t, row.dx, row.dy, row.dpsi)
        else:
            loc.add_bearing(row.t, row.landmark, row.bearing)
        states.append((loc.counts["suspicions"], loc.filter, loc.filter.calibration_state()))
    assert loc.counts["suspicions"] == 1 and loc.counts["lost"] == 0
    k = next(k for k, (n, _, _) in enumerate(states) if n == 1)
    old, (values, covariance, _) = states[k - 1][1], states[k - 1][2]
    carried = [(f, c) for n, f, c in states[k:] if f is not old and len(c[0]) == 2]
    assert carried and carried[0][0] is loc.filter
    assert np.allclose(carried[0][1][0], values, atol=1e-3) and np.allclose(carried[0][1][1], covariance, rtol=0.05)


def test_with_candidate_starts_a_start_with_ids_is_adopted_only_once_confirmed():
    """candidate_starts: the start from the window is a candidate of the start-up search,
    adopted after ``confirm`` associations (the start-up without ids' rule): at least
    ``confirm`` more detections are taken while searching than when the start is adopted at
    once, and the adopted track is where the robot is."""
    rows, times, poses, _ = simulate(23, duration=12.0)
    found = {}
    for candidate in (False, True):
        loc = _feed(
            _localizer(initial=None, association={"min_inliers": 8}, recovery={"candidate_starts": candidate}), rows
        )
        assert loc.counts["initializations"] == 1 and loc.counts["lost"] == 0
        found[candidate] = loc
    confirm = LocalizerConfig().association.confirm
    assert found[True].counts["while_searching"] >= found[False].counts["while_searching"] + confirm
    assert found[True].first_pose_time > found[False].first_pose_time
    t, error = _errors(found[True], times, poses)
    assert t[0] >= found[True].first_pose_time and error[t > t[0] + 1.0].max() < 0.05
