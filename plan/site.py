"""The site file of `anglestate plan` (issue 26, pinned): one frozen dataclass tree, its
defaults in the fields, every check in ``parse_site``.

```toml
[site]
outline = [[0, 0], [100, 0], [100, 60], [0, 60]]   # m, the floor polygon (required)
obstacles = [[[10, 5], [12, 5], [12, 50], [10, 50]]] # polygons: block sight and motion; []
grid = 0.25                                          # m, floor points where accuracy counts
paths = []               # polylines [[x, y], ...]: score their poses (heading along them) instead
headings = 8             # headings sampled per floor point (the worst counts); 1 when they cannot matter
[sensor]                 # as in localize's config, with its defaults
mount = [0.0, 0.0, 0.0]  # x, y (m), yaw (rad) of the laser in the robot frame
range = [0.0, 30.0]      # m, [min, max] (or the max alone)
field_of_view = 6.283185307   # rad, centred on the sensor's x axis
bearing_sigma = 0.01     # rad
[candidates]
spacing = 1.0            # m, along the outline and every obstacle edge
fixed = []               # reflectors already mounted, [[x, y], ...]
[goal]
reflectors = 30          # how many to place; or
max_sigma = 0.01         # m: as few as reach it (give one of the two)
percentile = 100         # 100: the worst floor point; 95: the 95th percentile
[validation]
path = [[x, y], ...]     # the simulator's path; default the first of [site] paths, else
                         # the longest straight run along a row of the floor grid
speed = 1.0              # m/s
runs = 4                 # seeded Monte Carlo runs
```

Errors are ``SiteError`` (experiment.toml_tables' TableError, as a scenario file's): one line naming the file,
the key and what was expected.
"""

import dataclasses
import math
from importlib import resources
from pathlib import Path

import numpy as np

from ..experiment.toml_tables import Section, TableError, number, parse_toml, point, range_limits, read_toml, show
from . import geometry

SiteError = TableError
EMBEDDED = ("warehouse",)
"""The sites embedded in the package (plan/sites/<name>.toml)."""

FULL_CIRCLE = 2 * math.pi
CIRCLE_SLACK = 1e-6
"""rad: a field of view within this of 2π is all round (localize's 6.283185307 is)."""

MAX_FLOOR_POINTS = 4_000_000
"""Most floor points a grid may give (each holds its information per heading)."""


@dataclasses.dataclass(frozen=True)
class Floor:
    """[site]: where the robot drives and where accuracy counts."""

    outline: tuple  # ((x, y), ...) m
    obstacles: tuple = ()  # (polygon, ...)
    grid: float = 0.25  # m
    paths: tuple = ()  # (polyline, ...)
    headings: int = 8


@dataclasses.dataclass(frozen=True)
class Sensor:
    """[sensor]: the laser, as localize's config describes it (and with its defaults)."""

    mount: tuple = (0.0, 0.0, 0.0)  # x, y (m), yaw (rad)
    range: tuple = (0.0, 30.0)  # m, (min, max)
    field_of_view: float = FULL_CIRCLE  # rad
    bearing_sigma: float = 0.01  # rad

    @property
    def all_round(self):
        return self.field_of_view >= FULL_CIRCLE - CIRCLE_SLACK


@dataclasses.dataclass(frozen=True)
class Candidates:
    """[candidates]: where reflectors may go."""

    spacing: float = 1.0  # m
    fixed: tuple = ()  # ((x, y), ...) already mounted


@dataclasses.dataclass(frozen=True)
class Goal:
    """[goal]: how many reflectors (or the σ to reach with as few as possible), and which
    floor points count."""

    reflectors: int | None = 30
    max_sigma: float | None = None  # m
    percentile: float = 100.0


@dataclasses.dataclass(frozen=True)
class Validation:
    """[validation]: the simulated drive along a path with the planned layout."""

    path: tuple | None = None  # ((x, y), ...); None: the default path (see the module doc)
    speed: float = 1.0  # m/s
    runs: int = 4


@dataclasses.dataclass(frozen=True)
class Site:
    name: str
    floor: Floor
    sensor: Sensor = Sensor()
    candidates: Candidates = Candidates()
    goal: Goal = Goal()
    validation: Validation = Validation()
    source: str = "<site>"

    @property
    def heading_free(self):
        """True when the heading cannot change what is seen nor how (all round, the laser at
        the robot's centre): one heading per floor point is then exact."""
        return self.sensor.all_round and self.sensor.mount[0] == 0.0 and self.sensor.mount[1] == 0.0


def _points(where, value, minimum, what):
    if not (isinstance(value, list) and len(value) >= minimum):
        raise SiteError(f"{where}: expected {what}, got {show(value)}")
    return tuple(point(f"{where}[{i}]", p) for i, p in enumerate(value))


def _polygon(where, value):
    points = _points(where, value, 3, "a polygon of at least three points [[x, y], ...] (m)")
    array = np.array(points)
    crossing = geometry.first_self_crossing(array)
    if crossing is not None:
        i, j = crossing
        raise SiteError(f"{where}: expected a simple polygon, but its edges {i} and {j} cross or touch")
    if abs(geometry.signed_area(array)) <= 1e-12 * max(1.0, float(np.abs(array).max())) ** 2:
        raise SiteError(f"{where}: expected a polygon of non-zero area, got {show(value)}")
    return points


def _polyline(where, value):
    points = _points(where, value, 2, "a polyline of at least two points [[x, y], ...] (m)")
    for i in range(1, len(points)):
        if points[i] == points[i - 1]:
            raise SiteError(f"{where}[{i}]: expected a point other than the one before it, got {show(value[i])}")
    return points


def _integer(where, value, low, high):
    value = number(where, value, integer=True)
    if not low <= value <= high:
        raise SiteError(f"{where}: expected an integer from {low} to {high}, got {show(value)}")
    return int(value)


def _on_floor(where, polyline, outline, obstacles, grid):
    """Refuse a polyline that leaves the floor (sampled every grid / 4 along it)."""
    for i in range(1, len(polyline)):
        a, b = np.array(polyline[i - 1]), np.array(polyline[i])
        count = max(2, int(np.ceil(np.hypot(*(b - a)) / (grid / 4))) + 1)
        samples = a + np.linspace(0.0, 1.0, count)[:, None] * (b - a)
        off = ~geometry.free(samples, outline, obstacles)
        if off.any():
            x, y = samples[np.flatnonzero(off)[0]]
            raise SiteError(f"{where}: the segment from point {i - 1} to {i} leaves the floor at ({x:.3g}, {y:.3g})")


def _floor(section):
    outline = _polygon(section.where("outline"), section.get("outline", expected="a polygon [[x, y], ...] (m)"))
    raw = section.get("obstacles", [])
    if not isinstance(raw, list):
        raise SiteError(f"{section.where('obstacles')}: expected a list of polygons, got {show(raw)}")
    obstacles = tuple(_polygon(f"{section.where('obstacles')}[{i}]", p) for i, p in enumerate(raw))
    grid = float(number(section.where("grid"), section.get("grid", Floor.grid), positive=True))
    array = np.array(outline)
    extent = array.max(axis=0) - array.min(axis=0)
    cells = float(np.prod(np.maximum(1.0, np.floor(extent / grid))))
    if cells > MAX_FLOOR_POINTS:
        raise SiteError(
            f"{section.where('grid')}: a {grid:g} m grid over the outline's {extent[0]:g} x {extent[1]:g} m "
            f"gives {cells:.3g} points, more than {MAX_FLOOR_POINTS:,}; expected a coarser grid"
        )
    ccw_outline = geometry.counter_clockwise(array)
    ccw_obstacles = [geometry.counter_clockwise(o) for o in obstacles]
    raw = section.get("paths", [])
    if not isinstance(raw, list):
        raise SiteError(f"{section.where('paths')}: expected a list of polylines, got {show(raw)}")
    paths = tuple(_polyline(f"{section.where('paths')}[{i}]", p) for i, p in enumerate(raw))
    for i, path in enumerate(paths):
        _on_floor(f"{section.where('paths')}[{i}]", path, ccw_outline, ccw_obstacles, grid)
    headings = _integer(section.where("headings"), section.get("headings", Floor.headings), 1, 360)
    section.finish()
    return Floor(outline, obstacles, grid, paths, headings), ccw_outline, ccw_obstacles


def _sensor(section):
    defaults = Sensor()
    mount = section.get("mount", list(defaults.mount))
    if not (isinstance(mount, list) and len(mount) == 3):
        raise SiteError(f"{section.where('mount')}: expected [x, y, yaw] (m, m, rad), got {show(mount)}")
    mount = tuple(float(number(f"{section.where('mount')}[{i}]", v)) for i, v in enumerate(mount))
    if abs(mount[2]) > math.pi:
        raise SiteError(f"{section.where('mount')}[2]: expected a yaw in [-pi, pi] rad, got {show(mount[2])}")
    low, high = range_limits(section, list(defaults.range))
    fov = float(number(section.where("field_of_view"), section.get("field_of_view", defaults.field_of_view)))
    if not 0 < fov <= FULL_CIRCLE + CIRCLE_SLACK:
        raise SiteError(
            f"{section.where('field_of_view')}: expected an angle in (0, 2 pi] rad (2 pi = all round), got {show(fov)}"
        )
    sigma = float(
        number(section.where("bearing_sigma"), section.get("bearing_sigma", defaults.bearing_sigma), positive=True)
    )
    section.finish()
    return Sensor(mount, (low, high), min(fov, FULL_CIRCLE), sigma)


def _boundary_distance(point, polygons):
    best = math.inf
    for polygon in polygons:
        a, b = geometry.edges(polygon)
        d = b - a
        t = np.clip(np.einsum("ij,ij->i", point - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
        best = min(best, float(np.min(np.hypot(*(a + t[:, None] * d - point).T))))
    return best


def _candidates(section, outline, obstacles):
    spacing = float(number(section.where("spacing"), section.get("spacing", Candidates.spacing), positive=True))
    fixed = _points(section.where("fixed"), section.get("fixed", []), 0, "a list of points [[x, y], ...] (m)")
    scale = float(np.abs(outline).max())
    for i, reflector in enumerate(fixed):
        where = f"{section.where('fixed')}[{i}]"
        if reflector in fixed[:i]:
            raise SiteError(f"{where}: expected distinct reflectors, got {show(list(reflector))} twice")
        p = np.array(reflector)
        on_floor = bool(geometry.free(p[None], outline, obstacles)[0])
        if not on_floor and _boundary_distance(p, [outline, *obstacles]) > 1e-9 * max(1.0, scale):
            raise SiteError(f"{where}: expected a point on the floor or on a wall or obstacle edge, got {reflector}")
    section.finish()
    return Candidates(spacing, fixed)


def _goal(section):
    has_count, has_sigma = "reflectors" in section.data, "max_sigma" in section.data
    if has_count and has_sigma:
        raise SiteError(
            f"{section.where('max_sigma')}: expected either reflectors (how many) or max_sigma (m), not both"
        )
    reflectors, max_sigma = Goal.reflectors, None
    if has_sigma:
        reflectors = None
        max_sigma = float(number(section.where("max_sigma"), section.get("max_sigma"), positive=True))
    else:
        reflectors = _integer(section.where("reflectors"), section.get("reflectors", reflectors), 1, 100_000)
    percentile = float(number(section.where("percentile"), section.get("percentile", Goal.percentile), positive=True))
    if percentile > 100:
        raise SiteError(f"{section.where('percentile')}: expected a percentile in (0, 100], got {show(percentile)}")
    section.finish()
    return Goal(reflectors, max_sigma, percentile)


def _validation(section, floor, outline, obstacles):
    path = section.get("path", None)
    if path is not None:
        path = _polyline(section.where("path"), path)
        _on_floor(section.where("path"), path, outline, obstacles, floor.grid)
    speed = float(number(section.where("speed"), section.get("speed", Validation.speed), positive=True))
    runs = _integer(section.where("runs"), section.get("runs", Validation.runs), 1, 10_000)
    section.finish()
    return Validation(path, speed, runs)


def _optional(source, data, name):
    if name not in data:
        data = {**data, name: {}}
    return Section(source, data, name)


def parse_site(data, source, name=None):
    """A Site from parsed TOML data; ``source`` names the file in errors."""
    top = Section(source, data, None)
    name = top.get("name", name or Path(str(source)).stem)
    if not isinstance(name, str):
        raise SiteError(f"{top.where('name')}: expected a string, got {show(name)}")
    floor, outline, obstacles = _floor(Section(source, data, "site"))
    sensor = _sensor(_optional(source, data, "sensor"))
    candidates = _candidates(_optional(source, data, "candidates"), outline, obstacles)
    goal = _goal(_optional(source, data, "goal"))
    validation = _validation(_optional(source, data, "validation"), floor, outline, obstacles)
    top.finish(allowed_tables=("site", "sensor", "candidates", "goal", "validation"))
    return Site(name, floor, sensor, candidates, goal, validation, str(source))


def load_site(path):
    """Read and validate a site TOML file (SiteError on any problem)."""
    return parse_site(read_toml(path, "site file"), Path(path))


def embedded_site(name):
    """One of the sites embedded in the package (EMBEDDED), by name."""
    if name not in EMBEDDED:
        raise SiteError(f"no embedded site {show(name)}: expected one of {', '.join(EMBEDDED)}")
    text = resources.files("anglestate.plan").joinpath(f"sites/{name}.toml").read_text(encoding="utf-8")
    return site_from_text(text, f"{name}.toml", name)


def site_from_text(text, source, name=None):
    """A Site from the text of a site file (TOML assumed valid: an embedded or a test site)."""
    return parse_site(parse_toml(text), source, name)
