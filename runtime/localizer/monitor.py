"""The track monitor: when the track is lost.

Lost: ``lost_after`` detections in a row refused (gated or rejected; ambiguous ones count
neither way), or a mean NIS over the last ``nis_window`` accepted detections above its
99.9 % χ² bound (chi2_quantile(0.999, nis_window) / nis_window). The verdict names what the
start-up should keep: the detections since the refusals began (refused in a row), or since
a second before the verdict (NIS): the odometry before may be what went wrong.
"""

from ..consistency import chi2_quantile


class TrackMonitor:
    """The loss tests over the decided detections of one track."""

    def __init__(self, lost_after, nis_window):
        self.lost_after = int(lost_after)
        self.nis_window = int(nis_window)
        self.nis_bound = chi2_quantile(0.999, self.nis_window) / self.nis_window
        self._nis = []
        self._refused_run = 0
        self._refused_since = None

    def reset(self):
        """A new track: nothing refused, no NIS."""
        self._nis = []
        self._refused_run = 0

    def observe(self, t, accepted, nis=None):
        """A detection at t the track accepted (with its NIS) or refused. Returns None while
        the track holds; once it is lost, the time from which the start-up keeps its
        detections (and the monitor starts over)."""
        if accepted:
            self._nis.append(nis)
            if len(self._nis) > self.nis_window:
                self._nis.pop(0)
            self._refused_run = 0
        else:
            if self._refused_run == 0:
                self._refused_since = t
            self._refused_run += 1
        if self._refused_run >= self.lost_after:
            since = self._refused_since
        elif len(self._nis) == self.nis_window and sum(self._nis) / self.nis_window > self.nis_bound:
            since = t - 1.0
        else:
            return None
        self.reset()
        return since
