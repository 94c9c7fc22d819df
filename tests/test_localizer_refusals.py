"""A step or an update the track's filter refuses (a covariance it would leave indefinite
beyond rounding) is counted as `refused` and never ends the run: a refused update leaves
the track as it was, a refused odometry step ends the track (a loss) and the start-up
begins again (runtime/localizer/localizer.py)."""

import numpy as np
import pytest
from test_localizer import _feed, _localizer, simulate

from anglestate.runtime.filters import AngularStateEKF, PoseEKF


def _refusing(cls, method, at, monkeypatch):
    """cls.method raising, as the filter's status check does, on its calls number ``at``."""
    original = getattr(cls, method)
    calls = {"n": 0}

    def refusing(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] in at:
            raise ValueError("predict would leave the covariance indefinite beyond rounding (test)")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(cls, method, refusing)
    return calls


@pytest.mark.parametrize("cls, kind", [(PoseEKF, "pose"), (AngularStateEKF, "angular")])
def test_a_refused_update_is_counted_and_the_track_kept(cls, kind, monkeypatch):
    rows, times, poses, _ = simulate(3, duration=12.0)
    loc = _localizer(filter={"type": kind})
    _refusing(cls, "update", {40, 41, 42}, monkeypatch)
    _feed(loc, rows)
    counts = loc.counts
    assert counts["refused"] == 3 and counts["lost"] == 0 and counts["initializations"] == 1
    t, pose, _, state = loc.trajectory[-1]
    assert state == "tracking" and t == times[-1]
    assert np.hypot(*(np.asarray(pose[:2]) - poses[-1][:2])) < 0.05  # the track went on


@pytest.mark.parametrize("cls, kind", [(PoseEKF, "pose"), (AngularStateEKF, "angular")])
def test_a_refused_step_ends_the_track_and_the_start_up_begins_again(cls, kind, monkeypatch):
    rows, times, poses, _ = simulate(3, duration=12.0)
    loc = _localizer(filter={"type": kind})
    _refusing(cls, "_predict_floats", {200}, monkeypatch)
    _feed(loc, rows)
    counts = loc.counts
    assert counts["refused"] == 1 and counts["lost"] == 1 and counts["initializations"] == 2
    t, pose, _, state = loc.trajectory[-1]
    assert state == "tracking" and t == times[-1]
    assert np.hypot(*(np.asarray(pose[:2]) - poses[-1][:2])) < 0.05  # a new track, on the robot
