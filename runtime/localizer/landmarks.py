"""The map the localizer works on: landmark positions, the ids detections name them by, and
a spatial index over them (runtime.landmark_grid)."""

import numpy as np

from ..landmark_grid import LandmarkGrid


class LandmarkMap:
    """xy (n, 2) m; ids the map's integer ids (None: detections name landmarks by index);
    ``index`` {id: row of xy}."""

    __slots__ = ("xy", "ids", "index", "_grids")

    def __init__(self, xy, ids=None):
        self.xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        self.ids = None if ids is None else [int(i) for i in ids]
        self.index = {i: k for k, i in enumerate(self.ids or range(len(self.xy)))}
        self._grids = {}

    def filter_id(self, index):
        """The landmark at row ``index`` as the filters name it (its id, or the index)."""
        return index if self.ids is None else self.ids[index]

    def grid(self, cell):
        """The LandmarkGrid over the map with cells ``cell`` m wide (the sensor's range: a
        view then covers a few cells), built once per cell size."""
        grid = self._grids.get(cell)
        if grid is None:
            grid = self._grids[cell] = LandmarkGrid(self.xy, cell)
        return grid
