"""The span of a log's bearings against the configured field of view
(runtime/localizer/view.py): its quantiles to a bin, the bearings beyond the view counted,
the unseen part of a side named, and the localizer's summary and report on a simulated
camera log with part of its image masked (the report's words: tests/test_cli.py)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from anglestate.logs import events as ev
from anglestate.runtime.localizer import Localizer
from anglestate.runtime.localizer.view import BINS, MIN_DETECTIONS, TAIL, UNSEEN_SHARE, BearingSpan

sys.path.insert(0, str(Path(__file__).parent))
import simulated_logs as sl  # noqa: E402
from test_localizer import _feed  # noqa: E402

FOV = 1.117
BIN = 2.0 * math.pi / BINS


def _span(bearings, field_of_view=FOV):
    span = BearingSpan(field_of_view)
    for bearing in bearings:
        span.add(float(bearing))
    return span.summary()


def test_the_quantiles_are_the_bins_of_the_order_statistics():
    """Uniform bearings in [-0.2, 0.5]: the low quantile is the lower edge of the bin that
    holds the order statistic floor(TAIL n), the high one the upper edge of the bin of the
    n - 1 - floor(TAIL n)-th, each clipped to the extremes; min and max exact."""
    rng = np.random.default_rng(3)
    bearings = rng.uniform(-0.2, 0.5, 5000)
    s = _span(bearings)
    ordered = np.sort(bearings)
    k = int(math.floor(TAIL * len(bearings)))
    low, high = s["quantiles"]
    assert ordered[k] - BIN < low <= ordered[k]
    assert ordered[-1 - k] <= high < ordered[-1 - k] + BIN
    assert (s["min"], s["max"]) == (ordered[0], ordered[-1])
    assert s["detections"] == len(bearings)


def test_a_side_that_sees_nothing_is_named():
    """Bearings only in [-0.2, 0.5] of a ±0.5585 view: the right 0.3585 rad unseen (more
    than UNSEEN_SHARE of the view), the left 0.0585 (less): only the right is narrower."""
    s = _span(np.random.default_rng(4).uniform(-0.2, 0.5, 2000))
    right, left = s["unseen"]
    assert right == pytest.approx(0.5 * FOV - 0.2, abs=2 * BIN)
    assert left == pytest.approx(0.5 * FOV - 0.5, abs=2 * BIN)
    assert right > UNSEEN_SHARE * FOV > left
    assert s["narrower"] == ["right"]
    mirrored = _span(-np.random.default_rng(4).uniform(-0.2, 0.5, 2000))
    assert mirrored["narrower"] == ["left"]
    full = _span(np.random.default_rng(5).uniform(-0.55, 0.55, 2000))
    assert full["narrower"] == [] and max(full["unseen"]) < UNSEEN_SHARE * FOV


def test_bearings_beyond_the_view_are_counted_after_wrapping():
    """Beyond ±FOV/2 counted, whatever the bearing's turn: 2π + 0.1 is 0.1, inside; −2π −
    0.6 is −0.6, outside."""
    bearings = [0.0, 0.6, -0.57, 0.55, 2.0 * math.pi + 0.1, -2.0 * math.pi - 0.6, math.pi]
    s = _span(bearings)
    assert s["outside"] == 4  # 0.6, -0.57, -0.6 and pi
    assert s["min"] == pytest.approx(-0.6) and s["max"] == pytest.approx(math.pi)


def test_a_full_circle_has_no_edges_and_few_bearings_no_unseen_part():
    s = _span(np.random.default_rng(6).uniform(-0.2, 0.5, 500), 2.0 * math.pi)
    assert s["configured"] is None and s["unseen"] is None and s["narrower"] == [] and s["outside"] == 0
    few = _span(np.random.default_rng(6).uniform(-0.2, 0.5, MIN_DETECTIONS - 1))
    assert few["unseen"] is None and few["narrower"] == []
    assert _span(np.random.default_rng(6).uniform(-0.2, 0.5, MIN_DETECTIONS))["narrower"] == ["right"]
    assert _span([]) is None


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_bearing_that_is_not_finite_is_refused_by_name(bad):
    with pytest.raises(ValueError, match=repr(bad)):
        BearingSpan(FOV).add(bad)


@pytest.mark.parametrize("bad", [0.0, -1.0, 7.0, "wide"])
def test_a_field_of_view_outside_the_circle_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="field_of_view"):
        BearingSpan(bad)


def _run(rows):
    loc = Localizer(sl.LANDMARKS, sl.IDS, sl.CONFIG)
    _feed(loc, rows)
    return loc.summary()


def test_the_localizer_reports_a_masked_camera():
    """The simulated camera log (±32°, a mount): its summary's span is that of its bearing
    rows, with no narrower side; the same log with every detection right of −0.1 rad
    dropped (a masked part of the image) names the right side, unseen to within a bin of
    its truth, and the report says so."""
    rows, _, _ = sl.simulate(1, duration=40.0)
    bearings = [r.bearing for r in rows if isinstance(r, ev.BearingRow)]
    s = _run(rows)["bearing_span"]
    assert s["detections"] == len(bearings)
    assert (s["min"], s["max"]) == (min(bearings), max(bearings))
    assert s["narrower"] == []
    masked = [r for r in rows if not (isinstance(r, ev.BearingRow) and r.bearing < -0.1)]
    m = _run(masked)["bearing_span"]
    assert m["narrower"] == ["right"]
    kept = np.array([r.bearing for r in masked if isinstance(r, ev.BearingRow)])
    k = int(math.floor(TAIL * len(kept)))
    assert m["unseen"][0] == pytest.approx(np.sort(kept)[k] + 0.5 * sl.FIELD_OF_VIEW, abs=BIN)


def _bin_edge(bearing, upper=False):
    """The lower (upper) edge of the histogram bin that holds a bearing in (−π, π)."""
    return -math.pi + BIN * (math.floor((bearing + math.pi) / BIN) + upper)


def test_the_quantiles_are_exact_bin_edges_of_the_right_order_statistic():
    """200 bearings 5 mrad apart (each in its own bin): TAIL × 200 = 1 exactly, so the low
    quantile is the lower edge of the second smallest one's bin and the high one the upper
    edge of the second largest's (the first bearing beyond the TAIL share, not the one at
    it); the configured view is [−FOV/2, FOV/2]."""
    bearings = np.linspace(-0.5, 0.495, 200)
    assert TAIL * len(bearings) == 1.0
    s = _span(bearings)
    assert s["quantiles"][0] == pytest.approx(_bin_edge(bearings[1]), abs=1e-12)
    assert s["quantiles"][1] == pytest.approx(_bin_edge(bearings[-2], upper=True), abs=1e-12)
    assert s["configured"] == [-0.5 * FOV, 0.5 * FOV]


@pytest.mark.parametrize("where", [math.pi, -math.pi, -math.pi + 0.5 * BIN])
def test_bearings_at_the_ends_of_the_circle_are_in_its_end_bins(where):
    """Every bearing at π (−π wraps to π) or just above −π: both quantiles are that bearing
    (each bin's edge clipped to the extremes), from either end of the histogram."""
    s = _span([where] * 300, 2.0 * math.pi)
    angle = math.pi if abs(where) == math.pi else where
    assert s["quantiles"] == [pytest.approx(angle, abs=1e-12)] * 2


def test_the_view_edges_and_the_unseen_share_are_where_they_are_said_to_be():
    """A bearing exactly at +FOV/2 is inside; an unseen part of 0.1 rad (under a tenth of
    the 1.117 rad view) is not a narrower side, 0.13 rad is; views of any width in (0, 2π]
    are taken (0.5 rad, and the circle's bound with the config's 1e-9 slack)."""
    assert _span([0.5 * FOV, -0.5 * FOV, 0.0])["outside"] == 0
    grid = np.linspace(-0.5 * FOV + 0.1, 0.5 * FOV, 400)
    assert _span(grid)["narrower"] == []
    assert _span(np.linspace(-0.5 * FOV + 0.13, 0.5 * FOV, 400))["narrower"] == ["right"]
    assert _span(np.linspace(-0.2, 0.2, 200), 0.5)["configured"] == [-0.25, 0.25]
    assert _span([0.0], 2.0 * math.pi + 1e-9)["configured"] is None
