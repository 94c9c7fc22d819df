"""The localizer's configuration: one frozen tree, every default and every check here.

    LocalizerConfig
        filter: FilterConfig            [filter]
        odometry: OdometryConfig        [odometry]
        sensor: SensorConfig            [sensor]
        association: AssociationConfig  [association]
        calibration: CalibrationConfig  [calibration]
        recovery: RecoveryConfig        [recovery]
        verdict: VerdictConfig          [verdict]
        initial: InitialConfig | None   [initial] (optional: without it the localizer starts itself)

The tables and keys are those of CONFIG.toml (docs/localize.md), one dataclass per table
and one field per key, in the style of SymForce's optimizer_params.py: each field's default
and docstring at its declaration. ``LocalizerConfig.from_toml(path)`` reads a file,
``from_dict`` the same tables as a dict. A table built directly (``FilterConfig(type="pose")``)
is checked the same way. A bad key or value is one line, ConfigError:
``PATH: key table.key: expected ..., got ...``; unknown tables and keys are refused (a typo
is not a default).
"""

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from ..triangulation import MAX_ANGLE

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser as a package (a dependency there)
    import tomli as tomllib


class ConfigError(ValueError):
    """A configuration that cannot be used; the message is one line naming the key."""


def _show(value, limit=60):
    text = repr(list(value) if isinstance(value, tuple) else value)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


def _key(default, check=None, expected=None, missing=None, any_length=False):
    """A field whose value must have the default's type and pass ``check`` (else the
    error says it expected ``expected``). With ``missing`` (what the key must be) the key
    is required and the default is only its type's template. ``any_length``: a list of
    finite numbers of any length (the default's own length otherwise)."""
    metadata = {"check": check, "expected": expected, "template": default, "missing": missing, "any_length": any_length}
    if missing is not None:
        return field(metadata=metadata)
    return field(default=default, metadata=metadata)


def _converted(key, default, value, any_length=False):
    """value in the default's type: a boolean, a string, a positive integer, a finite float,
    or a tuple of as many finite floats as the default has (any number of them with
    ``any_length``); else ConfigError."""
    if isinstance(default, bool):
        if type(value) is not bool:
            raise _error(key, "true or false", value)
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise _error(key, "a string", value)
        return value
    if isinstance(default, int):
        if type(value) is not int or value < 1:
            raise _error(key, "a positive integer", value)
        return value
    if isinstance(default, float):
        if type(value) not in (int, float) or not math.isfinite(value):
            raise _error(key, "a finite number", value)
        return float(value)
    if (
        not isinstance(value, (list, tuple))
        or (len(value) != len(default) and not any_length)
        or not all(type(v) in (int, float) and math.isfinite(v) for v in value)
    ):
        raise _error(
            key, "a list of finite numbers" if any_length else f"a list of {len(default)} finite numbers", value
        )
    return tuple(float(v) for v in value)


def _error(key, expected, value):
    return ConfigError(f"key {key}: expected {expected}, got {_show(value)}")


class _Table:
    """A table of CONFIG.toml: converts and checks its fields after construction."""

    TABLE = ""

    def __post_init__(self):
        for spec in fields(self):
            key = f"{self.TABLE}.{spec.name}"
            value = _converted(key, spec.metadata["template"], getattr(self, spec.name), spec.metadata["any_length"])
            object.__setattr__(self, spec.name, value)
            check = spec.metadata.get("check")
            if check is not None and not check(value):
                raise _error(key, spec.metadata["expected"], value)

    @classmethod
    def from_dict(cls, keys):
        """The table from a dict of its keys (the others default); unknown keys refused."""
        if not isinstance(keys, dict):
            raise _error(cls.TABLE, "a table", keys)
        names = [spec.name for spec in fields(cls)]
        for key in keys:
            if key not in names:
                raise ConfigError(f"unknown key {cls.TABLE}.{key} (expected one of {', '.join(names)})")
        for spec in fields(cls):
            if spec.metadata["missing"] is not None and spec.name not in keys:
                raise ConfigError(f"key {cls.TABLE}.{spec.name}: expected {spec.metadata['missing']}, missing")
        return cls(**keys)


def _one_of(*choices):
    return _key(choices[0], lambda v: v in choices, " or ".join(f'"{c}"' for c in choices))


@dataclass(frozen=True)
class FilterConfig(_Table):
    """[filter]: the filter, its measurement model and the input's handling."""

    TABLE = "filter"

    type: str = _one_of("angular", "pose")
    """angular (AngularStateEKF) or pose (PoseEKF)."""
    backend: str = _one_of("auto", "python", "c")
    """auto (c when a C compiler builds the filters, else python), python, or c: the C
    filters through ctypes (built once, runtime/cbuild.py)."""
    bearing_sigma: float = _key(0.01, lambda v: v > 0, "a positive number (rad)")
    """rad: the bearing noise's standard deviation."""
    gate_probability: float = _key(0.99, lambda v: 0 < v < 1, "a probability in (0, 1)")
    """the χ² gate of updates and of association."""
    latency: float = _key(0.5, lambda v: v >= 0, "a non-negative number (s)")
    """s: how late a row may arrive (the event queue's window)."""
    bad_rows: str = _one_of("error", "skip")
    """error | skip: a late row, a NaN, an unknown id (raise LocalizerError, or skip and count)."""
    lost_after: int = _key(20)
    """refused detections in a row that make the track suspect ([recovery])."""
    nis_window: int = _key(30)
    """accepted detections whose mean NIS is checked against its 99.9 % χ² bound (above it:
    the track is suspect)."""


_NON_NEGATIVE = (lambda v: v >= 0, "a non-negative number")


@dataclass(frozen=True)
class OdometryConfig(_Table):
    """[odometry]: the variance of each odom row's (dx, dy, dpsi) in the body frame
    (linear in length, turn and time: runtime.localizer.interval), and its delay."""

    TABLE = "odometry"

    along: float = _key(5e-3, *_NON_NEGATIVE)
    """m² per m travelled, along the direction of travel."""
    cross: float = _key(1e-3, *_NON_NEGATIVE)
    """m² per m travelled, across it."""
    heading: float = _key(1e-2, *_NON_NEGATIVE)
    """rad² per rad turned."""
    heading_per_second: float = _key(1e-4, *_NON_NEGATIVE)
    """rad² per s."""
    delay: float = _key(0.0)
    """s added to every odom row's time (odometry that leads the motion, or a clock offset)."""
    max_speed: float = _key(10.0, lambda v: v > 0, "a positive number (m/s)")
    """m/s: an odom row moving farther than this over its interval is a bad row (bad_rows:
    an error, or skipped and counted as skipped_implausible). 10 m/s is several times what
    wheeled indoor robots and warehouse vehicles drive (1–3 m/s); a physical bound, not a fit."""
    max_turn_rate: float = _key(10.0, lambda v: v > 0, "a positive number (rad/s)")
    """rad/s: the same for the turn |dpsi| over the interval (a robot spinning at 10 rad/s
    turns 1.6 times a second)."""
    delay_search: tuple = _key((), lambda v: len(set(v)) == len(v), "distinct delays (s)", any_length=True)
    """s: candidate delays, each a whole run of the log, the one of the highest predictive
    log-likelihood kept (runtime.localizer.delay); empty: ``delay`` as it is. With
    candidates, ``delay`` must stay 0."""

    def __post_init__(self):
        super().__post_init__()
        if self.delay_search and self.delay != 0.0:
            raise ConfigError(
                f"key odometry.delay_search: expected delay = 0 beside candidates (the search sets the delay), "
                f"got delay = {self.delay!r}"
            )


@dataclass(frozen=True)
class SensorConfig(_Table):
    """[sensor]: where the sensor sits and what it can see."""

    TABLE = "sensor"

    mount: tuple = _key((0.0, 0.0, 0.0), lambda v: abs(v[2]) <= MAX_ANGLE, f"a yaw of at most {MAX_ANGLE:g} rad")
    """x, y (m), yaw (rad) of the sensor in the robot frame."""
    range: tuple = _key((0.0, 30.0), lambda v: 0 <= v[0] < v[1], "[min, max] with 0 <= min < max (m)")
    """m: the ranges at which a landmark is seen."""
    field_of_view: float = _key(2.0 * math.pi, lambda v: 0 < v <= 2 * math.pi + 1e-9, "a number in (0, 2 pi] (rad)")
    """rad, centred on the sensor's x axis."""


@dataclass(frozen=True)
class AssociationConfig(_Table):
    """[association]: the start-up (with ids, and the hypothesis search without them)."""

    TABLE = "association"

    startup_window: float = _key(10.0, lambda v: v > 0, "a positive number (s)")
    """s of detections kept for the start-up (at most 60 detections)."""
    min_inliers: int = _key(12)
    """the score a hypothesis needs to be tracked (≈ detections it explains); with ids a
    third of it (at least 4) inliers start the filter."""
    confirm: int = _key(30)
    """associated detections a tracked candidate needs to be adopted."""
    lead: float = _key(15.0, lambda v: v >= 0, "a non-negative number (nats)")
    """nats: its log-likelihood lead over every other candidate."""


@dataclass(frozen=True)
class CalibrationConfig(_Table):
    """[calibration]: odometry parameters estimated from the log with the pose, as
    calibration states of the track's filter (runtime.localizer.calibrator)."""

    TABLE = "calibration"

    model: str = _one_of("none", "speed_law")
    """none, or speed_law: commanded odometry whose driven speed is a·v·max(0, 1 − T|ω|)
    (docs/logs.md), a and T estimated."""
    scale: tuple = _key((1.0, 0.1), lambda v: v[1] > 0, "[prior mean, prior sigma > 0]")
    """the speed law's a: prior mean and standard deviation."""
    turn_factor: tuple = _key((0.0, 1.5), lambda v: v[1] > 0, "[prior mean, prior sigma > 0] (s)")
    """the speed law's T (s): prior mean and standard deviation."""
    random_walk: tuple = _key((0.0, 0.0), lambda v: v[0] >= 0 and v[1] >= 0, "two non-negative variances per second")
    """the variance each state (a, T) gains per second of odometry; 0: constants."""
    settle_sigma: float = _key(0.0, lambda v: v >= 0, "a non-negative number (m)")
    """m: the states are estimated once the track's position standard deviation is below
    this (a start metres off would teach them the wrong law); 0: from the track's start.
    Until then the odometry is taken at the current estimate."""


@dataclass(frozen=True)
class RecoveryConfig(_Table):
    """[recovery]: a suspect track is kept, and rivals run beside it and beside every young
    track; one replaces the track only with a lead of [association] ``lead`` nats after
    ``confirm`` associations (runtime.localizer.recovery)."""

    TABLE = "recovery"

    inflate: tuple = _key((0.5, 0.5, 0.2), lambda v: min(v) >= 0, "three non-negative standard deviations")
    """m, m, rad: standard deviations added in quadrature to the track's x, y, psi when it
    becomes suspect on an identified detection (without ids nothing is added: wider gates
    there make wrong associations), and to every start with ids."""
    watch: int = _key(200)
    """detections after a start or a suspicion during which rivals are sought: with ids a
    start from the window whenever one is due, without them the hypothesis search while no
    rival runs."""
    rival_lifetime: int = _key(200)
    """detections a rival runs beside the track; then it dies, unless it took over."""
    candidate_starts: bool = _key(False)
    """with ids a start from the window is a candidate of the start-up search, adopted as
    the start-up without ids adopts one; false: adopted at once."""


@dataclass(frozen=True)
class VerdictConfig(_Table):
    """[verdict]: what `anglestate localize` calls a run it did not track (exit status 3,
    docs/localize.md). Shares of the log, not of the truth: set before any run, not fitted."""

    TABLE = "verdict"

    min_tracked: float = _key(0.5, lambda v: 0 <= v <= 1, "a share in [0, 1]")
    """the share of odom rows with a pose (tracking) below which the run failed."""
    min_accepted: float = _key(0.3, lambda v: 0 <= v <= 1, "a share in [0, 1]")
    """the share of detections accepted (or associated) below which the run failed. A track
    accepts nearly all (MRCLAM run 6 with ids: 98.6 %), and without ids, where many are
    ambiguous, about half (52 %); a wrong mount that restarts the track again and again
    accepts about 10 %."""


@dataclass(frozen=True)
class InitialConfig(_Table):
    """[initial]: a known start, pose and the standard deviations of its diagonal covariance."""

    TABLE = "initial"

    pose: tuple = _key((0.0, 0.0, 0.0), missing="[x, y, psi] in an [initial] table")
    """x, y (m), psi (rad)."""
    sigma: tuple = _key(
        (0.1, 0.1, 0.05),
        lambda v: all(1e-150 < s < 1e150 for s in v),
        "three positive standard deviations in (1e-150, 1e150) (their squares, the covariance, normal floats)",
    )
    """m, m, rad."""

    def covariance(self):
        """diag(σ²) (3, 3)."""
        sigma = np.array(self.sigma)
        return np.diag(sigma * sigma)


@dataclass(frozen=True)
class LocalizerConfig:
    """The whole configuration; every table defaults, [initial] to None (start-up)."""

    filter: FilterConfig = field(default_factory=FilterConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    association: AssociationConfig = field(default_factory=AssociationConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    verdict: VerdictConfig = field(default_factory=VerdictConfig)
    initial: InitialConfig | None = None

    TABLES = {
        "filter": FilterConfig,
        "odometry": OdometryConfig,
        "sensor": SensorConfig,
        "association": AssociationConfig,
        "calibration": CalibrationConfig,
        "recovery": RecoveryConfig,
        "verdict": VerdictConfig,
        "initial": InitialConfig,
    }

    def __post_init__(self):
        for name, table in self.TABLES.items():
            value = getattr(self, name)
            if not (isinstance(value, table) or (name == "initial" and value is None)):
                raise ConfigError(f"table [{name}]: expected {table.__name__}, got {_show(value)}")
        latency = self.filter.latency
        for delay in (self.odometry.delay, *self.odometry.delay_search):
            if abs(delay) > latency:
                key = "delay_search" if self.odometry.delay_search else "delay"
                raise ConfigError(
                    f"key odometry.{key}: expected delays of at most filter.latency = {latency:g} s "
                    f"(the rows it shifts must stay inside the latency window), got {delay!r}"
                )

    @classmethod
    def from_dict(cls, data, source=None):
        """The configuration from {table: {key: value}} (TOML's shape; missing tables and
        keys default, ``"initial": None`` is no [initial]). ``source`` (a file name) starts
        every error message."""
        try:
            if not isinstance(data, dict):
                raise _error("(the top level)", "a table of tables", data)
            tables = {}
            for name, keys in data.items():
                if name not in cls.TABLES:
                    raise ConfigError(f"unknown table [{name}] (expected {', '.join(cls.TABLES)})")
                if name == "initial" and keys is None:
                    continue
                tables[name] = cls.TABLES[name].from_dict(keys)
            return cls(**tables)
        except ConfigError as error:
            if source is None:
                raise
            raise ConfigError(f"{source}: {error}") from None

    @classmethod
    def from_toml(cls, path):
        """The configuration of a CONFIG.toml file (docs/localize.md)."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{path}: no such file") from None
        except (UnicodeDecodeError, OSError) as error:
            raise ConfigError(f"{path}: cannot be read as UTF-8 text: {error}") from None
        except tomllib.TOMLDecodeError as error:
            raise ConfigError(f"{path}: not valid TOML: {str(error).splitlines()[0]}") from None
        return cls.from_dict(data, source=path)

    def to_dict(self):
        """{table: {key: value}} of every key (lists for tuples), ``initial`` None without one."""
        data = {}
        for name in self.TABLES:
            table = getattr(self, name)
            keys = None if table is None else asdict(table)
            data[name] = None if keys is None else {k: list(v) if isinstance(v, tuple) else v for k, v in keys.items()}
        return data

    def updated(self, changes):
        """A copy with {table: {key: value}} changed (``"initial": None`` drops [initial])."""
        data = self.to_dict()
        for name, keys in changes.items():
            if keys is None or data.get(name) is None or not isinstance(keys, dict):
                data[name] = keys
            else:
                data[name] = {**data[name], **keys}
        return type(self).from_dict(data)
