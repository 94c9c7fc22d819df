"""The odometry delay from the log itself: a grid of candidate delays, each a whole run of
the log, the one of the highest predictive log-likelihood kept.

A delay d adds d s to every odom row's time ([odometry] delay; event_queue). Each candidate
runs the localizer over every row with delay = d and scores it by its summary's
``log_likelihood``, Σ log((1 − ε) N(ν; 0, S) + ε/2π) over the detections decided while
tracking (localizer.LIKELIHOOD_CLUTTER; without ids the associated ones, and the clutter
term for each one no landmark explains): a delay that puts the odometry where the motion
was predicts the bearings better, and the clutter term keeps a few wild bearings from
deciding. No ground truth is used. On MRCLAM run 6 it picks 0.2–0.3 s on all five robots
(docs/localize.md), where the cross-correlation of the commands with the truth peaks.
Costs one run of the log per candidate; the chosen run is the result (nothing is run again).
"""

from typing import NamedTuple

from .localizer import Localizer
from .replay import run


class DelayCandidate(NamedTuple):
    """One candidate's run: its delay (s), log-likelihood, the detections it scored (fused,
    gated or rejected while tracking), its losses and events per second."""

    delay: float
    log_likelihood: float
    scored: int
    lost: int
    events_per_second: float


class DelaySearch(NamedTuple):
    """The chosen candidate and its localizer (finished), and every candidate in the grid's
    order."""

    chosen: DelayCandidate
    localizer: Localizer
    candidates: list

    @property
    def delay(self):
        """s: the chosen delay."""
        return self.chosen.delay

    def summary(self):
        """{"chosen": delay, "candidates": [{delay, log_likelihood, scored, lost}]} for summary.json."""
        return {
            "chosen": self.delay,
            "candidates": [
                {"delay": c.delay, "log_likelihood": c.log_likelihood, "scored": c.scored, "lost": c.lost}
                for c in self.candidates
            ],
        }


class DelaySearchError(ValueError):
    """A search that cannot choose: no candidate scored a detection (none tracked)."""


def search_delay(landmarks, ids, config, rows, delays=None, progress=None, **options):
    """DelaySearch over ``delays`` (default: config.odometry.delay_search), each a Localizer
    (landmarks, ids, config with that delay, ``options``) fed ``rows`` (replay.run). The highest
    log-likelihood wins; at a tie the first in the grid. progress(done, total) is called
    after each run, if given. DelaySearchError when no candidate scored a detection (no
    track: the criterion says nothing)."""
    delays = tuple(config.odometry.delay_search if delays is None else delays)
    if not delays:
        raise ValueError("search_delay needs at least one candidate delay")
    candidates, best = [], None
    for done, delay in enumerate(delays, 1):
        localizer = Localizer(
            landmarks, ids, config.updated({"odometry": {"delay": delay, "delay_search": []}}), **options
        )
        rate = run(localizer, rows)
        counts = localizer.counts
        scored = counts["accepted"] + counts["gated"] + counts["rejected"]
        candidate = DelayCandidate(float(delay), localizer.log_likelihood, scored, counts["lost"], rate)
        candidates.append(candidate)
        if best is None or candidate.log_likelihood > best[0].log_likelihood:
            best = (candidate, localizer)
        if progress is not None:
            progress(done, len(delays))
    if not any(c.scored for c in candidates):
        raise DelaySearchError(
            f"the delay search over {list(delays)} s scored no detection: no candidate ever tracked; "
            "set [odometry] delay instead"
        )
    return DelaySearch(*best, candidates)
