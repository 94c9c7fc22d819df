"""The localizer's parts, each alone (runtime/localizer/): the event queue, the interval
splitter, the start-up window, the associator, the initializer, the hypothesis search, the
track monitor and the recorder. The composed Localizer: tests/test_localizer.py."""

import math

import numpy as np
import pytest

from anglestate.runtime import se2
from anglestate.runtime.association import bearings_and_jacobian, pose_with_ids
from anglestate.runtime.filters import PoseEKF
from anglestate.runtime.localizer import LocalizerConfig, LocalizerError, OdometryNoise, VerdictConfig, verdict
from anglestate.runtime.localizer.associator import Associator
from anglestate.runtime.localizer.event_queue import EventQueue
from anglestate.runtime.localizer.initializer import ATTEMPT_EVERY, Initializer, correlated_covariance, well_determined
from anglestate.runtime.localizer.interval import IntervalSplitter
from anglestate.runtime.localizer.landmarks import LandmarkMap
from anglestate.runtime.localizer.monitor import TrackMonitor
from anglestate.runtime.localizer.recorder import COUNTS, SEARCHING, TRACKING, Recorder
from anglestate.runtime.localizer.search import PRUNE, Candidate, HypothesisSearch
from anglestate.runtime.localizer.window import WINDOW_DETECTIONS, StartWindow, WindowDetections

XY = np.array([[4.0, 0.0], [1.2, 3.8], [-3.3, 2.4], [-3.2, -2.5], [1.3, -3.8]])
IDS = [11, 12, 13, 14, 15]


# ---- the event queue --------------------------------------------------------------------------


def _queue(latency=0.5, delay=0.0, bad_rows="error"):
    released, counts = [], dict.fromkeys(COUNTS, 0)
    queue = EventQueue(
        latency,
        delay,
        bad_rows,
        {i: k for k, i in enumerate(IDS)},
        counts,
        lambda t, delta, row: released.append(("odom", t, delta, row)),
        lambda t, index, bearing, row: released.append(("detection", t, index, bearing, row)),
    )
    return queue, released, counts


def test_the_queue_releases_in_time_order_once_the_latency_has_passed():
    queue, released, counts = _queue(latency=0.5)
    queue.add_odometry(1.0, 0.1, 0.0, 0.0, row=1)
    queue.add_bearing(0.95, 12, 0.3, row=2)
    queue.add_bearing(1.0, None, -0.2, row=3)  # the same time as the odom row: before it
    assert released == []
    queue.add_odometry(1.4, 0.1, 0.0, 0.0, row=4)  # the newest is 1.4: nothing at or before 0.9
    assert released == []
    queue.add_odometry(1.6, 0.1, 0.0, 0.0, row=5)
    assert [r[-1] for r in released] == [2, 3, 1]
    assert released[0] == ("detection", 0.95, 1, 0.3, 2)
    queue.release()
    assert [r[-1] for r in released] == [2, 3, 1, 4, 5]
    assert counts["odom_rows"] == 3 and counts["bearing_rows"] == 2


def test_the_queue_adds_the_odometry_delay_to_odom_rows_only():
    queue, released, _ = _queue(latency=0.5, delay=0.2)
    queue.add_odometry(1.0, 0.1, 0.0, 0.0, row=1)
    queue.add_bearing(1.1, 11, 0.0, row=2)
    queue.release()
    assert [(r[0], r[1]) for r in released] == [("detection", 1.1), ("odom", 1.2)]


@pytest.mark.parametrize(
    "add, count, message",
    [
        (lambda q: q.add_bearing(0.5, 11, math.nan, row=7), "skipped_nonfinite", "non-finite"),
        (lambda q: q.add_odometry(0.5, math.inf, 0.0, 0.0, row=7), "skipped_nonfinite", "non-finite"),
        (lambda q: q.add_odometry(0.5, 0.0, 0.0, 3.5, row=7), "skipped_nonfinite", r"\|dpsi\| must be below pi"),
        (lambda q: q.add_bearing(0.5, 99, 0.1, row=7), "skipped_unknown_id", "landmark id 99 is not on the map"),
        (lambda q: q.add_bearing(0.5, 11.5, 0.1, row=7), "skipped_unknown_id", "landmark id 11.5 is not on the map"),
        (lambda q: q.add_bearing(0.1, 11, 0.1, row=7), "skipped_late", r"time 0\.1 s is before 1\.0 s"),
    ],
)
def test_bad_rows_raise_naming_the_row_or_are_skipped_and_counted(add, count, message):
    for bad_rows in ("error", "skip"):
        queue, released, counts = _queue(latency=0.0, bad_rows=bad_rows)
        queue.add_odometry(1.0, 0.0, 0.0, 0.0, row=1)
        assert len(released) == 1
        if bad_rows == "error":
            with pytest.raises(LocalizerError, match=f"^row 7: .*{message}"):
                add(queue)
        else:
            add(queue)
            queue.release()
            assert counts[count] == 1 and len(released) == 1


# ---- the interval splitter --------------------------------------------------------------------

NOISE = OdometryNoise(LocalizerConfig().odometry)


def _splitter():
    calls = []
    splitter = IntervalSplitter(
        NOISE,
        lambda delta, sigma, dt: calls.append(("move", delta, sigma, dt)),
        lambda t, index, bearing, row, instant=None, entry=None: calls.append(("detect", t, row, instant)),
    )
    return splitter, calls


def test_the_splitter_cuts_an_interval_at_its_detections_and_the_parts_compose_to_it():
    splitter, calls = _splitter()
    splitter.detection(0.5, 0, 0.1, row=1)  # before the first odom row: the robot still
    splitter.odometry(1.0, (0.0, 0.0, 0.0))
    assert [c[0] for c in calls] == ["detect", "move"] and splitter.start_time == 0.5
    calls.clear()
    delta = (0.05, 0.01, 0.08)
    splitter.detection(1.025, 1, 0.2, row=2)
    splitter.detection(1.06, 2, 0.3, row=3)
    splitter.odometry(1.1, delta)
    assert [c[0] for c in calls] == ["move", "detect", "move", "detect", "move"]
    moves = [c for c in calls if c[0] == "move"]
    pose = np.zeros(3)
    for _, part, _, _ in moves:
        pose = se2.compose(pose, np.array(part))
    assert np.allclose(pose, delta, atol=1e-15)
    assert [dt for *_, dt in moves] == pytest.approx([0.025, 0.035, 0.04], rel=1e-12)  # the parts' durations
    total = np.sum([np.reshape(sigma, (3, 3)) for _, _, sigma, _ in moves], axis=0)
    assert np.allclose(total, NOISE.covariance(se2.log(np.array(delta)), 0.1), rtol=1e-12, atol=0)


def test_a_detection_at_the_odom_rows_time_is_taken_after_the_whole_interval():
    """A detection stamped t_k belongs to (t_{k-1}, t_k] (docs/logs.md: the bearing is seen
    from the pose at the end of that odom row's interval), after every part of it."""
    splitter, calls = _splitter()
    splitter.odometry(1.0, (0.0, 0.0, 0.0))
    calls.clear()
    splitter.detection(1.05, 0, 0.1, row=1)
    splitter.detection(1.1, 1, 0.2, row=2)
    splitter.detection(1.1, 2, 0.3, row=3)
    splitter.odometry(1.1, (0.05, 0.01, 0.08))
    assert [c[0] for c in calls] == ["move", "detect", "move", "detect", "detect"]
    assert [c[-1] for c in calls if c[0] == "move"] == pytest.approx([0.05, 0.05], rel=1e-12)


def test_an_interval_without_detections_is_one_move_over_its_duration():
    splitter, calls = _splitter()
    splitter.odometry(1.0, (0.0, 0.0, 0.0))
    splitter.odometry(1.5, (0.1, 0.0, 0.0))
    (_, delta, sigma, dt) = calls[-1]
    assert delta == (0.1, 0.0, 0.0) and dt == 0.5
    assert sigma == NOISE.flat(0.1, 0.0, 0.0, 0.5)


def test_unidentified_detections_of_one_instant_are_handed_over_together():
    splitter, calls = _splitter()
    splitter.odometry(1.0, (0.0, 0.0, 0.0))
    calls.clear()
    for row, (t, index) in enumerate([(1.02, None), (1.02, None), (1.02, 3), (1.05, None)]):
        splitter.detection(t, index, 0.1 * row, row=row)
    splitter.odometry(1.1, (0.1, 0.0, 0.0))
    detections = [c for c in calls if c[0] == "detect"]
    pair = detections[0][3]
    assert [entry[3] for entry in pair] == [0, 1] and detections[1][3] is pair
    assert detections[2][3] is None and detections[3][3] is None  # with an id; alone in its instant


def test_the_detections_after_the_last_odom_row_are_taken_at_it_or_later():
    splitter, calls = _splitter()
    splitter.odometry(2.0, (0.0, 0.0, 0.0))
    splitter.detection(1.9, 0, 0.1, row=1)  # released late, earlier than the odom row
    splitter.detection(2.3, 0, 0.1, row=2)
    splitter.finish()
    assert [(c[1], c[2]) for c in calls if c[0] == "detect"] == [(2.0, 1), (2.3, 2)]


# ---- the start-up window ----------------------------------------------------------------------


def test_the_window_reckons_the_odometry_and_writes_each_detection_relative_to_now():
    mount = (0.1, 0.0, 0.2)
    window = StartWindow(10.0, mount)
    window.add(0.0, 2, 0.3)
    sigma = [1e-3, 0.0, 0.0, 0.0, 2e-3, 0.0, 0.0, 0.0, 5e-4]
    for _ in range(4):
        window.move((0.25, 0.0, math.pi / 8), sigma)
    window.add(1.0, None, -0.1)
    found = window.detections()
    assert found.indices.tolist() == [2, -1] and found.times.tolist() == [0.0, 1.0]
    now = np.zeros(3)
    for _ in range(4):
        now = se2.compose(now, np.array([0.25, 0.0, math.pi / 8]))
    expected = se2.compose(se2.between(now, np.zeros(3)), np.array(mount))
    assert np.allclose(found.offsets[0], expected, atol=1e-12)
    assert np.allclose(found.offsets[1], mount, atol=1e-15)
    assert np.allclose(found.drift, [4 * 3e-3, 0.0]) and np.allclose(found.turn, [4 * 5e-4, 0.0])
    assert window.identified() == 1
    window.keep_since(0.5)
    assert window.detections().times.tolist() == [1.0]


def test_the_window_keeps_its_seconds_and_at_most_its_count():
    window = StartWindow(2.0, (0.0, 0.0, 0.0))
    for k in range(100):
        window.add(0.01 * k, 0, 0.0)
    assert len(window.detections().times) == WINDOW_DETECTIONS
    window.add(5.0, 1, 0.0)
    assert window.detections().times.tolist() == [5.0]


def test_a_run_of_parts_moves_the_window_as_each_part_alone():
    """StartWindow.move_run of four parts (deltas 3 floats each, states 16 floats each ending
    with the part's Σxx, Σyy, Σψψ, both buffers longer than the run) gives the detections
    (offsets, drift, turn) that ``move`` of each part gives."""
    rng = np.random.default_rng(7)
    deltas = rng.normal(0.0, [0.02, 0.005, 0.01], (4, 3))
    diagonals = rng.uniform(1e-6, 1e-4, (4, 3))
    one, run = StartWindow(10.0, (0.1, 0.0, 0.2)), StartWindow(10.0, (0.1, 0.0, 0.2))
    for window in (one, run):
        window.add(0.0, 1, 0.1)
    for delta, (sxx, syy, spp) in zip(deltas, diagonals):
        one.move(delta.tolist(), [sxx, 0.0, 0.0, 0.0, syy, 0.0, 0.0, 0.0, spp])
    states = np.full((5, 16), 99.0)
    states[:4, 13:] = diagonals
    run.move_run(deltas.ravel().tolist() + [99.0, 99.0, 99.0], states.ravel().tolist(), 4, 16)
    for window in (one, run):
        window.add(1.0, 2, 0.2)
    a, b = one.detections(), run.detections()
    assert np.array_equal(a.offsets, b.offsets)
    assert a.drift.tolist() == b.drift.tolist() and a.turn.tolist() == b.turn.tolist()
    assert a.drift[0] == pytest.approx(diagonals[:, :2].sum()) and a.turn[0] == pytest.approx(diagonals[:, 2].sum())


# ---- the associator ---------------------------------------------------------------------------


class _Filter:
    """Stands in for a filter: a fixed pose and covariance; update takes what ``takes``
    says and records the calls."""

    def __init__(self, pose, covariance=None, takes=True):
        self.pose, self.takes = np.asarray(pose, dtype=float), takes
        self.covariance = np.diag([1e-4, 1e-4, 1e-4]) if covariance is None else covariance
        self.updates, self.asked = [], 0

    def pose_and_covariance(self):
        self.asked += 1
        return self.pose, self.covariance

    def update(self, landmark, bearing):
        self.updates.append((landmark, bearing))
        return self.takes


def _bearings(pose, points=XY):
    beta, _, _ = bearings_and_jacobian(np.asarray(pose, dtype=float), (0.0, 0.0, 0.0), points)
    return beta


def test_an_identified_detection_is_accepted_or_gated_by_the_filter():
    associator = Associator(LandmarkMap(XY, IDS), LocalizerConfig())
    taking, refusing = _Filter([0.0, 0.0, 0.0]), _Filter([0.0, 0.0, 0.0], takes=False)
    assert associator.associate(taking, 2, 0.5) == ("accepted", 2) and taking.updates == [(13, 0.5)]
    assert associator.associate(refusing, 2, 0.5) == ("gated", 2)


def test_an_unidentified_detection_is_associated_ambiguous_or_rejected():
    associator = Associator(LandmarkMap(XY, IDS), LocalizerConfig())
    pose = [0.2, -0.1, 0.3]
    beta = _bearings(pose)
    filter = _Filter(pose)
    assert associator.associate(filter, None, float(beta[1])) == ("associated", 1)
    assert filter.updates == [(12, float(beta[1]))]
    gap = float(beta[0] + 0.5 * (beta[1] - beta[0]))
    assert associator.associate(filter, None, gap) == ("rejected", None)
    assert associator.associate(_Filter(pose, takes=False), None, float(beta[1]))[0] == "rejected"
    uncertain = _Filter(pose, np.diag([1e-4, 1e-4, 4.0]))  # a heading unknown by 2 rad
    assert associator.associate(uncertain, None, float(beta[1])) == ("ambiguous", None)
    assert uncertain.updates == []


def test_an_instant_is_decided_once_per_filter():
    associator = Associator(LandmarkMap(XY, None), LocalizerConfig())
    pose = [0.0, 0.0, 0.0]
    beta = _bearings(pose)
    instant = [(1.0, None, float(beta[k]), k) for k in (0, 2)]
    one, other = _Filter(pose), _Filter(pose)
    decided = [associator.associate(one, None, e[2], instant, e) for e in instant]
    assert decided == [("associated", 0), ("associated", 2)] and one.asked == 1
    associator.associate(other, None, instant[0][2], instant, instant[0])
    assert other.asked == 1 and one.updates == [(0, instant[0][2]), (2, instant[1][2])]


# ---- the initializer --------------------------------------------------------------------------


def test_the_start_with_ids_finds_the_pose_from_the_window_and_builds_the_configured_filter():
    config = LocalizerConfig().updated({"filter": {"type": "pose", "bearing_sigma": 0.002}})
    map = LandmarkMap(XY, IDS)
    initializer = Initializer(map, config, Associator(map, config).gate(1))
    truth = np.array([0.4, -0.3, 0.7])
    window = StartWindow(10.0, (0.0, 0.0, 0.0))
    attempts = []
    for k, bearing in enumerate(_bearings(truth)):
        window.add(0.1 * k, k, float(bearing))
        attempts.append(initializer.due(window))
    assert [a is not None for a in attempts] == [False, False, True, True, True]
    detections = attempts[-1]
    assert initializer.identifies(detections)
    pose, covariance = initializer.with_ids(detections)
    assert np.allclose(pose, truth, atol=1e-9) and np.all(np.linalg.eigvalsh(covariance) > 0)
    assert isinstance(initializer.new_filter(pose, covariance), PoseEKF)
    too_few = window.detections().subset(np.arange(5) < 3)  # 3 inliers, fewer than max(4, 12 // 3)
    assert initializer.with_ids(too_few) is None


FAR = np.array([[6.0, -2.4], [8.0, 0.0], [6.0, 2.4], [-3.0, 2.0], [-3.5, -2.5], [0.5, -4.0]])
"""Three landmarks ahead in a narrow cone (a weak resection), three more around."""


def _window_of(landmarks, bias, seen=12, seed=1):
    """WindowDetections from the robot at the origin (heading 0, not moving): each landmark
    of FAR seen ``seen`` times, its bearings sharing its ``bias`` (rad) plus 0.05 deg noise."""
    indices = np.repeat(landmarks, seen)
    beta = _bearings((0.0, 0.0, 0.0), FAR[indices])
    noise = np.random.default_rng(seed).normal(0.0, math.radians(0.05), len(indices))
    n = len(indices)
    zeros = np.zeros(n)
    return WindowDetections(
        np.linspace(-5.0, 0.0, n), np.zeros((n, 3)), beta + np.repeat(bias, seen) + noise, indices, zeros, zeros
    )


def test_a_start_from_few_landmarks_seen_many_times_is_refused_until_more_landmarks_confirm_it():
    config = LocalizerConfig().updated({"filter": {"type": "pose", "bearing_sigma": 0.0105}})
    map = LandmarkMap(FAR, list(range(len(FAR))))
    gate = Associator(map, config).gate(1)
    initializer = Initializer(map, config, gate)
    three = _window_of([0, 1, 2], np.radians([1.0, -1.0, 1.0]))  # biases of 1.7 sigma, one per landmark
    # main's rule (the fit's covariance, errors independent): 1.8 m off at a position sigma of 0.1-0.16 m
    pose, covariance, inliers = pose_with_ids(three.offsets, FAR[three.indices], three.bearings, 0.0105, gate=gate)
    assert inliers.all() and well_determined(covariance) and math.hypot(*pose[:2]) > 1.5
    assert initializer.with_ids(three) is None  # each landmark counts once: not known to START_SIGMA
    six = _window_of(range(6), np.radians([1.0, -1.0, 1.0, 0.3, -0.3, 0.2]))
    pose, _ = initializer.with_ids(six)
    assert math.hypot(*pose[:2]) < 0.05


def test_the_start_covariance_counts_one_landmark_once_and_a_shared_heading_drift_in_the_heading():
    pose = np.array([0.3, -0.2, 0.4])
    _, h, _ = bearings_and_jacobian(pose, np.zeros(3), XY)
    variances, sigma, landmarks = np.full(5, 0.01**2), 0.01, np.arange(5)
    alone = correlated_covariance(h, variances, landmarks, sigma, np.zeros(5))
    assert np.allclose(alone, np.linalg.inv(h.T @ h) * sigma**2)  # independent errors: the fit's own
    copies = correlated_covariance(
        np.tile(h, (4, 1)), np.tile(variances, 4), np.tile(landmarks, 4), sigma, np.zeros(20)
    )
    assert np.allclose(copies, alone)  # four detections of each landmark: no better than one each
    drift = correlated_covariance(h, variances, landmarks, sigma, np.full(5, 0.003))
    assert np.allclose(drift - alone, np.diag([0.0, 0.0, 0.003]), atol=1e-12)  # a drift all share: the heading's


def test_without_three_identified_detections_a_start_is_tried_every_few_detections():
    map = LandmarkMap(XY, IDS)
    initializer = Initializer(map, LocalizerConfig(), 9.0)
    window = StartWindow(10.0, (0.0, 0.0, 0.0))
    due = []
    for k in range(2 * ATTEMPT_EVERY):
        window.add(0.1 * k, None, 0.0)
        due.append(initializer.due(window) is not None)
    assert due == ([False] * (ATTEMPT_EVERY - 1) + [True]) * 2
    assert not initializer.identifies(window.detections())


# ---- the hypothesis search --------------------------------------------------------------------


class _ScriptedAssociator:
    """The likelihood and the outcome of the next detection, per filter."""

    def __init__(self):
        self.script = {}

    def log_likelihood(self, filter, bearing, clutter, index=None):
        return self.script[id(filter)][0]

    def associate(self, filter, index, bearing, instant=None, entry=None):
        return self.script[id(filter)][1], None


def _search(confirm=3, lead=5.0, poses=((0.0, 0.0, 0.0), (2.0, 0.0, 0.0))):
    config = LocalizerConfig().updated({"association": {"confirm": confirm, "lead": lead}})
    associator = _ScriptedAssociator()
    search = HypothesisSearch(LandmarkMap(XY, IDS), config, associator)
    filters = [_Filter(pose) for pose in poses]
    search.candidates = [Candidate(f) for f in filters]
    return search, associator, filters


def test_the_best_candidate_is_adopted_once_confirmed_and_ahead_by_the_lead():
    search, script, (a, b) = _search(confirm=3, lead=5.0)
    script.script = {id(a): (-1.0, "associated"), id(b): (-3.0, "associated")}
    assert search.verify(None, 0.0) is None  # 1 association, 2 nats ahead
    assert search.verify(None, 0.0) is None  # 2, 4 nats
    assert search.verify(None, 0.0) is a  # 3 associations, 6 nats ahead
    assert [c.filter for c in search.candidates] == [a, b]


def test_a_lone_candidate_leads_by_any_amount():
    search, script, (a,) = _search(confirm=2, poses=((0.0, 0.0, 0.0),))
    script.script = {id(a): (-50.0, "associated")}
    assert search.verify(None, 0.0) is None
    assert search.verify(None, 0.0) is a


def test_candidates_die_refused_pruned_met_or_failed():
    search, script, (a, b) = _search(confirm=100)
    script.script = {id(a): (0.0, "associated"), id(b): (0.0, "rejected")}
    for _ in range(3):
        search.verify(None, 0.0)
    assert [c.filter for c in search.candidates] == [a]  # b: 3 refusals of 3
    search, script, (a, b) = _search(confirm=100, lead=5.0)
    script.script = {id(a): (0.0, "associated"), id(b): (-(PRUNE + 1.0), "associated")}
    search.verify(None, 0.0)
    assert [c.filter for c in search.candidates] == [a]  # b: more than PRUNE nats behind
    search, script, (a, b) = _search(confirm=100, poses=((0.0, 0.0, 0.0), (0.1, 0.0, 0.05)))
    script.script = {id(a): (-2.0, "associated"), id(b): (-1.0, "associated")}
    search.verify(None, 0.0)
    assert [c.filter for c in search.candidates] == [b]  # they met: the likelier is kept
    search, script, (a, b) = _search(confirm=100)
    script.script = {id(a): (0.0, "associated"), id(b): (0.0, "associated")}
    b._predict_floats = lambda delta, sigma: (_ for _ in ()).throw(ValueError("cannot go on"))
    a._predict_floats = lambda delta, sigma: None
    search.predict((0.1, 0.0, 0.0), [0.0] * 9)
    search.verify(None, 0.0)
    assert [c.filter for c in search.candidates] == [a]


# ---- the track monitor ------------------------------------------------------------------------


def test_refusals_in_a_row_lose_the_track_from_the_first_of_them():
    monitor = TrackMonitor(lost_after=3, nis_window=30)
    assert monitor.observe(1.0, False) is None and monitor.observe(2.0, True, 1.0) is None
    assert monitor.observe(3.0, False) is None and monitor.observe(4.0, False) is None
    assert monitor.observe(5.0, False) == 3.0
    assert monitor.observe(6.0, False) is None  # it starts over


def test_a_mean_nis_above_its_bound_loses_the_track_keeping_the_last_second():
    monitor = TrackMonitor(lost_after=20, nis_window=4)
    assert monitor.nis_bound == pytest.approx(18.467 / 4, rel=1e-4)
    for k in range(3):
        assert monitor.observe(float(k), True, 5.0) is None  # the window not full yet
    assert monitor.observe(3.0, True, 5.0) == 2.0
    for k in range(10):
        assert monitor.observe(10.0 + k, True, 4.0) is None  # below the bound


# ---- the recorder -----------------------------------------------------------------------------


def test_the_recorder_keeps_rows_events_and_decisions():
    recorder = Recorder(record=True)
    recorder.row(0.0, None)
    recorder.decide(3, "searching", None)
    recorder.started(0.5)
    recorder.row(1.0, _Filter([1.0, 2.0, 0.5]))
    recorder.suspected(1.5, np.array([1.0, 2.0, 0.5]), np.eye(3))
    recorder.lost(2.0, np.array([1.1, 2.0, 0.5]), 2.0 * np.eye(3))
    recorder.started(2.5)
    assert [r[3] for r in recorder.trajectory] == [SEARCHING, TRACKING]
    assert recorder.trajectory[1][1].tolist() == [1.0, 2.0, 0.5] and recorder.decisions == [(3, "searching", None)]
    summary = recorder.summary(start_time=0.25)
    assert summary["first_pose_after_s"] == 0.25 and summary["counts"]["initializations"] == 2
    assert summary["counts"]["lost"] == 1 and summary["counts"]["suspicions"] == 1
    assert summary["track_events"] == [
        {"t": 0.5, "event": "start"},
        {"t": 1.5, "event": "suspicion"},
        {"t": 2.0, "event": "lost"},
        {"t": 2.5, "event": "start"},
    ]
    assert summary["suspicions"] == [{"t": 1.5, "pose": [1.0, 2.0, 0.5], "covariance": np.eye(3).tolist()}]
    assert summary["losses"] == [{"t": 2.0, "pose": [1.1, 2.0, 0.5], "covariance": (2.0 * np.eye(3)).tolist()}]
    assert Recorder().decisions is None


def test_an_initial_pose_is_the_first_pose_at_the_logs_start():
    recorder = Recorder()
    recorder.started(None)
    recorder.known_from_start()
    assert recorder.summary(start_time=3.0)["first_pose_after_s"] == 0.0 and recorder.events == []
    assert Recorder().summary(start_time=None)["first_pose_after_s"] is None


# ---- the verdict ------------------------------------------------------------------------------


def _verdict(odom, tracked, detections, accepted, largest_bearing=1.0, **config):
    counts = {"odom_rows": odom, "bearing_rows": detections, "accepted": accepted}
    return verdict(counts, tracked, largest_bearing, VerdictConfig(**config))


def test_the_verdict_passes_at_both_shares_and_fails_below_either():
    """tracked 3/4 and accepted 3/10 against min_tracked 0.75 and min_accepted 0.3: a share
    that reaches its minimum passes ("less than" fails, docs/localize.md)."""
    at = _verdict(4, 3, 10, 3, min_tracked=0.75, min_accepted=0.3)
    assert at == {"tracked_share": 0.75, "accepted_share": 0.3, "passed": True, "reason": None}
    for odom, tracked, detections, accepted in ((4, 2, 10, 3), (4, 3, 10, 2), (4, 2, 10, 2)):
        result = _verdict(odom, tracked, detections, accepted, min_tracked=0.75, min_accepted=0.3)
        assert result["passed"] is False and result["reason"].startswith("tracked ")
        assert (result["tracked_share"], result["accepted_share"]) == (tracked / odom, accepted / detections)


def test_a_failed_verdict_gives_both_shares_in_percent_and_the_likely_cause():
    result = _verdict(8, 2, 40, 5)  # the defaults: min_tracked 0.5, min_accepted 0.3
    assert result["reason"] == (
        "tracked 25.0 % of 8 odom rows (min_tracked 50 %), "
        "accepted 12.5 % of 40 detections (min_accepted 30 %); "
        "likely cause: a map (LANDMARKS.csv) that does not match the detections, or bearings of the other sign "
        "(a mirrored sensor, a wrong [sensor] mount yaw)"
    )


@pytest.mark.parametrize(
    "odom, detections, largest_bearing, cause",
    [
        (0, 0, 0.0, "the log has no rows"),
        (0, 6, 1.0, "the log has no odom rows (only bearings)"),
        (5, 0, 0.0, "the log has no detections (only odometry)"),
        (5, 6, math.radians(123.4567), "a map (LANDMARKS.csv)"),
        (5, 6, 2.0 * math.pi, "a map (LANDMARKS.csv)"),  # beyond 2π is degrees, 2π itself is not
        (5, 6, 7.0, "bearings in degrees (the largest |bearing| is 7)"),
        (5, 6, 123.4567891, "bearings in degrees (the largest |bearing| is 123.457)"),
    ],
)
def test_the_likely_cause_is_read_from_the_log_alone(odom, detections, largest_bearing, cause):
    """An empty side of the log has a share of 0 (not a division by zero), and the cause
    names what is missing, else bearings beyond 2π (degrees), else the map or the sign."""
    result = _verdict(odom, 0, detections, 0, largest_bearing)
    assert (result["tracked_share"], result["accepted_share"], result["passed"]) == (0.0, 0.0, False)
    assert result["reason"].partition("; likely cause: ")[2].startswith(cause)
    assert result["reason"].startswith(f"tracked 0.0 % of {odom} odom rows (min_tracked 50 %), accepted 0.0 % of ")


def test_the_map_s_grid_is_built_once_per_cell_and_a_pose_not_finite_is_near_every_landmark():
    """LandmarkMap.grid keeps one grid per cell size; Associator.near from a pose that is not
    finite (no radius bounds the view) gives every landmark of the map, in order."""
    landmarks = LandmarkMap(XY, IDS)
    assert landmarks.grid(5.0) is landmarks.grid(5.0) and landmarks.grid(5.0) is not landmarks.grid(6.0)
    associator = Associator(landmarks, LocalizerConfig())
    assert associator.near(np.array([np.nan, 0.0, 0.0]), np.eye(3)).tolist() == list(range(len(XY)))
