"""The initializer: filters built at a start, and the start with ids from the window.

With ids (three distinct landmarks in the window): three bearings carried to the current
heading by the odometry and triangulated, then Gauss-Newton over all of the window's
identified detections, those outside the χ² gate dropped once
(association.pose_with_ids). The filter starts there with the solution's covariance plus
the odometry's over the window (``inflated``), once its position is known to START_SIGMA.
Without ids the window's unidentified detections seed the hypothesis search (search.py).
"""

import numpy as np

from ..association import pose_with_ids
from ..filters import AngularStateEKF, PoseEKF, SingularGeometryError

FILTERS = {"angular": AngularStateEKF, "pose": PoseEKF}

START_SIGMA = 0.5
"""m: a start-up solution with a larger position standard deviation waits for more
detections."""

ATTEMPT_EVERY = 3
"""Without three identified detections a start is tried every this many detections (the
hypotheses of unidentified ones cost about 2730 hypotheses × the window for 15 landmarks)."""


def well_determined(covariance):
    """Whether a start-up solution's position is known well enough to start a filter: its
    standard deviation below START_SIGMA in x and y."""
    return bool(np.sqrt(max(covariance[0, 0], covariance[1, 1])) < START_SIGMA)


def inflated(covariance, variance):
    """A start's covariance: twice the solution's, plus the odometry's position variance
    over the window and a floor."""
    return 2.0 * covariance + np.diag([variance, variance, 0.0]) + np.diag([1e-4, 1e-4, 1e-4])


class Initializer:
    """Starts of filters on a LandmarkMap with a LocalizerConfig; ``gate`` the χ²₁ gate of
    the start with ids."""

    def __init__(self, map, config, gate):
        self.map = map
        self.config = config
        self._gate = gate
        self._doubt = np.diag(np.square(config.recovery.inflate))
        self._since_attempt = 0

    def new_filter(self, pose, covariance):
        """The configured filter at pose (3,) with covariance (3, 3), or None when its
        geometry cannot start there."""
        options = self.config.filter
        try:
            return FILTERS[options.type](
                self.map.xy,
                pose,
                covariance,
                options.bearing_sigma,
                mount=self.config.sensor.mount,
                gate_probability=options.gate_probability,
                landmark_ids=self.map.ids,
                backend=options.backend,
            )
        except SingularGeometryError:
            return None

    def due(self, window, whole=True):
        """At a detection without a track: the window's WindowDetections when a start is to
        be tried now (three identified detections, or every ATTEMPT_EVERY detections), else
        None. ``whole``: the detection is the last of its instant (one image, one sweep);
        a start due before then waits for the instant's others (they share its time, and
        without ids a scan's first detections alone seldom make a start)."""
        self._since_attempt += 1
        if not whole or (window.identified() < 3 and self._since_attempt < ATTEMPT_EVERY):
            return None
        self._since_attempt = 0
        return window.detections()

    @staticmethod
    def identifies(detections):
        """Whether the detections name at least three distinct landmarks."""
        known = detections.indices >= 0
        return bool(known.sum() >= 3) and len(set(detections.indices[known].tolist())) >= 3

    def with_ids(self, detections):
        """(pose, covariance) to start at from the identified detections, or None: no
        solution, fewer than max(4, min_inliers // 3) inliers of three distinct landmarks,
        or a position not well determined. The covariance is ``inflated`` plus the
        [recovery] inflation: the solution takes the odometry over the window as exact, and
        a start from a few bearings taken while moving can be metres off (issue 27: 2.2 m,
        4σ), so a start is doubted as a suspect track is."""
        known = detections.indices >= 0
        indices = detections.indices[known]
        found = pose_with_ids(
            detections.offsets[known],
            self.map.xy[indices],
            detections.bearings[known],
            self.config.filter.bearing_sigma,
            gate=self._gate,
        )
        if found is None:
            return None
        pose, covariance, inliers = found
        if inliers.sum() < max(4, self.config.association.min_inliers // 3) or len(set(indices[inliers].tolist())) < 3:
            return None
        if not well_determined(covariance):
            return None
        return pose, inflated(covariance, float(detections.drift[known][inliers].max())) + self._doubt
