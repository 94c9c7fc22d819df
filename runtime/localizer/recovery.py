"""Recovery: suspicion is not loss (issue 27).

When the track monitor doubts the track (refusals in a row, the NIS window) the track is
kept. On an identified detection its covariance is inflated, P + diag(inflate²) (the filter
remade at the same pose; its calibration states go on, calibrator.py), so that its gate
opens again before anyone gives up on it; without an id nothing is inflated (wider gates
there make wrong associations). Then, and after every start, for ``watch`` detections a
rival is sought while there is none (the localizer: with ids a start from the window,
without them the hypothesis search): a start from a few bearings taken while moving can be
metres off, so a start is a candidate too. Without ids the hypothesis search runs beside
a track only once it has been doubted (and the start-up's runners-up beside the track it
adopted): on MRCLAM robot 1 a search beside a young track that was right (0.18 m off)
found a rival that led it by 15 nats, and 4.75 m instead of 0.74 m. The rivals run beside the track and are scored
against it (search.py); one replaces it only with a likelihood lead. That replacement is
the only loss declared.

Suspicions and losses are recorded where the track was before any inflation: at a loss
after an inflation, the track as it would be without it, a copy left uninflated and given
the same odometry and identified detections (with the inflated covariance a track a metre
off looks within 3σ).
"""

import numpy as np


class Recovery:
    """The [recovery] rules of one track: config a LocalizerConfig, new_filter(pose,
    covariance) a filter or None (initializer.Initializer.new_filter), fuse(filter, index,
    bearing) an update (associator.Associator.fuse)."""

    def __init__(self, config, new_filter, fuse):
        settings = config.recovery
        self.inflation = np.diag(np.square(settings.inflate))
        self.watch = settings.watch
        self._new_filter = new_filter
        self._fuse = fuse
        self._left = 0  # detections left in which a rival is sought
        self._uninflated = None  # the track without its inflation, while one may replace it
        self.doubted = False  # a suspicion since the track's start

    def started(self):
        """A new track (a start, or a rival that took over): rivals are sought for ``watch``
        detections."""
        self._left = self.watch
        self._uninflated = None
        self.doubted = False

    def seeking(self, rivals):
        """At a detection of the track: whether rivals are sought now (the watch not over).
        Once it is over and ``rivals`` none are running the uninflated copy goes."""
        if self._left > 0:
            self._left -= 1
            return True
        if not rivals:
            self._uninflated = None
        return False

    def suspect(self, filter, identified):
        """The monitor doubts the track's filter: (the filter to go on with, the pose and
        covariance to record). On an ``identified`` detection the filter remade with its
        covariance inflated (the same filter if it cannot be); rivals are sought again."""
        pose, covariance = self.before_inflation(filter)
        self._left = self.watch
        self.doubted = True
        if not identified or not self.inflation.any():
            return filter, (pose, covariance)
        now, now_covariance = filter.pose_and_covariance()
        inflated = self._new_filter(now, now_covariance + self.inflation)
        if inflated is None:
            return filter, (pose, covariance)
        if self._uninflated is None:
            self._uninflated = self._new_filter(now, now_covariance)
        return inflated, (pose, covariance)

    @property
    def idle(self):
        """No uninflated copy to move with the odometry (``predict`` does nothing)."""
        return self._uninflated is None

    def before_inflation(self, filter):
        """(pose, covariance) of the track's filter, or of its uninflated copy if it has one."""
        return (filter if self._uninflated is None else self._uninflated).pose_and_covariance()

    def predict(self, delta, sigma):
        """The uninflated copy's prediction over a part of the odometry (3 floats, 9 floats)."""
        if self._uninflated is not None:
            try:
                self._uninflated._predict_floats(delta, sigma)
            except ValueError:  # it cannot go on: the track's own state is recorded
                self._uninflated = None

    def follow(self, index, bearing):
        """An identified detection for the uninflated copy (its own gate decides)."""
        if self._uninflated is not None and index is not None:
            try:
                self._fuse(self._uninflated, index, bearing)
            except ValueError:
                self._uninflated = None
