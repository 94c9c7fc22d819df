"""Scenario files (TOML): landmarks, robot, odometry, sensor, trajectory, filter settings.

``load_scenario(path)`` validates everything up front. Any problem (a missing or unknown
key, a wrong type, a negative rate, a file that is not UTF-8 TOML, a run too long to hold
in memory, ...) raises ScenarioError with one line naming the file, the key and what was
expected (keys and values are shown escaped, long values cut, so the line stays one).
``default_scenario()`` is the paper's setting,
embedded in the package (experiment/scenarios/default.toml); ``embedded_scenario(name)``
reads any of EMBEDDED (default, differential, warehouse, camera, bad-start, fast, fast-4hz,
noisy-bearings, self-calibration).

[landmarks] positions: at least three distinct points. [sensor] keys beyond rate and
sigma, each with a default that keeps the paper's laser:

* ``type``: "laser" (a beam turning at ``rate`` revolutions per second) or "camera"
  (frames at ``rate`` per second, each seeing every visible landmark at once); "laser".
* ``mount``: [x, y, yaw], the sensor's pose in the robot frame (m, m, rad, |yaw| <= π);
  [0, 0, 0].
* ``field_of_view``: rad in (0, 2π], a sector centred on the sensor's x axis; 2π.
* ``range``: the maximum distance (m), or [min, max]; no limit (1e9), min 0.
* ``reflector_radius``: m, the disc of a reflector (or the pillar it is on) that hides
  the reflectors behind it (simulator.visible); 0.04, 0 for no occlusion.
* ``initial_angle``: the beam's angle at t = 0, laser only; 0.

[trajectory] ``corner_radius`` (waypoints only, m): arcs of that radius round the corners;
0, sharp corners.

[filter] keys beyond initial_sigma, each with a default that keeps the filters as they were:

* ``gate_probability``: a Mahalanobis gate on bearings (χ²₁); none.
* ``noise_gain``, ``noise_floor``: the encoder noise the estimators assume; [odometry]'s,
  the true one (``self-calibration`` omits them: the filters are told the true noise).
* ``calibration``: "none" or "wheel_radii": both EKFs append the three relative wheel
  radius errors e as calibration states (runtime/calibration.py WheelRadii), constant (no
  random walk), from the prior N(0, radius_error_sigma² I); the other estimators are
  unchanged. Omniwheel drives only (a differential drive is refused: there is no
  generated model of its radius errors). "none".
* ``radius_error_sigma``: the prior σ of each e_j with "wheel_radii" (relative; 0.01,
  a 1 % radius tolerance, twice the default's 0.5 % error); refused with "none".
"""

import dataclasses
import math
from importlib import resources
from pathlib import Path

from .toml_tables import (
    Section,
    TableError,
    number,
    parse_toml,
    point,
    range_limits,
    read_toml,
    show,
    string,
    vector,
)

TRAJECTORIES = ("line", "circle", "figure_eight", "waypoints")
DRIVES = ("omniwheel", "differential")
HEADINGS = ("tangent", "fixed")
SENSORS = ("laser", "camera")
CALIBRATIONS = ("none", "wheel_radii")
DEFAULT_RADIUS_ERROR_SIGMA = 0.01  # [filter] radius_error_sigma: a 1 % radius tolerance
EMBEDDED = (
    "default",
    "differential",
    "warehouse",
    "camera",
    "bad-start",
    "fast",
    "fast-4hz",
    "noisy-bearings",
    "self-calibration",
)
"""The scenarios embedded in the package (experiment/scenarios/<name>.toml). Issue 15's:
bad-start (the default room, the filters 0.3 m and 0.2 rad off), fast and fast-4hz (a loop
round the room at 3 m/s, the laser at 8 and 4 Hz), noisy-bearings (5 mrad bearings). Issue
27's self-calibration: the default room, the EKFs estimating the wheel radius errors and
told the true encoder noise."""
DEFAULT_REFLECTOR_RADIUS = 0.04  # m: [sensor] reflector_radius, the occlusion rule's disc

ScenarioError = TableError
"""A scenario file that cannot be used; the message is one line (experiment.toml_tables)."""


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    seed: int
    duration: float | None
    landmarks: tuple  # ((x, y), ...)
    wheel_radius: float
    base_radius: float
    gamma: float
    wheel_radius_error: tuple  # relative, per wheel
    odometry_rate: float
    noise_gain: float
    noise_floor: float
    sensor_rate: float
    sensor_sigma: float
    sensor_range: float
    sensor_initial_angle: float
    trajectory: dict  # type, speed, heading and the type's own keys
    initial_sigma: tuple
    gate_probability: float | None
    filter_noise_gain: float  # the encoder noise the estimators assume (k, floor);
    filter_noise_floor: float  # larger than the true one to cover systematic errors
    source: str = "<default>"
    drive: str = "omniwheel"  # [robot] drive: "omniwheel" (three wheels) or "differential"
    track_width: float | None = None  # m, the differential drive's (base_radius is then None)
    sensor_type: str = "laser"  # [sensor] type: "laser" (a rotating beam) or "camera" (frames)
    mount: tuple = (0.0, 0.0, 0.0)  # [sensor] mount: the sensor's pose (x, y, yaw) in the robot frame
    field_of_view: float = 2 * math.pi  # rad, a sector centred on the sensor's x axis (2π: all round)
    range_min: float = 0.0  # m; [sensor] range = [min, max] (sensor_range is the max)
    reflector_radius: float = DEFAULT_REFLECTOR_RADIUS  # m, the disc of a reflector for occlusion
    calibration: str = "none"  # [filter] calibration: "none" or "wheel_radii" (the EKFs estimate e)
    radius_error_sigma: float | None = None  # the prior σ of each e_j with "wheel_radii"

    def with_speed(self, speed):
        """The same scenario at another trajectory speed (m/s)."""
        trajectory = dict(self.trajectory, speed=float(speed))
        return dataclasses.replace(self, trajectory=trajectory)


def _trajectory(section):
    kind = string(
        section.where("type"), section.get("type", expected="one of " + ", ".join(TRAJECTORIES)), TRAJECTORIES
    )
    trajectory = {
        "type": kind,
        "speed": float(
            number(section.where("speed"), section.get("speed", expected="a positive number (m/s)"), positive=True)
        ),
        "heading": string(section.where("heading"), section.get("heading", "tangent"), HEADINGS),
    }
    if kind == "line":
        trajectory["start"] = point(section.where("start"), section.get("start", expected="a point [x, y]"))
        trajectory["end"] = point(section.where("end"), section.get("end", expected="a point [x, y]"))
        if trajectory["start"] == trajectory["end"]:
            raise ScenarioError(f"{section.where('end')}: expected a point other than start")
    elif kind in ("circle", "figure_eight"):
        trajectory["center"] = point(section.where("center"), section.get("center", [0.0, 0.0]))
        trajectory["size"] = float(
            number(section.where("size"), section.get("size", expected="a positive number (m)"), positive=True)
        )
    else:
        points = section.get("points", expected="a list of at least two points")
        if not (isinstance(points, list) and len(points) >= 2):
            raise ScenarioError(
                f"{section.where('points')}: expected a list of at least two points, got {show(points)}"
            )
        trajectory["points"] = tuple(point(f"{section.where('points')}[{i}]", p) for i, p in enumerate(points))
        if any(a == b for a, b in zip(trajectory["points"], trajectory["points"][1:])):
            raise ScenarioError(f"{section.where('points')}: expected consecutive points to differ")
        corner = section.get("corner_radius", 0.0)
        trajectory["corner_radius"] = float(number(section.where("corner_radius"), corner, non_negative=True))
        if trajectory["corner_radius"] > 0:
            _check_corners(section, trajectory["points"], trajectory["corner_radius"])
    section.finish()
    return trajectory


def _check_corners(section, points, radius):
    """Refuse corners the arcs of ``corner_radius`` cannot round: a reversal (a turn of π),
    or arcs whose tangent points overrun a segment."""
    from .simulator import corner_cuts

    try:
        corner_cuts(points, radius)
    except ValueError as error:
        raise ScenarioError(f"{section.where('corner_radius')}: {error}") from None


def parse_scenario(data, source):
    """A Scenario from parsed TOML data; ``source`` names the file in errors."""
    top = Section(source, data, None)
    name = string(top.where("name"), top.get("name", expected="a string"))
    description = string(top.where("description"), top.get("description", ""))
    seed = int(number(top.where("seed"), top.get("seed", 0), integer=True, non_negative=True))
    duration = top.get("duration", None)
    if duration is not None:
        duration = float(number(top.where("duration"), duration, positive=True))

    lm = Section(source, data, "landmarks")
    positions = lm.get("positions", expected="at least three points [[x, y], ...]")
    if not (isinstance(positions, list) and len(positions) >= 3):
        raise ScenarioError(
            f"{lm.where('positions')}: expected at least three points [[x, y], ...], got {show(positions)}"
        )
    landmarks = tuple(point(f"{lm.where('positions')}[{i}]", p) for i, p in enumerate(positions))
    for i, p in enumerate(landmarks):
        if p in landmarks[:i]:
            raise ScenarioError(
                f"{lm.where('positions')}[{i}]: expected distinct landmarks, got {show(list(p))} "
                f"twice (also [{landmarks.index(p)}])"
            )
    lm.finish()

    robot = Section(source, data, "robot")
    drive = string(robot.where("drive"), robot.get("drive", "omniwheel"), DRIVES)
    wheel_radius = float(
        number(robot.where("wheel_radius"), robot.get("wheel_radius", expected="a positive number (m)"), positive=True)
    )
    wheels = 3 if drive == "omniwheel" else 2
    track_width = None
    if drive == "omniwheel":
        base_radius = float(
            number(
                robot.where("base_radius"), robot.get("base_radius", expected="a positive number (m)"), positive=True
            )
        )
        gamma = float(number(robot.where("gamma"), robot.get("gamma", 0.0)))
    else:
        base_radius, gamma = None, 0.0
        track_width = float(
            number(
                robot.where("track_width"),
                robot.get("track_width", expected="a positive number (m, between the wheels)"),
                positive=True,
            )
        )
    radius_error = vector(robot.where("wheel_radius_error"), robot.get("wheel_radius_error", [0] * wheels), wheels)
    if any(e <= -1 for e in radius_error):
        raise ScenarioError(
            f"{robot.where('wheel_radius_error')}: expected relative errors above -1, got {radius_error}"
        )
    robot.finish()

    odo = Section(source, data, "odometry")
    odometry_rate = float(number(odo.where("rate"), odo.get("rate", expected="a positive number (Hz)"), positive=True))
    noise_gain = float(
        number(
            odo.where("noise_gain"), odo.get("noise_gain", expected="a non-negative number (rad)"), non_negative=True
        )
    )
    noise_floor = float(
        number(
            odo.where("noise_floor"),
            odo.get("noise_floor", expected="a non-negative number (rad^2)"),
            non_negative=True,
        )
    )
    odo.finish()

    sensor = Section(source, data, "sensor")
    sensor_type = string(sensor.where("type"), sensor.get("type", "laser"), SENSORS)
    sensor_rate = float(
        number(sensor.where("rate"), sensor.get("rate", expected="a positive number (Hz)"), positive=True)
    )
    sigma = float(number(sensor.where("sigma"), sensor.get("sigma", expected="a positive number (rad)"), positive=True))
    range_min, sensor_range = range_limits(sensor)
    if sensor_type == "camera" and "initial_angle" in sensor.data:
        raise ScenarioError(
            f'{sensor.where("initial_angle")}: expected no initial_angle for type = "camera" (a camera has no beam)'
        )
    initial_angle = float(number(sensor.where("initial_angle"), sensor.get("initial_angle", 0.0)))
    mount = vector(sensor.where("mount"), sensor.get("mount", [0.0, 0.0, 0.0]), 3)
    if abs(mount[2]) > math.pi:
        raise ScenarioError(f"{sensor.where('mount')}[2]: expected a yaw in [-pi, pi] rad, got {show(mount[2])}")
    field_of_view = float(number(sensor.where("field_of_view"), sensor.get("field_of_view", 2 * math.pi)))
    if not 0 < field_of_view <= 2 * math.pi:
        raise ScenarioError(
            f"{sensor.where('field_of_view')}: expected an angle in (0, 2 pi] rad "
            f"(2 pi = all round), got {show(field_of_view)}"
        )
    reflector_radius = float(
        number(
            sensor.where("reflector_radius"),
            sensor.get("reflector_radius", DEFAULT_REFLECTOR_RADIUS),
            non_negative=True,
        )
    )
    sensor.finish()
    if sensor_rate * 2 > odometry_rate:
        raise ScenarioError(
            f"{sensor.where('rate')}: expected at most half the odometry rate "
            f"({odometry_rate / 2:g} Hz), got {sensor_rate:g}"
        )

    trajectory_section = Section(source, data, "trajectory")
    trajectory = _trajectory(trajectory_section)
    if drive == "differential" and trajectory["heading"] != "tangent":
        raise ScenarioError(
            f'{trajectory_section.where("heading")}: expected "tangent" for [robot] drive = "differential" '
            f"(it cannot move sideways), got {show(trajectory['heading'])}"
        )

    flt = Section(source, data, "filter")
    initial_sigma = vector(
        flt.where("initial_sigma"), flt.get("initial_sigma", expected="a list of 3 positive numbers"), 3, positive=True
    )
    gate = flt.get("gate_probability", None)
    if gate is not None:
        gate = float(number(flt.where("gate_probability"), gate))
        if not 0 < gate < 1:
            raise ScenarioError(f"{flt.where('gate_probability')}: expected a probability in (0, 1), got {show(gate)}")
    filter_gain = float(number(flt.where("noise_gain"), flt.get("noise_gain", noise_gain), non_negative=True))
    filter_floor = float(number(flt.where("noise_floor"), flt.get("noise_floor", noise_floor), non_negative=True))
    calibration, radius_error_sigma = _calibration(flt, drive)
    flt.finish()
    top.finish(allowed_tables=("landmarks", "robot", "odometry", "sensor", "trajectory", "filter"))
    _check_run_length(source, duration, odometry_rate, trajectory)

    return Scenario(
        name,
        description,
        seed,
        duration,
        landmarks,
        wheel_radius,
        base_radius,
        gamma,
        radius_error,
        odometry_rate,
        noise_gain,
        noise_floor,
        sensor_rate,
        sigma,
        sensor_range,
        initial_angle,
        trajectory,
        initial_sigma,
        gate,
        filter_gain,
        filter_floor,
        str(source),
        drive=drive,
        track_width=track_width,
        sensor_type=sensor_type,
        mount=mount,
        field_of_view=field_of_view,
        range_min=range_min,
        reflector_radius=reflector_radius,
        calibration=calibration,
        radius_error_sigma=radius_error_sigma,
    )


def _calibration(section, drive):
    """([filter] calibration, radius_error_sigma): "none" and None, or "wheel_radii" and the
    prior σ (omniwheel only)."""
    calibration = string(section.where("calibration"), section.get("calibration", "none"), CALIBRATIONS)
    if calibration == "none":
        if "radius_error_sigma" in section.data:
            raise ScenarioError(
                f"{section.where('radius_error_sigma')}: expected no radius_error_sigma without "
                'calibration = "wheel_radii"'
            )
        return calibration, None
    if drive != "omniwheel":
        raise ScenarioError(
            f'{section.where("calibration")}: "wheel_radii" needs [robot] drive = "omniwheel" '
            f"(no model of a {drive} drive's radius errors), got drive {show(drive)}"
        )
    key = "radius_error_sigma"
    sigma = float(number(section.where(key), section.get(key, DEFAULT_RADIUS_ERROR_SIGMA), positive=True))
    if not sigma < 1:
        raise ScenarioError(f"{section.where(key)}: expected a relative sigma below 1, got {show(sigma)}")
    return calibration, sigma


def _check_run_length(source, duration, odometry_rate, trajectory):
    """Refuse a run with more odometry ticks than the simulator may hold (MAX_TICKS)."""
    from .simulator import MAX_TICKS, Trajectory

    if duration is not None:
        key, seconds = "duration", duration
    else:
        key, seconds = "[trajectory] speed", float(Trajectory(trajectory).duration)
    ticks = seconds * odometry_rate
    if not ticks <= MAX_TICKS:
        what = "duration" if key == "duration" else "the path length over [trajectory] speed"
        raise ScenarioError(
            f"{source}: {key}: expected a run of at most {MAX_TICKS:g} odometry ticks, got "
            f"{ticks:.3g} ({what} {seconds:.3g} s x [odometry] rate {odometry_rate:g} Hz)"
        )


def load_scenario(path):
    """Read and validate a scenario TOML file."""
    return parse_scenario(read_toml(path, "scenario"), Path(path))


def default_scenario():
    """The paper's setting, embedded in the package."""
    return embedded_scenario("default")


def embedded_scenario(name):
    """One of the scenarios embedded in the package (EMBEDDED), by name; ScenarioError
    naming the choices otherwise."""
    if name not in EMBEDDED:
        raise ScenarioError(f"no embedded scenario {show(name)}: expected one of {', '.join(EMBEDDED)}")
    text = resources.files("anglestate.experiment").joinpath(f"scenarios/{name}.toml").read_text(encoding="utf-8")
    return parse_scenario(parse_toml(text), f"{name}.toml")
