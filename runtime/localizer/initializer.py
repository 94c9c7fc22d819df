"""The initializer: filters built at a start, and the start with ids from the window.

With ids (three distinct landmarks in the window): three bearings carried to the current
heading by the odometry and triangulated, then Gauss-Newton over all of the window's
identified detections, those outside the χ² gate dropped once
(association.pose_with_ids). Each detection is weighted by σ² plus the odometry's heading
variance since it (the bearing carried to now is that much less certain), and the
solution's covariance is that of the weighted fit under correlated errors
(``correlated_covariance``): one landmark's detections share its error (map, barcode,
mount), and the carried headings share the odometry's drift. The filter starts there with
that covariance plus the odometry's over the window (``inflated``), once its position is
known to START_SIGMA.
Without ids the window's unidentified detections seed the hypothesis search (search.py).
"""

import numpy as np

from ..association import bearings_and_jacobian, pose_with_ids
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


def correlated_covariance(jacobian, variances, landmarks, sigma, turn):
    """The covariance of the weighted least-squares pose from detections with Jacobian H
    (m, 3) and weights W = diag(1/variances) when their errors are correlated:
    A Hᵀ W Σ W H A, A = (Hᵀ W H)⁻¹ (the sandwich form of the estimator's covariance), with
    Σ_jk = σ² [j and k saw one landmark] + min(turn_j, turn_k). The first term takes one
    landmark's error as shared by all its detections in the window (the map, its barcode,
    the mount: it does not average out over them); the second is the heading drift of the
    odometry, a random walk back from now (turn_j the heading variance since detection j),
    which two detections share up to the later one. With each landmark seen once and no
    drift this is A, the fit's own covariance (errors independent), which on MRCLAM run 6
    let the start-up adopt poses 2-2.6 m off at a position σ of 0.1-0.4 m from three or
    four landmarks each seen many times while turning (issue 27). LinAlgError when HᵀWH
    is singular."""
    weighted = jacobian / variances[:, None]
    a = np.linalg.inv(jacobian.T @ weighted)
    shared = sigma**2 * (landmarks[:, None] == landmarks[None, :]) + np.minimum(turn[:, None], turn[None, :])
    middle = weighted.T @ shared @ weighted
    return a @ middle @ a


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

    def due(self, window):
        """At a detection without a track: the window's WindowDetections when a start is to
        be tried now (three identified detections, or every ATTEMPT_EVERY detections), else
        None."""
        self._since_attempt += 1
        if window.identified() < 3 and self._since_attempt < ATTEMPT_EVERY:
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
        or a position not well determined by ``correlated_covariance``. The covariance is
        ``inflated`` plus the [recovery] inflation: the solution takes the odometry's
        translation over the window as exact, and a start from a few bearings taken while
        moving can be metres off (issue 27: 2.2 m, 4σ), so a start is doubted as a suspect
        track is."""
        known = detections.indices >= 0
        indices, offsets, turn = detections.indices[known], detections.offsets[known], detections.turn[known]
        sigma = self.config.filter.bearing_sigma
        variances = sigma**2 + turn
        bearings = detections.bearings[known]
        found = pose_with_ids(offsets, self.map.xy[indices], bearings, np.sqrt(variances), gate=self._gate)
        if found is None:
            return None
        pose, _, inliers = found
        if inliers.sum() < max(4, self.config.association.min_inliers // 3) or len(set(indices[inliers].tolist())) < 3:
            return None
        _, jacobian, _ = bearings_and_jacobian(pose, offsets[inliers], self.map.xy[indices[inliers]])
        try:
            covariance = correlated_covariance(jacobian, variances[inliers], indices[inliers], sigma, turn[inliers])
        except np.linalg.LinAlgError:  # a geometry that fixes no pose
            return None
        if not np.isfinite(covariance).all() or not well_determined(covariance):
            return None
        return pose, inflated(covariance, float(detections.drift[known][inliers].max())) + self._doubt
