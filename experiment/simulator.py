"""Simulation of a three-omniwheel or a differential-drive robot with wheel encoders and a
rotating laser or a camera, among any number n >= 3 of landmarks.

Truth: a trajectory gives the pose at any time (line, circle, figure-eight, waypoints; the
heading faces the motion or stays fixed). Waypoints with ``corner_radius`` > 0 are joined
by lines and tangent arcs of that radius, by arc length (a differential drive can follow
them); with 0 the polyline has sharp corners. Odometry: at every tick the true displacement
since the last tick is turned into the wheel increments of the constant twist that
produces it (SE(2) log, inverse kinematics with each wheel's *true* radius), encoder noise
of variance k·|Δφ| + floor is added, and the odometry model with the *nominal* radius
turns them back into (Δ, Σ_Δ): a systematic error from a wrong radius and a random one.
A differential drive ([robot] drive = "differential", heading "tangent") has two wheels
(left, right) on an axle of track_width; its wheels follow the log's forward speed and
yaw rate, and a sideways component of the true displacement (zero on lines and circles,
of order dt³ on a figure-eight, a jump at a sharp waypoint corner, small where a line
meets an arc) is unmodelled slip.

Sensor: it sits at the mount m = (x, y, yaw), its pose in the robot frame, so its true
pose is s = p ⊕ m, and a bearing is measured in the sensor frame from the sensor's
position: θi = atan2(yi − sy, xi − sx) − sψ (the robot's pose itself at the default zero
mount). Laser ([sensor] type = "laser"): the beam turns counter-clockwise in the sensor
frame at ``sensor_rate`` revolutions per second; a landmark is detected at the instant t*
when the beam angle equals its true bearing at t* (solved by bisection between ticks, not
snapped to a tick). Camera (type = "camera"): frames at t = j / rate (j = 1, 2, ...), each
giving every visible landmark at the frame's instant, in index order. A candidate
detection is kept when the landmark is visible at that instant (``visible``): within
[range_min, range], within the field of view (|θ| <= field_of_view / 2) and not occluded
by a nearer reflector of reflector_radius. The measured bearing is the true one plus
Gaussian noise, drawn for the kept detections only: with the default keys (all round, no
range limit that cuts, no occlusion on the paper's layout) the random streams, and so
every number of the default scenario, are as before the keys existed.

Time: there is no log reader. The simulator's only time inputs are the run duration
(positive and finite, at most MAX_TICKS odometry ticks) and, for runs built or edited by
hand, the arrays of a SimulatedRun, which refuses times that go backwards (or detections
outside their tick) naming the offending entry.
"""

import dataclasses

import numpy as np

from ..runtime import se2
from ..runtime.mount import sensor_pose
from ..runtime.odometry import DifferentialDriveOdometry, OmniwheelOdometry
from ..runtime.triangulation import bearings_from_pose, wrap_angle

BISECTION_STEPS = 60  # halvings of a tick: far below 1e-12 s
MAX_TICKS = 10_000_000
"""Most odometry ticks in one run: every tick is held in memory (~250 bytes with its
covariance), so 1e7 ticks is ~2.5 GB; more is refused before any work."""


class Trajectory:
    """Pose (x, y, ψ) as a function of time, vectorized, and its natural duration (s)."""

    def __init__(self, spec):
        self.spec = spec
        self.kind = spec["type"]
        self.speed = spec["speed"]
        if self.kind == "line":
            self._points = np.array([spec["start"], spec["end"]])
        elif self.kind == "waypoints":
            self._points = np.array(spec["points"])
        if self.kind == "waypoints" and spec.get("corner_radius", 0.0) > 0:
            self.kind = "rounded"
            self._pieces = _rounded_pieces(self._points, spec["corner_radius"])
            self._cumulative = np.concatenate([[0.0], np.cumsum(self._pieces["length"])])
            self.duration = self._cumulative[-1] / self.speed
        elif self.kind in ("line", "waypoints"):
            lengths = np.linalg.norm(np.diff(self._points, axis=0), axis=1)
            self._cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
            self.duration = self._cumulative[-1] / self.speed
        elif self.kind == "circle":
            self.duration = 2 * np.pi * spec["size"] / self.speed
        else:  # figure_eight: Gerono's lemniscate, one loop at the requested mean speed
            s = np.linspace(0.0, 2 * np.pi, 20001)
            a = spec["size"]
            speed_s = a * np.hypot(np.cos(s), np.cos(2 * s))
            perimeter = np.trapezoid(speed_s, s) if hasattr(np, "trapezoid") else np.trapz(speed_s, s)
            self._rate = 2 * np.pi * self.speed / perimeter
            self.duration = perimeter / self.speed
        self._heading0 = float(self._tangent(np.array([0.0]))[0])

    def _position_and_velocity(self, t):
        t = np.asarray(t, dtype=float)
        if self.kind == "rounded":
            return self._rounded(t)
        if self.kind in ("line", "waypoints"):
            distance = np.clip(self.speed * t, 0.0, self._cumulative[-1])
            segment = np.clip(np.searchsorted(self._cumulative, distance, side="right") - 1, 0, len(self._points) - 2)
            start, end = self._points[segment], self._points[segment + 1]
            length = self._cumulative[segment + 1] - self._cumulative[segment]
            direction = (end - start) / length[..., None]
            along = (distance - self._cumulative[segment])[..., None]
            return start + along * direction, direction * self.speed
        if self.kind == "circle":
            radius, centre = self.spec["size"], np.array(self.spec["center"])
            phase = self.speed * t / radius - np.pi / 2
            radial = np.stack([np.cos(phase), np.sin(phase)], axis=-1)
            tangent = np.stack([-np.sin(phase), np.cos(phase)], axis=-1)
            return centre + radius * radial, self.speed * tangent
        a, centre = self.spec["size"], np.array(self.spec["center"])
        s = self._rate * t
        position = centre + a * np.stack([np.sin(s), np.sin(s) * np.cos(s)], axis=-1)
        velocity = a * self._rate * np.stack([np.cos(s), np.cos(2 * s)], axis=-1)
        return position, velocity

    def _rounded(self, t):
        """Waypoints joined by lines and arcs of corner_radius, by arc length."""
        pieces = self._pieces
        distance = np.clip(self.speed * t, 0.0, self._cumulative[-1])
        piece = np.clip(np.searchsorted(self._cumulative, distance, side="right") - 1, 0, len(pieces["length"]) - 1)
        along = distance - self._cumulative[piece]
        start, direction = pieces["start"][piece], pieces["direction"][piece]
        line_position = start + along[..., None] * direction
        radius, turn = pieces["radius"][piece], pieces["turn"][piece]
        angle = pieces["angle0"][piece] + turn * along / np.where(radius > 0, radius, 1.0)
        radial = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        arc_position = pieces["centre"][piece] + radius[..., None] * radial
        arc_direction = turn[..., None] * np.stack([-np.sin(angle), np.cos(angle)], axis=-1)
        is_arc = (radius > 0)[..., None]
        position = np.where(is_arc, arc_position, line_position)
        return position, np.where(is_arc, arc_direction, direction) * self.speed

    def _tangent(self, t):
        _, velocity = self._position_and_velocity(t)
        return np.arctan2(velocity[..., 1], velocity[..., 0])

    def pose(self, t):
        """(..., 3) true pose at times t."""
        position, velocity = self._position_and_velocity(t)
        if self.spec["heading"] == "fixed":
            heading = np.full(position.shape[:-1], self._heading0)
        else:
            heading = np.arctan2(velocity[..., 1], velocity[..., 0])
        return np.concatenate([position, heading[..., None]], axis=-1)


def corner_cuts(points, radius):
    """Per interior waypoint: (tangent length R·tan(φ/2), turn φ signed, CCW positive) of the
    arc of radius R that rounds it. ValueError for a reversal or arcs overrunning a segment."""
    points = np.asarray(points, dtype=float)
    segments = np.diff(points, axis=0)
    lengths = np.linalg.norm(segments, axis=1)
    units = segments / lengths[:, None]
    cuts, turns = [], []
    for i in range(1, len(points) - 1):
        u, v = units[i - 1], units[i]
        turn = float(np.arctan2(u[0] * v[1] - u[1] * v[0], u @ v))
        if abs(turn) > np.pi - 1e-6:
            raise ValueError(f"expected no reversal at points[{i}] (a turn of pi cannot be rounded)")
        cuts.append(radius * np.tan(abs(turn) / 2))
        turns.append(turn)
    cut_at = np.concatenate([[0.0], cuts, [0.0]])
    for i, length in enumerate(lengths):
        if cut_at[i] + cut_at[i + 1] > length * (1 + 1e-12):
            raise ValueError(
                f"expected arcs that fit: segment points[{i}] to points[{i + 1}] ({length:.6g} m) is shorter "
                f"than its corners' tangent lengths ({cut_at[i] + cut_at[i + 1]:.6g} m); lower corner_radius"
            )
    return np.array(cuts), np.array(turns)


def _rounded_pieces(points, radius):
    """Lines and arcs of a waypoint path with corners rounded by ``radius`` (arrays by piece:
    length, start, direction for lines; centre, angle0, turn ±1, radius > 0 for arcs)."""
    cuts, turns = corner_cuts(points, radius)
    segments = np.diff(points, axis=0)
    lengths = np.linalg.norm(segments, axis=1)
    units = segments / lengths[:, None]
    cut_at = np.concatenate([[0.0], cuts, [0.0]])
    rows = []
    for i in range(len(segments)):
        start = points[i] + cut_at[i] * units[i]
        line = lengths[i] - cut_at[i] - cut_at[i + 1]
        if line > 0:
            rows.append((line, start, units[i], (0.0, 0.0), 0.0, 0.0, 0.0))
        if i + 1 < len(segments) and turns[i] != 0:
            tangent_point = points[i + 1] - cut_at[i + 1] * units[i]
            side = np.sign(turns[i])
            normal = side * np.array([-units[i][1], units[i][0]])  # towards the centre
            centre = tangent_point + radius * normal
            angle0 = float(np.arctan2(*(tangent_point - centre)[::-1]))
            rows.append((radius * abs(turns[i]), tangent_point, units[i], centre, angle0, side, radius))
    names = ("length", "start", "direction", "centre", "angle0", "turn", "radius")
    return {name: np.array([row[k] for row in rows], dtype=float) for k, name in enumerate(names)}


@dataclasses.dataclass
class SimulatedRun:
    """One run: odometry ticks and laser detections, with the truth for scoring."""

    times: np.ndarray  # (K + 1,) tick times, s
    true_poses: np.ndarray  # (K + 1, 3)
    deltas: np.ndarray  # (K, 3) measured odometry displacement per tick
    delta_covariances: np.ndarray  # (K, 3, 3)
    wheel_increments: np.ndarray  # (K, 3) measured, rad ((K, 2) left, right for a differential drive)
    detection_times: np.ndarray  # (M,) s, sorted
    detection_ticks: np.ndarray  # (M,) k with times[k] < t* <= times[k + 1]
    detection_landmarks: np.ndarray  # (M,) landmark index
    detection_bearings: np.ndarray  # (M,) measured, rad
    true_detection_bearings: np.ndarray  # (M,) noise-free, rad
    initial_pose: np.ndarray  # the estimators' start: truth + N(0, initial_sigma²)

    def __post_init__(self):
        check_run(self)


def _first_bad(mask):
    return int(np.flatnonzero(mask)[0])


def check_run(run):
    """Refuse a run whose times go backwards, naming the offending entry (ValueError):
    tick times must be finite and strictly increasing, detection times finite and
    non-decreasing, each detection inside its tick (times[k] <= t* <= times[k + 1]), and the
    per-tick and per-detection arrays of matching lengths."""
    times = np.asarray(run.times, dtype=float)
    if times.ndim != 1 or len(times) < 2:
        raise ValueError(f"times must be a 1-d array of at least two tick times, got shape {times.shape}")
    if not np.isfinite(times).all():
        i = _first_bad(~np.isfinite(times))
        raise ValueError(f"times[{i}] = {float(times[i])!r} is not a finite time")
    steps = np.diff(times)
    if (steps <= 0).any():
        i = _first_bad(steps <= 0) + 1
        raise ValueError(
            f"time goes backwards: times[{i}] = {float(times[i])!r} s is not after "
            f"times[{i - 1}] = {float(times[i - 1])!r} s"
        )
    ticks = len(times) - 1
    for name in ("true_poses", "deltas", "delta_covariances", "wheel_increments"):
        expected = ticks + (name == "true_poses")
        if len(getattr(run, name)) != expected:
            raise ValueError(
                f"{name} must have one row per {'tick time' if name == 'true_poses' else 'tick'} "
                f"({expected}), got {len(getattr(run, name))}"
            )
    detection_times = np.asarray(run.detection_times, dtype=float)
    m = len(detection_times)
    for name in ("detection_ticks", "detection_landmarks", "detection_bearings", "true_detection_bearings"):
        if len(getattr(run, name)) != m:
            raise ValueError(f"{name} must have one entry per detection ({m}), got {len(getattr(run, name))}")
    if m == 0:
        return
    if not np.isfinite(detection_times).all():
        i = _first_bad(~np.isfinite(detection_times))
        raise ValueError(f"detection_times[{i}] = {float(detection_times[i])!r} is not a finite time")
    if (np.diff(detection_times) < 0).any():
        i = _first_bad(np.diff(detection_times) < 0) + 1
        raise ValueError(
            f"time goes backwards: detection_times[{i}] = {float(detection_times[i])!r} s is before "
            f"detection_times[{i - 1}] = {float(detection_times[i - 1])!r} s"
        )
    k = np.asarray(run.detection_ticks)
    if k.dtype.kind not in "iu" or ((k < 0) | (k >= ticks)).any():
        i = _first_bad((k < 0) | (k >= ticks)) if k.dtype.kind in "iu" else 0
        raise ValueError(f"detection_ticks[{i}] = {k[i].item()!r} is not a tick index in 0..{ticks - 1}")
    outside = ~((times[k] <= detection_times) & (detection_times <= times[k + 1]))
    if outside.any():
        i = _first_bad(outside)
        raise ValueError(
            f"detection_times[{i}] = {float(detection_times[i])!r} s is not inside its tick "
            f"{k[i]} [{float(times[k[i]])!r} s, {float(times[k[i] + 1])!r} s]"
        )


def odometry_model(scenario):
    """The robot's odometry as the estimators believe it: nominal geometry, and the encoder
    noise of [filter] (which may exceed the true noise to cover systematic errors)."""
    if scenario.drive == "differential":
        return DifferentialDriveOdometry(
            scenario.wheel_radius,
            scenario.track_width,
            noise_gain=scenario.filter_noise_gain,
            noise_floor=scenario.filter_noise_floor,
        )
    return OmniwheelOdometry(
        scenario.wheel_radius,
        scenario.base_radius,
        scenario.gamma,
        noise_gain=scenario.filter_noise_gain,
        noise_floor=scenario.filter_noise_floor,
    )


def true_wheel_increments(deltas, scenario):
    """Wheel increments that produce the true displacements with constant twist per tick,
    on wheels whose true radii are nominal × (1 + wheel_radius_error)."""
    true_radii = scenario.wheel_radius * (1.0 + np.asarray(scenario.wheel_radius_error))
    if scenario.drive == "differential":
        twist = se2.log(deltas)  # per tick: (forward, sideways, turn); sideways is slip
        unit_wheels = DifferentialDriveOdometry(1.0, scenario.track_width)
        return unit_wheels.wheel_rates(twist[..., [0, 2]]) / true_radii
    unit_wheels = OmniwheelOdometry(1.0, scenario.base_radius, scenario.gamma)
    return unit_wheels.wheel_rates(se2.log(deltas)) / true_radii


def sensor_poses(trajectory, t, mount):
    """(..., 3) true sensor poses p ⊕ m at times t (the robot's pose itself at the zero mount)."""
    poses = trajectory.pose(t)
    if tuple(mount) == (0.0, 0.0, 0.0):
        return poses
    return sensor_pose(poses, np.broadcast_to(np.asarray(mount, dtype=float), poses.shape))[0]


def visible(sensor, landmarks, scenario):
    """(..., n) True where each landmark can be detected from sensor poses (..., 3):

    * range: range_min <= d <= range (max), d the distance from the sensor;
    * field of view: |θ| <= field_of_view / 2, θ the bearing in the sensor frame, wrapped
      (every bearing when field_of_view = 2π);
    * occlusion: landmark i is hidden by a nearer reflector j (d_j < d_i) whose disc of
      reflector_radius r the line of sight to i's centre crosses: the angle α between the
      two directions is below π/2 and d_j·sin α < r. A reflector occludes whether or not it
      is itself in range (a pillar blocks the beam either way); a disc around the sensor
      itself (d_j <= r) is ignored.
    """
    landmarks = np.asarray(landmarks, dtype=float)
    offset = landmarks - sensor[..., None, :2]
    distance = np.hypot(offset[..., 0], offset[..., 1])
    bearing = bearings_from_pose(sensor, landmarks)
    seen = (distance >= scenario.range_min) & (distance <= scenario.sensor_range)
    if scenario.field_of_view < 2 * np.pi:
        seen &= np.abs(bearing) <= scenario.field_of_view / 2
    if scenario.reflector_radius > 0:
        alpha = np.abs(wrap_angle(bearing[..., :, None] - bearing[..., None, :]))  # [i, j]
        near = distance[..., None, :]
        blocks = (
            (near < distance[..., :, None])
            & (near > scenario.reflector_radius)
            & (alpha < np.pi / 2)
            & (near * np.sin(alpha) < scenario.reflector_radius)
        )
        seen &= ~blocks.any(axis=-1)
    return seen


def _beam_minus_bearing(trajectory, mount, landmark, t, reference, beam0, beam_rate):
    """β(t) − θ(t), with θ unwrapped next to the reference bearing."""
    bearing = bearings_from_pose(sensor_poses(trajectory, t, mount), landmark[None, :])[..., 0]
    return beam0 + beam_rate * t - (reference + wrap_angle(bearing - reference))


def detect(trajectory, times, landmarks, scenario):
    """Instants (t*, tick k, landmark i) the sensor could detect a landmark, before the
    visibility test: every beam crossing of a laser, every landmark at every frame of a camera."""
    if scenario.sensor_type == "camera":
        return _frames(times, len(landmarks), scenario.sensor_rate)
    beam_rate = 2 * np.pi * scenario.sensor_rate
    poses = sensor_poses(trajectory, times, scenario.mount)
    found = []
    for i, landmark in enumerate(np.asarray(landmarks)):
        bearing = bearings_from_pose(poses, landmark[None, :])[:, 0]
        unwrapped = np.concatenate([[bearing[0]], bearing[0] + np.cumsum(wrap_angle(np.diff(bearing)))])
        phase = scenario.sensor_initial_angle + beam_rate * times - unwrapped
        turns = np.floor(phase / (2 * np.pi))
        ticks = np.flatnonzero(np.diff(turns) > 0)
        if len(ticks) and np.diff(turns).max() > 1:
            raise ValueError("the laser turns more than once per odometry tick: raise [odometry] rate")
        low, high = times[ticks].copy(), times[ticks + 1].copy()
        target = 2 * np.pi * turns[ticks + 1]
        reference = unwrapped[ticks]
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (low + high)
            above = (
                _beam_minus_bearing(
                    trajectory, scenario.mount, landmark, mid, reference, scenario.sensor_initial_angle, beam_rate
                )
                >= target
            )
            high = np.where(above, mid, high)
            low = np.where(above, low, mid)
        found.append((high, ticks, np.full(len(ticks), i)))
    t_star = np.concatenate([f[0] for f in found])
    order = np.argsort(t_star, kind="stable")
    return (t_star[order], np.concatenate([f[1] for f in found])[order], np.concatenate([f[2] for f in found])[order])


def _frames(times, count, rate):
    """A camera's frames at j / rate (j = 1, 2, ... up to the last tick), each offering every
    landmark at the same instant, in index order; tick k with times[k] < t <= times[k + 1]."""
    frame_times = np.arange(1, int(np.floor(times[-1] * rate * (1 + 1e-12))) + 1) / rate
    frame_times = frame_times[frame_times <= times[-1]]
    ticks = np.clip(np.searchsorted(times, frame_times, side="left") - 1, 0, len(times) - 2)
    return np.repeat(frame_times, count), np.repeat(ticks, count), np.tile(np.arange(count), len(frame_times))


def run_ticks(duration, rate, what="duration"):
    """Odometry ticks of a run of ``duration`` s at ``rate`` Hz; ValueError naming ``what``
    when the duration is not positive and finite or the run exceeds MAX_TICKS."""
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float, np.integer, np.floating))
        or not (np.isfinite(duration) and duration > 0)
    ):
        shown = repr(float(duration)) if isinstance(duration, (np.integer, np.floating)) else repr(duration)
        raise ValueError(f"{what} must be a positive finite number of seconds, got {shown}")
    ticks = float(duration) * float(rate)
    if not ticks <= MAX_TICKS:
        raise ValueError(
            f"{what}: {float(duration):g} s at {float(rate):g} Hz is {ticks:.3g} odometry ticks, "
            f"more than the {MAX_TICKS:g} a run may hold in memory"
        )
    return max(1, int(round(ticks)))


def simulate_run(scenario, run_index, duration=None):
    """One seeded run of the scenario (seed = scenario seed, run index)."""
    if isinstance(run_index, bool) or not isinstance(run_index, (int, np.integer)) or run_index < 0:
        raise ValueError(f"run_index must be a non-negative integer, got {run_index!r}")
    trajectory = Trajectory(scenario.trajectory)
    if duration is None:
        duration = scenario.duration or trajectory.duration
    steps = run_ticks(duration, scenario.odometry_rate)
    rng = np.random.default_rng([scenario.seed, int(run_index)])
    times = np.arange(steps + 1) / scenario.odometry_rate
    true_poses = trajectory.pose(times)
    true_deltas = se2.between(true_poses[:-1], true_poses[1:])
    increments = true_wheel_increments(true_deltas, scenario)
    variances = scenario.noise_gain * np.abs(increments) + scenario.noise_floor
    measured = increments + rng.normal(size=increments.shape) * np.sqrt(variances)
    deltas, covariances = odometry_model(scenario).increment(measured)

    landmarks = np.array(scenario.landmarks)
    t_star, ticks, which = detect(trajectory, times, landmarks, scenario)
    detected_poses = sensor_poses(trajectory, t_star, scenario.mount).reshape(-1, 3)
    keep = visible(detected_poses, landmarks, scenario)[np.arange(len(which)), which]
    t_star, ticks, which, detected_poses = t_star[keep], ticks[keep], which[keep], detected_poses[keep]
    true_bearings = bearings_from_pose(detected_poses, landmarks)[np.arange(len(which)), which]
    measured_bearings = wrap_angle(true_bearings + rng.normal(0.0, scenario.sensor_sigma, len(which)))
    initial = true_poses[0] + rng.normal(size=3) * np.asarray(scenario.initial_sigma)
    initial[2] = wrap_angle(initial[2])
    return SimulatedRun(
        times,
        true_poses,
        deltas,
        covariances,
        measured,
        t_star,
        ticks,
        which,
        measured_bearings,
        true_bearings,
        initial,
    )
