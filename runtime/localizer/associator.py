"""The associator: which mapped landmark a detection saw, decided against a filter's pose.

With an id, the filter's update (its χ² gate may refuse it: ``gated``). Without one
(runtime.association.gate_candidates): the mapped landmarks in view (sensor range, field of
view) whose predicted bearing has the detection inside its χ² gate; exactly one is
``associated`` and fused, two or more are ``ambiguous`` and refused, none is ``rejected``
(a spurious reflection). The unidentified detections of one instant are decided together
(association.joint_associations), once per filter and instant. An association the filter's
gate refuses is ``rejected``. Only the landmarks that can be in view are looked at: those
the map's grid (LandmarkMap.grid) finds within association.view_radius of the filter's
position (the range, 3 σ of the position and the mount), the same decisions as over the
whole map at a cost that grows with what is in view.
"""

import numpy as np

from ..association import gate_candidates, joint_associations, predictive_log_likelihood, view_radius
from ..consistency import chi2_quantile


class Associator:
    """Association and fusion of detections for any filter with ``pose_and_covariance()``
    and ``update(landmark id, bearing)``; map a LandmarkMap, config a LocalizerConfig."""

    def __init__(self, map, config):
        self.map = map
        self.mount = config.sensor.mount
        self.variance = config.filter.bearing_sigma**2
        self.sensor_range = config.sensor.range
        self.field_of_view = config.sensor.field_of_view
        self._probability = config.filter.gate_probability
        self._gates = {}
        self._joint = (None, {})  # (instant, {id(filter): (filter, decisions)})

    def gate(self, dof):
        """The χ² gate with dof degrees of freedom at the configured probability."""
        gate = self._gates.get(dof)
        if gate is None:
            gate = self._gates[dof] = chi2_quantile(self._probability, dof)
        return gate

    def associate(self, filter, index, bearing, instant=None, entry=None):
        """Associate a detection (map index or None, bearing) against filter's pose and
        fuse it: (outcome, landmark index), outcome accepted or gated (with an id),
        associated, ambiguous or rejected (without one). ``instant``: the unidentified
        detections of its time stamp, ``entry`` this one among them (interval.IntervalSplitter)."""
        if index is not None:
            return ("accepted" if self.fuse(filter, index, bearing) else "gated"), index
        if instant is not None:
            outcome, index = self._joint_for(filter, instant)[id(entry)]
        else:
            near, (candidates, _) = self.against(gate_candidates, filter, bearing, self.gate(1))
            candidates = near[candidates]
            if len(candidates) == 0:
                outcome, index = "rejected", None
            elif len(candidates) > 1:
                outcome, index = "ambiguous", None
            else:
                outcome, index = "associated", int(candidates[0])
        if outcome == "associated" and not self.fuse(filter, index, bearing):
            outcome = "rejected"
        return outcome, index

    def fuse(self, filter, index, bearing):
        """filter's update with the landmark at map index ``index``: whether it was taken."""
        return filter.update(self.map.filter_id(index), bearing)

    def log_likelihood(self, filter, bearing, clutter, index=None):
        """log p(bearing) predicted by filter (association.predictive_log_likelihood): one of
        the landmarks in view, or with a map index that landmark alone, or clutter."""
        landmarks = None if index is None else self.map.xy[index : index + 1]
        return self.against(predictive_log_likelihood, filter, bearing, clutter, landmarks)[1]

    def near(self, pose, covariance):
        """Map indices (sorted) of the landmarks that can be in view from pose (the grid's
        within association.view_radius)."""
        radius = view_radius(pose, covariance, self.mount, self.sensor_range)
        if radius == float("inf"):
            return np.arange(len(self.map.xy))
        return self.map.grid(self.sensor_range[1]).within(pose[:2], radius)

    def against(self, function, filter, bearing, parameter, landmarks=None):
        """(map indices of the landmarks, function(pose, covariance, their xy, mount, bearing,
        variance, parameter, sensor range, field of view)) at filter's pose; landmarks (m, 2),
        None: those of the map that can be in view (``near``)."""
        pose, covariance = filter.pose_and_covariance()
        near = None
        if landmarks is None:
            near = self.near(pose, covariance)
            landmarks = self.map.xy[near]
        return near, function(
            pose,
            covariance,
            landmarks,
            self.mount,
            bearing,
            self.variance,
            parameter,
            self.sensor_range,
            self.field_of_view,
        )

    def _joint_for(self, filter, instant):
        """The joint association of an instant's unidentified detections against filter's
        pose, decided once (at the first of them): {id(entry): (outcome, landmark index)}."""
        if self._joint[0] is not instant:
            self._joint = (instant, {})
        cached = self._joint[1].get(id(filter))
        if cached is None or cached[0] is not filter:
            pose, covariance = filter.pose_and_covariance()
            near = self.near(pose, covariance)
            decided = joint_associations(
                pose,
                covariance,
                self.map.xy[near],
                self.mount,
                [p[2] for p in instant],
                self.variance,
                self.gate,
                self.sensor_range,
                self.field_of_view,
            )
            decided = [(outcome, None if index is None else int(near[index])) for outcome, index in decided]
            cached = self._joint[1][id(filter)] = (filter, {id(p): d for p, d in zip(instant, decided)})
        return cached[1]
