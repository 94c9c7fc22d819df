"""The hypothesis search: the start-up without ids.

Hypotheses of which mapped landmarks three of the window's unidentified detections saw,
scored against the window (association.hypotheses_without_ids), become candidates, each
tracked by its own filter on the following odometry and detections (the same association
as tracking, joint per instant) and scored by the predictive log-likelihood of every
detection. A candidate dies when more than REFUSED_SHARE of its decided detections are
refused (from three on), when its filter fails, or when it falls PRUNE nats (or ``lead``,
if more) behind the best; two that meet are one. The best is adopted once it has
``confirm`` associations and leads every other by ``lead`` nats (docs/localize.md).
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
    the update), associated and refused counts."""

    __slots__ = ("filter", "log_likelihood", "associated", "refused")

    def __init__(self, filter):
        self.filter = filter
        self.log_likelihood = 0.0
        self.associated = 0
        self.refused = 0

    @property
    def dead(self):
        """Too many refusals, or a score that is no longer a number (a filter that failed)."""
        refused = self.refused >= 3 and self.refused > REFUSED_SHARE * (self.associated + self.refused)
        return refused or not math.isfinite(self.log_likelihood)


class HypothesisSearch:
    """The candidates of the start-up without ids, on a LandmarkMap with a LocalizerConfig
    and an associator.Associator."""

    def __init__(self, map, config, associator):
        self.map = map
        self.config = config
        self.associator = associator
        self.candidates = []

    def predict(self, delta, sigma):
        """Every candidate's prediction over a part of the odometry (3 floats, 9 floats)."""
        for candidate in self.candidates:
            try:
                candidate.filter._predict_floats(delta, sigma)
            except ValueError:  # this candidate's filter cannot go on: verify drops it
                candidate.log_likelihood = math.nan

    def clear(self):
        self.candidates = []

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
        )
        for pose, covariance, assignment, _ in found:  # distinct poses, best first
            if not well_determined(covariance):
                continue
            variance = float(drift[assignment >= 0].max())
            filter = new_filter(pose, inflated(covariance, variance))
            if filter is not None:
                self.candidates.append(Candidate(filter))

    def verify(self, index, bearing, instant=None, entry=None):
        """A detection while searching, for every candidate: its predictive log-likelihood,
        then associate, fuse, count; drop the dead and the duplicates. Returns the filter
        of the candidate to adopt (``confirm`` associations, ``lead`` nats ahead of every
        other, a candidate left alone leading by any amount), or None."""
        if not self.candidates:
            return None
        associator = self.associator
        for candidate in self.candidates:
            try:
                candidate.log_likelihood += associator.log_likelihood(candidate.filter, bearing, CLUTTER)
                outcome, _ = associator.associate(candidate.filter, index, bearing, instant, entry)
            except ValueError:  # SingularGeometryError too: a pose no filter can use
                candidate.log_likelihood = math.nan
                continue
            if outcome in ("accepted", "associated"):
                candidate.associated += 1
            elif outcome != "ambiguous":
                candidate.refused += 1
        alive = sorted((c for c in self.candidates if not c.dead), key=lambda c: -c.log_likelihood)
        kept, poses = [], []
        wanted = self.config.association
        prune = max(PRUNE, wanted.lead)  # the runner-up is kept until the best leads by ``lead``
        for candidate in alive:  # two candidates that met are one: keep the likelier
            pose = candidate.filter.pose_and_covariance()[0]
            if candidate.log_likelihood < alive[0].log_likelihood - prune:
                break
            if not any(near(pose, other) for other in poses):
                kept.append(candidate)
                poses.append(pose)
        self.candidates = kept
        if not kept:
            return None
        best = kept[0]
        lead = best.log_likelihood - kept[1].log_likelihood if len(kept) > 1 else math.inf
        if best.associated >= wanted.confirm and lead >= wanted.lead:
            return best.filter
        return None
