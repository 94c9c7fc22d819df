"""The map the localizer works on: landmark positions and the ids detections name them by."""

import numpy as np


class LandmarkMap:
    """xy (n, 2) m; ids the map's integer ids (None: detections name landmarks by index);
    ``index`` {id: row of xy}."""

    __slots__ = ("xy", "ids", "index")

    def __init__(self, xy, ids=None):
        self.xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        self.ids = None if ids is None else [int(i) for i in ids]
        self.index = {i: k for k, i in enumerate(self.ids or range(len(self.xy)))}

    def filter_id(self, index):
        """The landmark at row ``index`` as the filters name it (its id, or the index)."""
        return index if self.ids is None else self.ids[index]
