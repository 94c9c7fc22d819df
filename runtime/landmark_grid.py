"""A spatial index over landmarks: a uniform grid, the landmarks sorted by cell, so that "the
landmarks within r of a point" costs with the cells the disc covers, not with the map.

Cells are numbered column by column (cell (cx, cy) is cx · rows + cy), so the cells of one
column that a disc covers hold one contiguous run of the sorted landmarks: a query is one
slice per column, then the exact test |L − c| ≤ r. Every query is exact (the same landmarks
as a scan of the whole map) and returns map indices in increasing order. NumPy only.
"""

import math

import numpy as np

MAX_CELLS = 1 << 16
"""At most this many cells: a map spread far wider than the cell size asked for gets larger
cells (the queries stay exact, only slower), so that the grid's memory stays bounded."""


class LandmarkGrid:
    """The grid over xy (n, 2) with cells ``cell`` m wide (larger when MAX_CELLS asks, at
    most the map's extent)."""

    def __init__(self, xy, cell):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not cell > 0.0:
            raise ValueError(f"LandmarkGrid: the cell size must be a positive number, got {cell!r}")
        self.xy = xy
        low = xy.min(axis=0) if len(xy) else np.zeros(2)
        extent = (xy.max(axis=0) - low) if len(xy) else np.zeros(2)
        cell = min(float(cell), float(extent.max()) + 1.0)  # an infinite range: one cell
        while np.prod(np.floor(extent / cell) + 1) > MAX_CELLS:
            cell *= 2.0
        self.cell, self.origin = cell, low
        self.columns, self.rows = (int(v) for v in np.floor(extent / cell).astype(np.int64) + 1)
        cells = self._cells(xy)
        key = cells[:, 0] * self.rows + cells[:, 1]
        self.order = np.argsort(key, kind="stable")
        self.starts = np.searchsorted(key[self.order], np.arange(self.columns * self.rows + 1))
        self._starts, self._origin = self.starts.tolist(), tuple(low.tolist())
        self._pairs = {}

    def _cells(self, points):
        """(…, 2) the cell of each point, clipped to the grid."""
        cells = np.floor((points - self.origin) / self.cell)
        upper = (self.columns - 1, self.rows - 1)
        return np.clip(np.nan_to_num(cells, nan=0.0), (0, 0), upper).astype(np.int64)

    def within(self, center, radius):
        """Map indices (sorted) of the landmarks within ``radius`` of center (2 floats)."""
        cx, cy = float(center[0]), float(center[1])
        (ox, oy), cell, last_x, last_y = self._origin, self.cell, self.columns - 1, self.rows - 1
        x0, x1 = (min(max(math.floor((v - ox) / cell), 0), last_x) for v in (cx - radius, cx + radius))
        y0, y1 = (min(max(math.floor((v - oy) / cell), 0), last_y) for v in (cy - radius, cy + radius))
        rows, starts, order = self.rows, self._starts, self.order
        if x0 == x1:
            found = order[starts[x0 * rows + y0] : starts[x0 * rows + y1 + 1]]
        else:
            found = np.concatenate(
                [order[starts[x * rows + y0] : starts[x * rows + y1 + 1]] for x in range(x0, x1 + 1)]
            )
        offset = self.xy[found] - (cx, cy)
        found = found[np.einsum("ij,ij->i", offset, offset) <= radius * radius]
        found.sort()
        return found

    def within_many(self, centers, radius):
        """(H, K) map indices of the landmarks within ``radius`` of each of centers (H, 2),
        each row sorted and padded with −1 (K the largest count, at least 1)."""
        centers = np.asarray(centers, dtype=float).reshape(-1, 2)
        count = len(centers)
        low, high = self._cells(centers - radius), self._cells(centers + radius)
        width = int((high[:, 0] - low[:, 0]).max(initial=0)) + 1
        columns = low[:, :1] + np.arange(width)  # (H, width): the columns each disc covers
        cells = np.minimum(columns, self.columns - 1) * self.rows
        first = self.starts[cells + low[:, 1:]]
        lengths = np.where(columns <= high[:, :1], self.starts[cells + high[:, 1:] + 1] - first, 0).ravel()
        owner = np.repeat(np.arange(count * width) // width, lengths)
        before = np.cumsum(lengths) - lengths
        found = self.order[np.repeat(first.ravel() - before, lengths) + np.arange(int(lengths.sum()))]
        offset = self.xy[found] - centers[owner]
        inside = offset[:, 0] * offset[:, 0] + offset[:, 1] * offset[:, 1] <= radius * radius
        found, owner = found[inside], owner[inside]
        order = np.lexsort((found, owner))
        found, owner = found[order], owner[order]
        counts = np.bincount(owner, minlength=count)
        table = np.full((count, max(int(counts.max(initial=0)), 1)), -1, dtype=np.intp)
        table[owner, np.arange(len(found)) - np.repeat(np.cumsum(counts) - counts, counts)] = found
        return table

    def cell_of(self, points):
        """(…,) the number of the cell of each point (…, 2), clipped to the grid (NaN: 0)."""
        cells = self._cells(np.asarray(points, dtype=float))
        return cells[..., 0] * self.rows + cells[..., 1]

    def near_cells(self, radius):
        """(cells, W): for each cell, the map indices (sorted, padded with −1) of the landmarks
        within ``radius`` of some point of it (within radius + half its diagonal of its
        centre): a superset, with the cell's slack, of those within ``radius`` of any point
        in it (kept for the last PAIR_RADII radii asked)."""
        key = ("cells", radius)
        cached = self._pairs.get(key)
        if cached is None:
            x, y = np.divmod(np.arange(self.columns * self.rows), self.rows)
            centres = self.origin + (np.column_stack([x, y]) + 0.5) * self.cell
            cached = self.within_many(centres, radius + self.cell / math.sqrt(2.0))
            self._remember(key, cached)
        return cached

    def coarse(self, cell):
        """A LandmarkGrid over the same landmarks with cells ``cell`` m wide (kept for the
        last PAIR_RADII asked)."""
        key = ("grid", cell)
        grid = self._pairs.get(key)
        if grid is None:
            grid = LandmarkGrid(self.xy, cell)
            self._remember(key, grid)
        return grid

    def _remember(self, key, value):
        if len(self._pairs) >= PAIR_RADII:
            del self._pairs[next(iter(self._pairs))]
        self._pairs[key] = value

    def pairs(self, radius):
        """(starts (n + 1,), neighbours): for each landmark i, neighbours[starts[i]:starts[i + 1]]
        are the other landmarks within ``radius`` of it, sorted (kept for the last PAIR_RADII
        radii asked)."""
        cached = self._pairs.get(radius)
        if cached is None:
            table = self.within_many(self.xy, radius)
            table[table == np.arange(len(self.xy))[:, None]] = -1
            kept = table >= 0
            cached = (np.concatenate([[0], np.cumsum(kept.sum(axis=1))]), table[kept])
            self._remember(radius, cached)
        return cached


PAIR_RADII = 4
"""Neighbour lists kept per grid (one per distance asked: the start-up asks for a few)."""
