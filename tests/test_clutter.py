"""Association against clutter drawn uniformly, near the true bearings too (issue 25).

tests/test_localizer.py keeps its spurious detections 0.05 rad (25 σ) from every true
bearing, so that none is associated holds partly by construction. Here they are drawn
uniformly over the circle, and half of them uniformly within 0.05 rad of a true bearing,
where a reflection cannot be told from the landmark by its bearing: there the right answer
is "ambiguous" (nothing in a bearing says it is not the landmark), and the localizer takes
it for that landmark or calls it ambiguous, never takes it for another. Each spurious
detection is judged by its NIS ν²/S against each landmark for the filter's own prediction
(its trajectory's pose carried along the twist to the detection's time, S = h C hᵀ + σ²),
those within 20 % of the gate g = χ²₁(0.99) either way left unjudged:

- outside every landmark's gate: rejected (seen: all of 250);
- inside one landmark's gate: associated with that landmark or ambiguous (seen: 25 of 25
  associated with it; 27 of 283 spurious detections associated in all);
- and the tracking stays consistent: the NEES inside its 95 % band at least 90 % of the
  time (seen: 94 % and 96 %).
"""

import numpy as np
import pytest
from test_localizer import LANDMARKS, SIGMA, _feed, _localizer, _nees_inside, simulate, truth

from anglestate.runtime import se2
from anglestate.runtime.consistency import chi2_quantile
from anglestate.runtime.triangulation import wrap_angle

MARGIN = 0.2  # NIS within 20 % of the gate either way: not judged


def _predicted(loc, t):
    """The filter's pose and covariance at time t: its trajectory rows (one per odom row)
    before and after t, the pose interpolated along the constant twist between them (as the
    localizer splits an odometry interval at a detection), the covariance of the row before."""
    times = np.array([row[0] for row in loc.trajectory])
    k = int(np.searchsorted(times, t))
    if k == 0 or k >= len(times) or loc.trajectory[k - 1][1] is None or loc.trajectory[k][1] is None:
        return None, None
    (t0, p0, c0, _), (t1, p1, _, _) = loc.trajectory[k - 1], loc.trajectory[k]
    return se2.compose(p0, se2.exp(se2.log(se2.between(p0, p1)) * ((t - t0) / (t1 - t0)))), c0


def _judged(rows, spurious, loc, gate):
    """{row: (landmarks whose gate it is inside, outside every gate)}, by the NIS ν²/S of
    the filter's prediction (S = h C hᵀ + σ²), with MARGIN either side of the gate."""
    judged = {}
    for k in spurious:
        row = rows[k]
        pose, c = _predicted(loc, row.t)
        if pose is None:
            continue
        dx, dy = LANDMARKS[:, 0] - pose[0], LANDMARKS[:, 1] - pose[1]
        r2 = dx * dx + dy * dy
        h = np.stack([dy / r2, -dx / r2, -np.ones(len(LANDMARKS))], axis=1)
        s = np.einsum("ij,jk,ik->i", h, c, h) + SIGMA**2
        nis = wrap_angle(row.bearing - (np.arctan2(dy, dx) - pose[2])) ** 2 / s
        judged[k] = (set(np.flatnonzero(nis < (1 - MARGIN) * gate).tolist()), bool(np.all(nis > (1 + MARGIN) * gate)))
    return judged


@pytest.mark.parametrize("name", ["angular", "pose"])
def test_uniform_clutter_is_rejected_or_taken_only_for_the_landmark_it_hides_behind(name):
    inside_seen = 0  # spurious detections inside a gate: those the old clearance ruled out
    for seed in (30, 31):
        rows, times, poses, spurious = simulate(
            seed, duration=40.0, clutter=0.1, ids=False, clearance=0.0, near_share=0.5
        )
        loc = _localizer(filter={"type": name}, record=True)
        _feed(loc, rows)
        outcomes = {row: (outcome, index) for row, outcome, index in loc.decisions}
        judged = _judged(rows, spurious, loc, chi2_quantile(0.99, 1))
        assert len(judged) > 120
        far = [k for k, (inside, outside) in judged.items() if outside]
        hidden = [k for k, (inside, outside) in judged.items() if len(inside) == 1]
        assert len(far) > 100 and len(hidden) >= 5, (len(far), len(hidden))
        assert [outcomes[k] for k in far if outcomes[k][0] != "rejected"] == []
        for k in hidden:
            (landmark,) = judged[k][0]
            assert outcomes[k] in (("associated", landmark), ("ambiguous", None)), (k, outcomes[k], landmark)
        inside_seen += len(hidden)
        share, count = _nees_inside(loc, times, poses)
        assert count == len(times) and share >= 0.9, share
        assert loc.counts["lost"] == 0
    assert inside_seen > 10


def test_the_clutter_reaches_the_true_bearings():
    """The simulated clutter of the test above: about half of it within 0.05 rad of a true
    bearing (the half drawn there, and the uniform half's 8 % of the circle), some of it
    within the gate's half width of about 5 mrad, and down to 1 mrad."""
    rows, _, _, spurious = simulate(30, duration=40.0, clutter=0.1, ids=False, clearance=0.0, near_share=0.5)
    offsets = []
    for k in spurious:
        pose = truth(rows[k].t)
        true = np.arctan2(LANDMARKS[:, 1] - pose[1], LANDMARKS[:, 0] - pose[0]) - pose[2]
        offsets.append(float(np.abs(wrap_angle(rows[k].bearing - true)).min()))
    offsets = np.array(offsets)
    assert 0.4 < np.mean(offsets < 0.05) < 0.7
    assert np.mean(offsets < 5e-3) > 0.02 and offsets.min() < 1e-3
