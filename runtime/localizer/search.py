"""The hypothesis search: the start-up without ids, and the rivals of a track.

Hypotheses of which mapped landmarks three of the window's unidentified detections saw,
scored against the window (association.hypotheses_without_ids), become candidates, each
tracked by its own filter on the following odometry and detections (the same association
as tracking, joint per instant) and scored by the predictive log-likelihood of every
detection (``score``: with an id, that landmark's; without, the mixture of those in view).
A candidate dies when more than REFUSED_SHARE of its decided detections are refused (from
three on), when its filter fails, or when it falls PRUNE nats (or ``lead``, if more) behind
the best; two that meet are one. The best is adopted once it has ``confirm`` associations
and leads by ``lead`` nats every other that has as many (one not yet tested so far does
not hold the adoption up); the others run on as the adopted track's rivals
(docs/localize.md).

Beside a track (runtime.localizer.recovery) the candidates are its rivals, starting level
with it: the track is one more candidate, scored the same way, that cannot be adopted (it
already is). A rival dies as above, when it meets the track, or after ``rival_lifetime``
detections; it replaces the track only by leading it, and every other rival, by ``lead``.
"""

import math

import numpy as np

from ..association import hypotheses_without_ids, near
from .initializer import inflated, well_determined

MAX_CANDIDATES = 64
"""Without ids the start-up tracks at most this many candidate poses, found together."""

REFUSED_SHARE = 0.25
"""A candidate dies once more than this share of the detections it decided (with at least
three) were refused: no landmark of its map in the gate, or its filter's gate."""

CLUTTER = 0.05
"""The share of spurious detections the start-up's likelihoods assume."""

PRUNE = 20.0
"""nats: a candidate whose log-likelihood falls this far (or ``lead``, if more) below the
best one's dies."""


class Candidate:
    """A pose hypothesis tracked by its own filter until the later detections pick one: the
    log-likelihood of the detections since it was born (each predicted by its filter before
    the update; from ``score``, the track's at its birth beside a track), its age in
    detections, associated and refused counts."""

    __slots__ = ("filter", "log_likelihood", "age", "associated", "refused")

    def __init__(self, filter, score=0.0):
        self.filter = filter
        self.log_likelihood = score
        self.age = 0
        self.associated = 0
        self.refused = 0

    @property
    def dead(self):
        """Too many refusals, or a score that is no longer a number (a filter that failed)."""
        refused = self.refused >= 3 and self.refused > REFUSED_SHARE * (self.associated + self.refused)
        return refused or not math.isfinite(self.log_likelihood)


class HypothesisSearch:
    """The candidates of the start-up without ids, or a track's rivals, on a LandmarkMap
    with a LocalizerConfig and an associator.Associator. ``track_score``: the track's
    log-likelihood while its rivals run (None: no track, the start-up)."""

    def __init__(self, map, config, associator):
        self.map = map
        self.config = config
        self.associator = associator
        self.candidates = []
        self.track_score = None

    def predict(self, delta, sigma):
        """Every candidate's prediction over a part of the odometry (3 floats, 9 floats)."""
        for candidate in self.candidates:
            try:
                candidate.filter._predict_floats(delta, sigma)
            except ValueError:  # this candidate's filter cannot go on: verify drops it
                candidate.log_likelihood = math.nan

    def clear(self, beside_track=False):
        """No candidates; ``beside_track``: those to come are a track's rivals."""
        self.candidates = []
        self.track_score = 0.0 if beside_track else None

    def adopted(self, filter):
        """filter is the track now: if it was a candidate, the others run on as its rivals
        and its log-likelihood is the track's; else there are none yet."""
        chosen = [c for c in self.candidates if c.filter is filter]
        if not chosen:
            self.clear(beside_track=True)
            return
        self.track_score = chosen[0].log_likelihood
        self.candidates = [c for c in self.candidates if c is not chosen[0]]

    def score(self, filter, index, bearing):
        """The predictive log-likelihood of a detection (map index or None) by filter, before
        its update: with an id that landmark's N(ν; 0, S), without one the mixture of the
        landmarks in view; CLUTTER uniform over the field of view (associator.log_likelihood)."""
        return self.associator.log_likelihood(filter, bearing, CLUTTER, index)

    def add(self, filter):
        """A start with ids from the window: a rival of the track, level with it, or while
        searching a candidate level with the best one (0 if none)."""
        level = self.track_score
        if level is None:
            level = max((c.log_likelihood for c in self.candidates), default=0.0)
        self.candidates.append(Candidate(filter, level))

    def spawn(self, detections, new_filter):
        """New candidates from unidentified window.WindowDetections (at least min_inliers of
        them); new_filter(pose, covariance) builds a filter or None."""
        sigma, sensor = self.config.filter.bearing_sigma, self.config.sensor
        min_inliers = self.config.association.min_inliers
        if len(detections.times) < min_inliers:
            return
        instants = np.cumsum(np.diff(detections.times, prepend=-math.inf) > 0.0)
        # each detection's tolerance: 3 sigma of its bearing with the odometry's drift
        # since (heading, and position over a typical range of 3 m)
        drift, turn = detections.drift, detections.turn
        loose = 3.0 * np.sqrt(sigma**2 + turn + drift / 9.0)
        tight = 3.0 * np.sqrt(sigma**2 + drift / 9.0)
        found = hypotheses_without_ids(
            detections.offsets,
            detections.bearings,
            self.map.xy,
            sigma,
            sensor.range,
            sensor.field_of_view,
            min_inliers=min_inliers,
            limit=MAX_CANDIDATES,
            tolerance=(loose, tight),
            instants=instants,
            grid=self.map.grid(sensor.range[1]),
        )
        level = 0.0 if self.track_score is None else self.track_score
        for pose, covariance, assignment, _ in found:  # distinct poses, best first
            if not well_determined(covariance):
                continue
            variance = float(drift[assignment >= 0].max())
            filter = new_filter(pose, inflated(covariance, variance))
            if filter is not None:
                self.candidates.append(Candidate(filter, level))

    def verify(self, index, bearing, instant=None, entry=None, track=None):
        """A detection, for every candidate: its predictive log-likelihood, then associate,
        fuse, count; drop the dead and the duplicates. ``track``: (the track's filter, its
        ``score`` of this detection) beside a track. Returns the filter of the candidate to
        adopt (``confirm`` associations, ``lead`` nats ahead of the track and of every
        other with ``confirm`` associations; while searching a candidate left alone, or
        among untested ones, leads by any amount), or None."""
        if not self.candidates:
            return None
        associator = self.associator
        for candidate in self.candidates:
            candidate.age += 1
            try:
                candidate.log_likelihood += self.score(candidate.filter, index, bearing)
                outcome, _ = associator.associate(candidate.filter, index, bearing, instant, entry)
            except ValueError:  # SingularGeometryError too: a pose no filter can use
                candidate.log_likelihood = math.nan
                continue
            if outcome in ("accepted", "associated"):
                candidate.associated += 1
            elif outcome != "ambiguous":
                candidate.refused += 1
        wanted = self.config.association
        prune = max(PRUNE, wanted.lead)  # the runner-up is kept until the best leads by ``lead``
        alive = sorted((c for c in self.candidates if not c.dead), key=lambda c: -c.log_likelihood)
        poses, best, lifetime = [], -math.inf, math.inf
        if track is not None:
            self.track_score += track[1]
            poses, best = [track[0].pose_and_covariance()[0]], self.track_score
            lifetime = self.config.recovery.rival_lifetime
        best = max([best] + [c.log_likelihood for c in alive[:1]])
        kept = []
        for candidate in alive:  # two candidates that met are one: keep the likelier (the track)
            pose = candidate.filter.pose_and_covariance()[0]
            if candidate.log_likelihood < best - prune:
                break
            if candidate.age <= lifetime and not any(near(pose, other) for other in poses):
                kept.append(candidate)
                poses.append(pose)
        self.candidates = kept
        if not kept:
            return None
        first = kept[0]
        tested = [c.log_likelihood for c in kept[1:] if c.associated >= wanted.confirm]  # the untested run on
        others = tested + ([] if track is None else [self.track_score])
        lead = first.log_likelihood - max(others) if others else math.inf
        if first.associated >= wanted.confirm and lead >= wanted.lead:
            return first.filter
        return None
