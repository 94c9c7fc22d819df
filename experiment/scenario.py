"""Scenario files (TOML): landmarks, robot, odometry, sensor, trajectory, filter settings.

``load_scenario(path)`` validates everything up front. Any problem (a missing or unknown
key, a wrong type, a negative rate, a file that is not UTF-8 TOML, a run too long to hold
in memory, ...) raises ScenarioError with one line naming the file, the key and what was
expected (keys and values are shown escaped, long values cut, so the line stays one).
``default_scenario()`` is the paper's setting,
embedded in the package (experiment/scenarios/default.toml).
"""

import dataclasses
import math
from importlib import resources
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

TRAJECTORIES = ("line", "circle", "figure_eight", "waypoints")
DRIVES = ("omniwheel", "differential")
HEADINGS = ("tangent", "fixed")


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message is one line."""


def _show(value, limit=80):
    """repr of a value for a one-line message: escaped, and cut when long."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


def _key(key):
    """A key as written in a message: bare when printable, else escaped."""
    return key if isinstance(key, str) and key.isprintable() and key.strip() == key and key else repr(key)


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

    def with_speed(self, speed):
        """The same scenario at another trajectory speed (m/s)."""
        trajectory = dict(self.trajectory, speed=float(speed))
        return dataclasses.replace(self, trajectory=trajectory)


def _number(where, value, *, positive=False, non_negative=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where}: expected a number, got {_show(value)}")
    if integer and not isinstance(value, int):
        raise ScenarioError(f"{where}: expected an integer, got {_show(value)}")
    try:
        finite = math.isfinite(value) and (integer or math.isfinite(float(value)))
    except OverflowError:  # an integer beyond the float range
        finite = False
    if not finite:
        raise ScenarioError(f"{where}: expected a finite number, got {_show(value)}")
    if positive and not value > 0:
        raise ScenarioError(f"{where}: expected a positive number, got {_show(value)}")
    if non_negative and value < 0:
        raise ScenarioError(f"{where}: expected a non-negative number, got {_show(value)}")
    return value


def _point(where, value):
    if not (isinstance(value, list) and len(value) == 2):
        raise ScenarioError(f"{where}: expected a point [x, y], got {_show(value)}")
    return tuple(float(_number(f"{where}[{i}]", v)) for i, v in enumerate(value))


def _vector(where, value, length, **checks):
    if not (isinstance(value, list) and len(value) == length):
        raise ScenarioError(f"{where}: expected a list of {length} numbers, got {_show(value)}")
    return tuple(float(_number(f"{where}[{i}]", v, **checks)) for i, v in enumerate(value))


def _string(where, value, choices=None):
    if not isinstance(value, str):
        raise ScenarioError(f"{where}: expected a string, got {_show(value)}")
    if choices and value not in choices:
        raise ScenarioError(f"{where}: expected one of {', '.join(choices)}, got {_show(value)}")
    return value


class _Section:
    """Reads the keys of one table, then refuses whatever is left over."""

    def __init__(self, source, data, name):
        self.source, self.name = source, name
        if name is None:
            self.data = data
        else:
            if name not in data:
                raise ScenarioError(f"{source}: [{name}]: missing table")
            if not isinstance(data[name], dict):
                raise ScenarioError(f"{source}: [{name}]: expected a table, got {_show(data[name])}")
            self.data = data[name]
        self.used = set()

    def where(self, key):
        key = _key(key)
        return f"{self.source}: {key}" if self.name is None else f"{self.source}: [{self.name}] {key}"

    def get(self, key, default=dataclasses.MISSING, expected=None):
        self.used.add(key)
        if key not in self.data:
            if default is dataclasses.MISSING:
                raise ScenarioError(f"{self.where(key)}: missing key" + (f", expected {expected}" if expected else ""))
            return default
        return self.data[key]

    def finish(self, allowed_tables=()):
        unknown = sorted(set(self.data) - self.used - set(allowed_tables))
        if unknown:
            known = sorted(self.used | set(allowed_tables))
            raise ScenarioError(f"{self.where(unknown[0])}: unknown key (expected one of: {', '.join(known)})")


def _trajectory(section):
    kind = _string(
        section.where("type"), section.get("type", expected="one of " + ", ".join(TRAJECTORIES)), TRAJECTORIES
    )
    trajectory = {
        "type": kind,
        "speed": float(
            _number(section.where("speed"), section.get("speed", expected="a positive number (m/s)"), positive=True)
        ),
        "heading": _string(section.where("heading"), section.get("heading", "tangent"), HEADINGS),
    }
    if kind == "line":
        trajectory["start"] = _point(section.where("start"), section.get("start", expected="a point [x, y]"))
        trajectory["end"] = _point(section.where("end"), section.get("end", expected="a point [x, y]"))
        if trajectory["start"] == trajectory["end"]:
            raise ScenarioError(f"{section.where('end')}: expected a point other than start")
    elif kind in ("circle", "figure_eight"):
        trajectory["center"] = _point(section.where("center"), section.get("center", [0.0, 0.0]))
        trajectory["size"] = float(
            _number(section.where("size"), section.get("size", expected="a positive number (m)"), positive=True)
        )
    else:
        points = section.get("points", expected="a list of at least two points")
        if not (isinstance(points, list) and len(points) >= 2):
            raise ScenarioError(
                f"{section.where('points')}: expected a list of at least two points, got {_show(points)}"
            )
        trajectory["points"] = tuple(_point(f"{section.where('points')}[{i}]", p) for i, p in enumerate(points))
        if any(a == b for a, b in zip(trajectory["points"], trajectory["points"][1:])):
            raise ScenarioError(f"{section.where('points')}: expected consecutive points to differ")
    section.finish()
    return trajectory


def parse_scenario(data, source):
    """A Scenario from parsed TOML data; ``source`` names the file in errors."""
    top = _Section(source, data, None)
    name = _string(top.where("name"), top.get("name", expected="a string"))
    description = _string(top.where("description"), top.get("description", ""))
    seed = int(_number(top.where("seed"), top.get("seed", 0), integer=True, non_negative=True))
    duration = top.get("duration", None)
    if duration is not None:
        duration = float(_number(top.where("duration"), duration, positive=True))

    lm = _Section(source, data, "landmarks")
    positions = lm.get("positions", expected="three points [[x, y], ...]")
    if not (isinstance(positions, list) and len(positions) == 3):
        raise ScenarioError(f"{lm.where('positions')}: expected three points [[x, y], ...], got {_show(positions)}")
    landmarks = tuple(_point(f"{lm.where('positions')}[{i}]", p) for i, p in enumerate(positions))
    lm.finish()

    robot = _Section(source, data, "robot")
    drive = _string(robot.where("drive"), robot.get("drive", "omniwheel"), DRIVES)
    wheel_radius = float(
        _number(robot.where("wheel_radius"), robot.get("wheel_radius", expected="a positive number (m)"), positive=True)
    )
    wheels = 3 if drive == "omniwheel" else 2
    track_width = None
    if drive == "omniwheel":
        base_radius = float(
            _number(
                robot.where("base_radius"), robot.get("base_radius", expected="a positive number (m)"), positive=True
            )
        )
        gamma = float(_number(robot.where("gamma"), robot.get("gamma", 0.0)))
    else:
        base_radius, gamma = None, 0.0
        track_width = float(
            _number(
                robot.where("track_width"),
                robot.get("track_width", expected="a positive number (m, between the wheels)"),
                positive=True,
            )
        )
    radius_error = _vector(robot.where("wheel_radius_error"), robot.get("wheel_radius_error", [0] * wheels), wheels)
    if any(e <= -1 for e in radius_error):
        raise ScenarioError(
            f"{robot.where('wheel_radius_error')}: expected relative errors above -1, got {radius_error}"
        )
    robot.finish()

    odo = _Section(source, data, "odometry")
    odometry_rate = float(_number(odo.where("rate"), odo.get("rate", expected="a positive number (Hz)"), positive=True))
    noise_gain = float(
        _number(
            odo.where("noise_gain"), odo.get("noise_gain", expected="a non-negative number (rad)"), non_negative=True
        )
    )
    noise_floor = float(
        _number(
            odo.where("noise_floor"),
            odo.get("noise_floor", expected="a non-negative number (rad^2)"),
            non_negative=True,
        )
    )
    odo.finish()

    sensor = _Section(source, data, "sensor")
    sensor_rate = float(
        _number(sensor.where("rate"), sensor.get("rate", expected="a positive number (Hz)"), positive=True)
    )
    sigma = float(
        _number(sensor.where("sigma"), sensor.get("sigma", expected="a positive number (rad)"), positive=True)
    )
    sensor_range = float(_number(sensor.where("range"), sensor.get("range", 1e9), positive=True))
    initial_angle = float(_number(sensor.where("initial_angle"), sensor.get("initial_angle", 0.0)))
    sensor.finish()
    if sensor_rate * 2 > odometry_rate:
        raise ScenarioError(
            f"{sensor.where('rate')}: expected at most half the odometry rate "
            f"({odometry_rate / 2:g} Hz), got {sensor_rate:g}"
        )

    trajectory_section = _Section(source, data, "trajectory")
    trajectory = _trajectory(trajectory_section)
    if drive == "differential" and trajectory["heading"] != "tangent":
        raise ScenarioError(
            f'{trajectory_section.where("heading")}: expected "tangent" for [robot] drive = "differential" '
            f"(it cannot move sideways), got {_show(trajectory['heading'])}"
        )

    flt = _Section(source, data, "filter")
    initial_sigma = _vector(
        flt.where("initial_sigma"), flt.get("initial_sigma", expected="a list of 3 positive numbers"), 3, positive=True
    )
    gate = flt.get("gate_probability", None)
    if gate is not None:
        gate = float(_number(flt.where("gate_probability"), gate))
        if not 0 < gate < 1:
            raise ScenarioError(f"{flt.where('gate_probability')}: expected a probability in (0, 1), got {_show(gate)}")
    filter_gain = float(_number(flt.where("noise_gain"), flt.get("noise_gain", noise_gain), non_negative=True))
    filter_floor = float(_number(flt.where("noise_floor"), flt.get("noise_floor", noise_floor), non_negative=True))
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
    )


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
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ScenarioError(f"{path}: cannot read the scenario: {error.strerror}") from None
    except UnicodeDecodeError as error:
        raise ScenarioError(f"{path}: not a UTF-8 text file (byte {error.start}): expected a TOML scenario") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{path}: not valid TOML: {' '.join(str(error).split())}") from None
    return parse_scenario(data, path)


def default_scenario():
    """The paper's setting, embedded in the package."""
    text = resources.files("anglestate.experiment").joinpath("scenarios/default.toml").read_text(encoding="utf-8")
    return parse_scenario(tomllib.loads(text), "default.toml")
