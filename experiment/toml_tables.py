"""Readers of the project's TOML files (the scenarios of experiment.scenario, the sites of
plan.site): one table at a time, every key checked, each problem one line naming the file,
the key and what was expected (TableError; keys and values shown escaped, long values cut,
so the line stays one)."""

import dataclasses
import math
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib


class TableError(ValueError):
    """A TOML file that cannot be used; the message is one line."""


def show(value, limit=80):
    """repr of a value for a one-line message: escaped, and cut when long."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


def key_name(key):
    """A key as written in a message: bare when printable, else escaped."""
    return key if isinstance(key, str) and key.isprintable() and key.strip() == key and key else repr(key)


def number(where, value, *, positive=False, non_negative=False, integer=False):
    """``value`` when it is a finite number (an int with ``integer``; > 0, >= 0 with
    ``positive``, ``non_negative``), else TableError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TableError(f"{where}: expected a number, got {show(value)}")
    if integer and not isinstance(value, int):
        raise TableError(f"{where}: expected an integer, got {show(value)}")
    try:
        finite = math.isfinite(value) and (integer or math.isfinite(float(value)))
    except OverflowError:  # an integer beyond the float range
        finite = False
    if not finite:
        raise TableError(f"{where}: expected a finite number, got {show(value)}")
    if positive and not value > 0:
        raise TableError(f"{where}: expected a positive number, got {show(value)}")
    if non_negative and value < 0:
        raise TableError(f"{where}: expected a non-negative number, got {show(value)}")
    return value


def point(where, value):
    """(x, y) floats from [x, y]."""
    if not (isinstance(value, list) and len(value) == 2):
        raise TableError(f"{where}: expected a point [x, y], got {show(value)}")
    return tuple(float(number(f"{where}[{i}]", v)) for i, v in enumerate(value))


def vector(where, value, length, **checks):
    """A tuple of ``length`` floats from a list, each checked as ``number(**checks)``."""
    if not (isinstance(value, list) and len(value) == length):
        raise TableError(f"{where}: expected a list of {length} numbers, got {show(value)}")
    return tuple(float(number(f"{where}[{i}]", v, **checks)) for i, v in enumerate(value))


def string(where, value, choices=None):
    """``value`` when it is a string (one of ``choices`` when given)."""
    if not isinstance(value, str):
        raise TableError(f"{where}: expected a string, got {show(value)}")
    if choices and value not in choices:
        raise TableError(f"{where}: expected one of {', '.join(choices)}, got {show(value)}")
    return value


class Section:
    """Reads the keys of one table, then refuses whatever is left over."""

    def __init__(self, source, data, name):
        self.source, self.name = source, name
        if name is None:
            self.data = data
        else:
            if name not in data:
                raise TableError(f"{source}: [{name}]: missing table")
            if not isinstance(data[name], dict):
                raise TableError(f"{source}: [{name}]: expected a table, got {show(data[name])}")
            self.data = data[name]
        self.used = set()

    def where(self, key):
        key = key_name(key)
        return f"{self.source}: {key}" if self.name is None else f"{self.source}: [{self.name}] {key}"

    def get(self, key, default=dataclasses.MISSING, expected=None):
        self.used.add(key)
        if key not in self.data:
            if default is dataclasses.MISSING:
                raise TableError(f"{self.where(key)}: missing key" + (f", expected {expected}" if expected else ""))
            return default
        return self.data[key]

    def finish(self, allowed_tables=()):
        unknown = sorted(set(self.data) - self.used - set(allowed_tables))
        if unknown:
            known = sorted(self.used | set(allowed_tables))
            raise TableError(f"{self.where(unknown[0])}: unknown key (expected one of: {', '.join(known)})")


def range_limits(sensor, default=1e9):
    """(min, max) from [sensor] range: a number (the max, min 0) or [min, max]; default no
    limit (the site file of `anglestate plan` gives its own)."""
    value = sensor.get("range", default)
    where = sensor.where("range")
    if isinstance(value, list):
        if len(value) != 2:
            raise TableError(f"{where}: expected a number (m, the maximum) or [min, max], got {show(value)}")
        low = float(number(f"{where}[0]", value[0], non_negative=True))
        high = float(number(f"{where}[1]", value[1], positive=True))
        if not low < high:
            raise TableError(f"{where}: expected min < max, got {show(value)}")
        return low, high
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TableError(f"{where}: expected a number (m, the maximum) or [min, max], got {show(value)}")
    return 0.0, float(number(where, value, positive=True))


def read_toml(path, what):
    """The parsed TOML of a file, or TableError in one line naming the file and ``what``
    it should be ("scenario", "site file")."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise TableError(f"{path}: cannot read the {what}: {error.strerror}") from None
    except UnicodeDecodeError as error:
        raise TableError(f"{path}: not a UTF-8 text file (byte {error.start}): expected a TOML {what}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise TableError(f"{path}: not valid TOML: {' '.join(str(error).split())}") from None


def parse_toml(text):
    """The parsed TOML of a text known to be valid (a file embedded in the package)."""
    return tomllib.loads(text)
