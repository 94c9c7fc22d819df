"""Plane geometry of a site: polygons, the floor grid, candidate mounts, lines of sight.

Polygons are (n, 2) float arrays of vertices, closed implicitly, made counter-clockwise
(``counter_clockwise``). The floor is the inside of the outline less the inside of every
obstacle. A line of sight from a reflector c to a sensor position s is blocked when the
segment c–s crosses an edge of an obstacle or of the outline (walls hide what lies behind
a corner of a hall that is not convex).

Occlusion, per reflector (``occluded``): a segment from a point c outside a solid enters it
through an edge whose outer side c is on (a front-facing edge), so only those are tested.
For a front-facing edge a→b the segment c–s crosses it when s is strictly on the solid's
side of the line ab and inside the wedge from c through a and b: three signs of linear
functions of s per edge. c must be strictly outside every solid: candidate mounts are
moved MOUNT_CLEARANCE off their edge for this test (``clearance_points``).
"""

import numpy as np

MOUNT_CLEARANCE = 1e-3
"""m: a reflector on a wall or rack face is taken this far in front of it for the line of
sight test, so that the face it is on is a front-facing edge (it then hides the far side)."""


def signed_area(polygon):
    """Shoelace area (m²), positive for counter-clockwise vertices."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def counter_clockwise(polygon):
    """The polygon as a float array with its vertices counter-clockwise."""
    polygon = np.asarray(polygon, dtype=float)
    return polygon if signed_area(polygon) > 0 else polygon[::-1].copy()


def edges(polygon):
    """(starts, ends) of the polygon's edges, (n, 2) each."""
    return polygon, np.roll(polygon, -1, axis=0)


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def segments_cross(p, q, a, b):
    """True where segment p–q properly crosses segment a–b (touching excluded); broadcasts."""
    p, q, a, b = (np.asarray(v, dtype=float) for v in (p, q, a, b))
    d1 = _cross(*(b - a).T, *(p - a).T)
    d2 = _cross(*(b - a).T, *(q - a).T)
    d3 = _cross(*(q - p).T, *(a - p).T)
    d4 = _cross(*(q - p).T, *(b - p).T)
    return (d1 * d2 < 0) & (d3 * d4 < 0)


def first_self_crossing(polygon):
    """(i, j) of the first two non-adjacent edges of the polygon that cross or touch, else None."""
    starts, ends = edges(np.asarray(polygon, dtype=float))
    n = len(starts)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing vertex
            a, b, c, d = starts[i], ends[i], starts[j], ends[j]
            d1 = _cross(*(b - a), *(c - a))
            d2 = _cross(*(b - a), *(d - a))
            d3 = _cross(*(d - c), *(a - c))
            d4 = _cross(*(d - c), *(b - c))
            if d1 * d2 <= 0 and d3 * d4 <= 0 and not (d1 == d2 == 0 and _disjoint_on_line(a, b, c, d)):
                return i, j
    return None


def _disjoint_on_line(a, b, c, d):
    """Collinear segments a–b and c–d that do not overlap."""
    axis = 0 if abs(b[0] - a[0]) >= abs(b[1] - a[1]) else 1
    lo1, hi1 = sorted((a[axis], b[axis]))
    lo2, hi2 = sorted((c[axis], d[axis]))
    return hi1 < lo2 or hi2 < lo1


def inside(points, polygon):
    """True where points (..., 2) are strictly inside the polygon (even-odd rule; a point on
    an edge may fall either way)."""
    points = np.asarray(points, dtype=float)
    x, y = points[..., 0], points[..., 1]
    result = np.zeros(points.shape[:-1], dtype=bool)
    starts, ends = edges(polygon)
    for (ax, ay), (bx, by) in zip(starts, ends):
        if ay == by:
            continue
        straddle = (ay > y) != (by > y)
        crossing = ax + (y - ay) * (bx - ax) / (by - ay)
        result ^= straddle & (x < crossing)
    return result


def free(points, outline, obstacles):
    """True where points are on the floor: inside the outline, outside every obstacle."""
    result = inside(points, outline)
    for obstacle in obstacles:
        result &= ~inside(points, obstacle)
    return result


def floor_grid(outline, obstacles, grid):
    """(points (m, 2), shape (rows, columns), flat index of each point in that grid): the
    centres of the grid × grid cells of the outline's bounding box that are on the floor."""
    low, high = outline.min(axis=0), outline.max(axis=0)
    columns = max(1, int(np.floor((high[0] - low[0]) / grid + 1e-9)))
    rows = max(1, int(np.floor((high[1] - low[1]) / grid + 1e-9)))
    x = low[0] + grid * (np.arange(columns) + 0.5)
    y = low[1] + grid * (np.arange(rows) + 0.5)
    xx, yy = np.meshgrid(x, y)
    points = np.stack([xx.ravel(), yy.ravel()], axis=-1)
    keep = free(points, outline, obstacles)
    return points[keep], (rows, columns), np.flatnonzero(keep)


def boundary_points(polygon, spacing):
    """Points along a polygon's edges at most ``spacing`` apart, every vertex among them:
    (points (k, 2), edge index (k,), is a vertex (k,))."""
    starts, ends = edges(polygon)
    points, edge, vertex = [], [], []
    for i, (a, b) in enumerate(zip(starts, ends)):
        length = float(np.hypot(*(b - a)))
        count = max(1, int(np.ceil(length / spacing - 1e-9)))
        t = np.arange(count) / count
        points.append(a + t[:, None] * (b - a))
        edge.append(np.full(count, i))
        vertex.append(t == 0)
    return np.concatenate(points), np.concatenate(edge), np.concatenate(vertex)


def _outward_normals(polygon):
    """Unit normals (n, 2) of the edges of a counter-clockwise polygon, pointing out of it."""
    starts, ends = edges(polygon)
    direction = ends - starts
    normal = np.stack([direction[:, 1], -direction[:, 0]], axis=-1)
    return normal / np.linalg.norm(normal, axis=-1, keepdims=True)


def clearance_points(points, edge, vertex, polygon, into_polygon):
    """Points moved MOUNT_CLEARANCE off the polygon's boundary: out of it (an obstacle), or
    into it (the outline, whose inside is the floor). At a vertex along the mean of the two
    edges' normals."""
    normals = _outward_normals(polygon)
    direction = normals[edge]
    previous = normals[(edge - 1) % len(polygon)]
    direction = np.where(vertex[:, None], direction + previous, direction)
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    return points + (-1.0 if into_polygon else 1.0) * MOUNT_CLEARANCE * direction


def occluders(outline, obstacles):
    """Edges that block sight, (starts (e, 2), ends (e, 2)), each with the free side on its
    left: the obstacles' edges reversed (counter-clockwise, their inside is on the left)
    and the outline's as they are (counter-clockwise, the floor is on the left)."""
    starts, ends = [], []
    for obstacle in obstacles:
        a, b = edges(obstacle)
        starts.append(b)
        ends.append(a)
    a, b = edges(outline)
    starts.append(a)
    ends.append(b)
    return np.concatenate(starts), np.concatenate(ends)


def front_facing(point, starts, ends, reach):
    """(starts, ends) of the occluder edges that ``point`` is strictly on the free side of
    and that come within ``reach`` of it: the only ones a segment from it can enter by."""
    direction = ends - starts
    side = _cross(direction[:, 0], direction[:, 1], point[0] - starts[:, 0], point[1] - starts[:, 1])
    length2 = np.einsum("ij,ij->i", direction, direction)
    t = np.clip(np.einsum("ij,ij->i", point - starts, direction) / length2, 0.0, 1.0)
    nearest = starts + t[:, None] * direction
    near = np.hypot(*(nearest - point).T) <= reach
    keep = (side > 0) & near
    return starts[keep], ends[keep]


def occluded(point, targets, starts, ends):
    """True where the segment from ``point`` to each of targets (m, 2) crosses one of the
    front-facing edges (starts, ends) (``front_facing``): the target strictly on the solid
    side of the edge's line and strictly inside the wedge from ``point`` through its ends."""
    blocked = np.zeros(len(targets), dtype=bool)
    if not len(starts):
        return blocked
    px, py = point
    tx, ty = targets[:, 0] - px, targets[:, 1] - py
    for (ax, ay), (bx, by) in zip(starts, ends):
        ex, ey = bx - ax, by - ay
        # cross(b − a, t − a) < 0, cross(a − c, t − c) > 0, cross(b − c, t − c) < 0
        solid = ex * (ty - (ay - py)) - ey * (tx - (ax - px)) < 0
        wedge = ((ax - px) * ty - (ay - py) * tx > 0) & ((bx - px) * ty - (by - py) * tx < 0)
        blocked |= solid & wedge
    return blocked
