"""The planner's model: poses on the floor, which reflectors each sees, the information
they give and the predicted position σ.

A pose is a floor point with a heading (``floor_poses``: every heading of a sampled set, the
worst of them counts) or a sample of a path with the path's heading (``path_poses``). Its
sensor is at s = p ⊕ m (runtime.mount.sensor_pose); a pose whose sensor would be inside an
obstacle or beyond the walls is not one the robot can take and is left out.

Reflector c is seen from a pose (``sightings``) when rmin <= |c − s| <= rmax, its bearing in
the sensor frame θ is within ±field_of_view/2, and the segment s–c crosses no obstacle or
wall (plan.geometry.occluded). Each sighting gives the bearing's Jacobian row
h = ∂θ/∂(x, y, ψ) of the robot pose, from the generated kernel ``mounted_bearing``; the
information of the visible set is N = Σ h hᵀ (unit weights; additive per reflector), the
ML pose covariance σb² N⁻¹ (runtime.pose_covariance with the mount: (HᵀWH)⁻¹), and

    σ = σb / sqrt(λmin(S)),   S = N_pp − n_pψ n_pψᵀ / n_ψψ (the Schur complement),

the square root of the largest eigenvalue of the covariance's position block.

σ is infinite with fewer than three reflectors in view, where S is not positive definite,
and in the singular band, which is the runtime's own rule (runtime.triangulation) for
the bearings it would be given at that pose, in the sensor frame (N_s = Jᵀ N J,
J = ∂p/∂s from runtime.mount.robot_pose):

* more than three in view: the relative squared position GDOP of the sensor pose,
  trace(S_s⁻¹)·ε >= ℓ², ℓ² the largest squared distance between two of the reflectors in
  view, ε = runtime.triangulation.DEFAULT_EPSILON;
* exactly three: runtime.triangulation.reliability (Pierlot's 1/|D|) · ℓ² · ε >= 1, the
  closed form's rule.

``band_exact=False`` (the search) takes for ℓ² an upper bound of every layout's (the
largest squared distance between two candidates, at most (2·rmax)²) and the GDOP rule for
three as well, so that the information stays additive; the evaluation of a layout
(``evaluate``) applies the exact rule.
"""

import dataclasses
import hashlib
import uuid

import numpy as np

from ..generated.py import registry
from ..runtime.mount import robot_pose, sensor_pose
from ..runtime.triangulation import DEFAULT_EPSILON, layout_scale, reliability, wrap_angle
from . import geometry

_mounted_bearing = registry.kernel("mounted_bearing")
_position_sigma = registry.kernel("position_sigma")
_ORIGIN = np.zeros(2)
"""J's entries for a laser at the robot's centre (J = I)."""

ENTRIES = ("n00", "n01", "n02", "n11", "n12", "n22")
"""The information N's six distinct entries, in this order along a first axis of 6."""


@dataclasses.dataclass(frozen=True)
class Model:
    """A site prepared for the planner: counter-clockwise polygons, the edges that block
    sight, the candidate mounts (the fixed reflectors first) and the sensor."""

    outline: np.ndarray
    obstacles: tuple
    occluder_starts: np.ndarray
    occluder_ends: np.ndarray
    candidates: np.ndarray  # (C, 2) m
    clearance: np.ndarray  # (C, 2) the candidates MOUNT_CLEARANCE off their edge, for sight
    fixed: int  # the first ``fixed`` candidates are the reflectors already mounted
    mount: np.ndarray  # (3,)
    range_min: float
    range_max: float
    half_fov: float | None  # None: all round
    bearing_sigma: float
    scale_bound: float  # m², ℓ² of every layout is at most this

    @property
    def count(self):
        return len(self.candidates)


def build_model(site):
    """The Model of a Site (plan.site): candidates every [candidates] spacing along the
    outline and every obstacle edge (vertices included), those off the floor (inside
    another obstacle, beyond the walls) or on a fixed reflector dropped."""
    outline = geometry.counter_clockwise(site.floor.outline)
    obstacles = tuple(geometry.counter_clockwise(o) for o in site.floor.obstacles)
    spacing = site.candidates.spacing
    points, clear = [], []
    for polygon, into in [(outline, True)] + [(o, False) for o in obstacles]:
        p, edge, vertex = geometry.boundary_points(polygon, spacing)
        c = geometry.clearance_points(p, edge, vertex, polygon, into)
        keep = geometry.free(c, outline, obstacles)
        points.append(p[keep])
        clear.append(c[keep])
    points, clear = np.concatenate(points), np.concatenate(clear)
    fixed = np.array(site.candidates.fixed, dtype=float).reshape(-1, 2)
    fixed_clear = np.array([_clear_of_boundary(f, outline, obstacles) for f in fixed]).reshape(-1, 2)
    if len(fixed):
        gaps = np.hypot(*(points[:, None, :] - fixed[None, :, :]).transpose(2, 0, 1)).min(axis=1)
        keep = gaps > 0.5 * spacing
        points, clear = points[keep], clear[keep]
    # one candidate per position: polygons that share a vertex or an edge give it twice
    _, first = np.unique(np.round(points / (1e-6 * spacing)), axis=0, return_index=True)
    first = np.sort(first)
    points, clear = points[first], clear[first]
    candidates = np.concatenate([fixed, points])
    starts, ends = geometry.occluders(outline, obstacles)
    gaps2 = _largest_gap2(candidates)
    sensor = site.sensor
    return Model(
        outline,
        obstacles,
        starts,
        ends,
        candidates,
        np.concatenate([fixed_clear, clear]),
        len(fixed),
        np.array(sensor.mount, dtype=float),
        float(sensor.range[0]),
        float(sensor.range[1]),
        None if sensor.all_round else 0.5 * sensor.field_of_view,
        float(sensor.bearing_sigma),
        float(min(gaps2, (2.0 * sensor.range[1]) ** 2)),
    )


def _largest_gap2(points):
    """The largest squared distance between two of the points (m²)."""
    if len(points) < 2:
        return 0.0
    hull = points[np.unique(np.concatenate([np.argmin(points, 0), np.argmax(points, 0)]))]
    far = max(float(np.max(np.sum((points - h) ** 2, axis=1))) for h in hull)
    return max(far, float(layout_scale(points[:: max(1, len(points) // 512)])))


def _clear_of_boundary(point, outline, obstacles):
    """A fixed reflector for the sight test: as it is on the floor, else moved
    MOUNT_CLEARANCE onto the floor's side of the nearest edge."""
    if geometry.free(point[None], outline, obstacles)[0]:
        return point
    best, moved = np.inf, point
    for polygon, into in [(outline, True)] + [(o, False) for o in obstacles]:
        a, b = geometry.edges(polygon)
        d = b - a
        t = np.clip(np.einsum("ij,ij->i", point - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
        gap = np.hypot(*(a + t[:, None] * d - point).T)
        i = int(np.argmin(gap))
        if gap[i] < best:
            edge, vertex = np.array([i]), np.array([t[i] == 0.0])
            best, moved = gap[i], geometry.clearance_points(point[None], edge, vertex, polygon, into)[0]
    return moved


@dataclasses.dataclass(frozen=True)
class Poses:
    """Robot poses where accuracy counts, grouped by the floor point (or path sample) they
    belong to: a point's σ is the worst of its poses'."""

    robot: np.ndarray  # (P, 3)
    sensor: np.ndarray  # (P, 3)
    to_robot: np.ndarray  # (2, P): entries (0, 2), (1, 2) of ∂p/∂s, the rest is the identity
    point: np.ndarray  # (P,) index into points
    points: np.ndarray  # (F, 2) m
    token: str = dataclasses.field(default_factory=lambda: uuid.uuid4().hex)  # names it in caches

    def __len__(self):
        return len(self.robot)

    @property
    def jacobian(self):
        """to_robot, or None when it is the identity everywhere (the laser at the centre)."""
        return self.to_robot if np.any(self.to_robot) else None

    def subset(self, index):
        """The poses at ``index`` (sorted), their points renumbered."""
        index = np.asarray(index)
        used, point = np.unique(self.point[index], return_inverse=True)
        return Poses(self.robot[index], self.sensor[index], self.to_robot[:, index], point, self.points[used])


def headings(count):
    """``count`` headings evenly round the circle, the first 0 (rad)."""
    return wrap_angle(2 * np.pi * np.arange(count) / count)


def _poses(model, robot, point, points):
    """Poses of robot rows whose sensor is on the floor."""
    mount = np.broadcast_to(model.mount, robot.shape)
    sensor = sensor_pose(robot, mount)[0]
    keep = geometry.free(sensor[:, :2], model.outline, model.obstacles)
    robot, sensor, point = robot[keep], sensor[keep], point[keep]
    jacobian = robot_pose(sensor, mount[: len(sensor)])[1]
    used, point = np.unique(point, return_inverse=True)
    return Poses(robot, sensor, np.ascontiguousarray(jacobian[:, :2, 2].T), point, points[used])


def floor_poses(model, points, count):
    """Every floor point (F, 2) at ``count`` headings (``headings``)."""
    psi = headings(count)
    robot = np.concatenate(
        [np.repeat(points, count, axis=0), np.tile(psi, len(points))[:, None]], axis=-1
    )  # point-major: the poses of a point are consecutive
    return _poses(model, robot, np.repeat(np.arange(len(points)), count), points)


def path_samples(paths, spacing):
    """Samples every ``spacing`` along the polylines, at the middle of equal steps of each
    segment, with the segment's heading: (points (k, 2), headings (k,))."""
    points, psi = [], []
    for path in paths:
        path = np.asarray(path, dtype=float)
        for a, b in zip(path[:-1], path[1:]):
            count = max(1, int(np.ceil(np.hypot(*(b - a)) / spacing - 1e-9)))
            t = (np.arange(count) + 0.5) / count
            points.append(a + t[:, None] * (b - a))
            psi.append(np.full(count, np.arctan2(b[1] - a[1], b[0] - a[0])))
    return np.concatenate(points), np.concatenate(psi)


def path_poses(model, paths, spacing):
    """The samples of the paths (``path_samples``), one pose each, at the path's heading."""
    points, psi = path_samples(paths, spacing)
    robot = np.concatenate([points, psi[:, None]], axis=-1)
    return _poses(model, robot, np.arange(len(points)), points)


def sightings(model, poses, c):
    """(pose indices (k,), Jacobian rows h (k, 3), sensor-frame bearings (k,)) of the poses
    that see candidate c."""
    target = model.candidates[c]
    offset = target - poses.sensor[:, :2]
    distance2 = np.einsum("ij,ij->i", offset, offset)
    index = np.flatnonzero((distance2 >= model.range_min**2) & (distance2 <= model.range_max**2))
    if not index.size:
        return index, np.zeros((0, 3)), np.zeros(0)
    bearing, jacobian = _mounted_bearing(poses.robot[index], target, model.mount)
    keep = np.ones(index.size, dtype=bool) if model.half_fov is None else np.abs(bearing) <= model.half_fov
    clear = model.clearance[c]
    starts, ends = geometry.front_facing(clear, model.occluder_starts, model.occluder_ends, model.range_max)
    keep[keep] &= ~geometry.occluded(clear, poses.sensor[index[keep], :2], starts, ends)
    return index[keep], jacobian[keep, 0, :], bearing[keep]


def products(rows):
    """h hᵀ of rows (k, 3) as the six entries (6, k) (ENTRIES)."""
    h0, h1, h2 = rows[:, 0], rows[:, 1], rows[:, 2]
    return np.stack([h0 * h0, h0 * h1, h0 * h2, h1 * h1, h1 * h2, h2 * h2])


def sigma(information, count, to_robot, scale, bearing_sigma, epsilon=DEFAULT_EPSILON):
    """σ (m) per pose from N (6, ...) (ENTRIES along the first axis), the number of
    reflectors in view and ℓ² (scalar or per pose); inf with fewer than three, S not
    positive definite, or trace(S_s⁻¹)·ε >= ℓ². ``to_robot`` (2, ...): the entries (0, 2),
    (1, 2) of J = ∂p/∂s, or None for a laser at the robot's centre (J = I). The algebra is
    the generated kernel position_sigma (derive/position_sigma.py)."""
    _, result, _, gdop2, smallest = _position(information, to_robot, bearing_sigma)
    bad = (count < 3) | ~(smallest > 0) | ~(gdop2 > 0) | ~(gdop2 * epsilon < scale)
    result[bad] = np.inf
    return result


def _position(information, to_robot, bearing_sigma):
    """(S (..., 3), σ, radius, tr(S_s⁻¹), λmin(S)) of position_sigma on N (6, ...), NaN or inf
    where N is singular."""
    information = np.moveaxis(np.asarray(information, dtype=float), 0, -1)
    to_robot = _ORIGIN if to_robot is None else np.moveaxis(np.asarray(to_robot, dtype=float), 0, -1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        schur, result, radius, gdop2 = _position_sigma(information, to_robot, np.array([bearing_sigma]))
        smallest = (bearing_sigma / result) ** 2
    return schur, result, radius, gdop2, smallest


SIGHTINGS_CACHED = 96
"""(model, poses, candidate) sightings kept per process by evaluate: the refinement rounds
evaluate layouts that differ by a few swaps on the same fine chunks (~7 MB an entry on
the warehouse's chunks)."""

_SIGHTINGS = {}


def _fingerprint(model):
    """A digest of everything in a Model that decides a sighting."""
    digest = hashlib.sha1()
    for array in (model.candidates, model.clearance, model.occluder_starts, model.occluder_ends, model.mount):
        digest.update(np.ascontiguousarray(array, dtype=float).tobytes())
    digest.update(repr((model.range_min, model.range_max, model.half_fov)).encode())
    return digest.hexdigest()


def _cached_sightings(model, poses, c, fingerprint=None):
    """(pose indices, h hᵀ (6, k), bearings) of sightings(), from the last SIGHTINGS_CACHED."""
    key = (poses.token, fingerprint or _fingerprint(model), int(c))
    if key in _SIGHTINGS:
        _SIGHTINGS[key] = _SIGHTINGS.pop(key)
    else:
        while len(_SIGHTINGS) >= SIGHTINGS_CACHED:
            _SIGHTINGS.pop(next(iter(_SIGHTINGS)))
        index, rows, bearing = sightings(model, poses, c)
        _SIGHTINGS[key] = (index, products(rows), bearing)
    return _SIGHTINGS[key]


@dataclasses.dataclass
class Evaluation:
    """A layout on a set of poses: σ (P,) (inf where it cannot localize), the number of
    reflectors in view (P,), per member the poses it is seen from (M,); with the covariance,
    the RMS position error sqrt(σb² tr S⁻¹) (P,) and the unit major axis (P, 2)."""

    sigma: np.ndarray
    count: np.ndarray
    seen_from: np.ndarray
    radius: np.ndarray | None = None
    axis: np.ndarray | None = None


def poses_at(model, robot):
    """Poses (each its own point) at robot poses (n, 3), whether or not the sensor is on the floor."""
    robot = np.asarray(robot, dtype=float).reshape(-1, 3)
    mount = np.broadcast_to(model.mount, robot.shape)
    sensor = sensor_pose(robot, mount)[0]
    jacobian = robot_pose(sensor, mount)[1]
    return Poses(robot, sensor, np.ascontiguousarray(jacobian[:, :2, 2].T), np.arange(len(robot)), robot[:, :2].copy())


def _major(information, bearing_sigma):
    """(sqrt(σb² tr S⁻¹), the unit eigenvector of S's smallest eigenvalue (n, 2))."""
    schur, _, radius, _, smallest = _position(information, None, bearing_sigma)
    s00, s01, s11 = np.moveaxis(schur, -1, 0)
    first = np.stack([s01, smallest - s00], axis=-1)
    second = np.stack([smallest - s11, s01], axis=-1)
    with np.errstate(invalid="ignore"):
        axis = np.where((np.abs(s00 - smallest) < np.abs(s11 - smallest))[:, None], second, first)
        length = np.hypot(axis[:, 0], axis[:, 1])
        axis = np.where(length[:, None] > 0, axis / length[:, None], np.array([1.0, 0.0]))
    return radius, axis


def evaluate(model, poses, members, epsilon=DEFAULT_EPSILON, covariance=False):
    """The exact σ of the layout ``members`` (candidate indices) at every pose: the
    information of the reflectors in view and the runtime's singular rule with their own ℓ²
    (three in view: reliability·ℓ²·ε >= 1)."""
    members = np.asarray(members, dtype=int)
    fingerprint = _fingerprint(model)
    total = np.zeros((6, len(poses)))
    count = np.zeros(len(poses), dtype=np.int64)
    seen = np.zeros((len(poses), len(members)), dtype=bool)
    bearings = np.full((len(poses), len(members)), np.nan)
    for k, c in enumerate(members):
        index, info, bearing = _cached_sightings(model, poses, c, fingerprint)
        total[:, index] += info
        count[index] += 1
        seen[index, k] = True
        bearings[index, k] = bearing
    scale = _visible_scale(model.candidates[members], seen, count)
    result = sigma(total, count, poses.jacobian, scale, model.bearing_sigma, epsilon)
    three = np.flatnonzero((count == 3) & np.isfinite(result))
    if three.size:
        order = np.argsort(~seen[three], axis=1, kind="stable")[:, :3]
        theta = np.take_along_axis(bearings[three], order, axis=1)
        landmarks = model.candidates[members][order]  # (k, 3, 2)
        value = reliability(theta, landmarks)
        with np.errstate(invalid="ignore", over="ignore"):
            regular = np.isfinite(value) & (value * layout_scale(landmarks) * epsilon < 1.0)
        result[three[~regular]] = np.inf
    if not covariance:
        return Evaluation(result, count, seen.sum(axis=0))
    radius, axis = _major(total, model.bearing_sigma)
    radius[~np.isfinite(result)] = np.inf
    return Evaluation(result, count, seen.sum(axis=0), radius, axis)


def _visible_scale(positions, seen, count):
    """ℓ² per pose: the largest squared distance between two of the reflectors it sees
    (inf where it sees fewer than two: those poses are infinite anyway)."""
    m = len(positions)
    scale = np.full(len(seen), np.inf)
    if m < 2:
        return scale
    i, j = np.triu_indices(m, 1)
    gap2 = np.sum((positions[i] - positions[j]) ** 2, axis=-1)
    order = np.argsort(-gap2, kind="stable")
    todo = np.flatnonzero(count >= 2)
    for k in order:
        if not todo.size:
            break
        both = seen[todo, i[k]] & seen[todo, j[k]]
        scale[todo[both]] = gap2[k]
        todo = todo[~both]
    return scale
