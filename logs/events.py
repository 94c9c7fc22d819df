"""The files of `anglestate localize` (issue #13, pinned): readers and writers.

``LANDMARKS.csv``  rows ``id,x,y`` (integer id, metres).
``EVENTS.csv``     rows ``t,odom,dx,dy,dpsi`` (s; the robot's body-frame displacement since
                   the previous odom row, in the robot frame at that row's start, m and rad)
                   and ``t,bearing,ID,bearing`` (rad, sensor frame; ID empty for an
                   unidentified reflector). Extensions: a fifth column on a bearing row is
                   a range (m, read and kept, ignored by the localizer), and
                   ``t,twist,v,omega`` is the displacement of a constant twist (v m/s forward,
                   omega rad/s) held since the previous odom or twist row, turned into an odom
                   row on reading (the exact arc).
``TRUTH.csv``      rows ``t,x,y,psi``.

Every file: comma separated, an optional header row (a first row whose first field is not
a number), numbers in ASCII decimal only (``-1.5``, ``.5``, ``2e-3``, ``nan``, ``inf``: not
``1_0``, other scripts' digits, hexadecimal or full-width forms, which Python's ``float``
would take), ``#`` comments (a line starting with ``#``, or the rest of a line after ``#``)
and blank lines ignored. Rows of EVENTS.csv need not be in time order (the localizer's
latency window).

Row types (runtime.localizer.rows: what ``read_events`` returns and ``write_events`` takes):

    OdomRow(t, dx, dy, dpsi, line=0)
    BearingRow(t, landmark, bearing, range=None, line=0)   # landmark: int id or None

``write_events`` also takes plain tuples in the CSV's column order:
``(t, "odom", dx, dy, dpsi)`` and ``(t, "bearing", id_or_None, bearing[, range])``.
Floats are written with ``repr`` (the shortest text that reads back to the same double),
so a written log reads back bit for bit.

Errors: ``LogFormatError`` (a ValueError) with one line naming the file, the row (its line
number), what was expected and what was found. CONFIG.toml is read by
runtime.localizer.config (LocalizerConfig.from_toml).
"""

import array
import csv
import itertools
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..generated.py.pose_filter import ODOMETRY_ROW
from ..runtime import se2
from ..runtime.localizer.rows import BearingRow, OdomRow, OdomRun
from . import trajectory_text
from .row_blocks import decode


class LogFormatError(ValueError):
    """A file that cannot be used; the message is one line: FILE:LINE: what is wrong."""


def _show(value, limit=60):
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


def _fmt(value):
    """A float as the shortest text that reads back to the same double."""
    value = float(value)
    if value == 0.0:
        return "0.0" if math.copysign(1.0, value) > 0 else "-0.0"
    return repr(value)


# --------------------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------------------


def write_landmarks(path, ids, xy):
    """LANDMARKS.csv with a header ``id,x,y``: ids (n,) integers, xy (n, 2) metres."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    ids = list(ids)
    if len(ids) != len(xy):
        raise ValueError(f"write_landmarks: {len(ids)} ids for {len(xy)} positions")
    lines = ["id,x,y"] + [f"{int(i)},{_fmt(x)},{_fmt(y)}" for i, (x, y) in zip(ids, xy.tolist())]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _event_line(row):
    if isinstance(row, OdomRow):
        return f"{_fmt(row.t)},odom,{_fmt(row.dx)},{_fmt(row.dy)},{_fmt(row.dpsi)}"
    if isinstance(row, BearingRow):
        t, landmark, bearing, rng = row.t, row.landmark, row.bearing, row.range
    else:
        t, kind, *rest = row
        if kind == "odom":
            dx, dy, dpsi = rest
            return f"{_fmt(t)},odom,{_fmt(dx)},{_fmt(dy)},{_fmt(dpsi)}"
        if kind != "bearing":
            raise ValueError(f"write_events: a row kind must be 'odom' or 'bearing', got {_show(kind)}")
        landmark, bearing, *extra = rest
        rng = extra[0] if extra else None
    ident = "" if landmark is None else str(int(landmark))
    text = f"{_fmt(t)},bearing,{ident},{_fmt(bearing)}"
    return text if rng is None else f"{text},{_fmt(rng)}"


def write_events(path, rows, comments=(), header=False):
    """EVENTS.csv from OdomRow / BearingRow (or tuples in column order), in the order given;
    ``comments`` are written first, each line as ``# text``; header=True adds a header row."""
    lines = [f"# {line}" for text in comments for line in str(text).splitlines()]
    lines += ["t,kind,a,b,c"] if header else []
    lines += [_event_line(row) for row in rows]
    Path(path).write_text("\n".join(lines) + ("\n" if lines else ""), encoding="utf-8")


def write_truth(path, t, poses):
    """TRUTH.csv with a header ``t,x,y,psi``: t (n,) s, poses (n, 3) (x, y m, psi rad)."""
    t = np.asarray(t, dtype=float).reshape(-1)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(t) != len(poses):
        raise ValueError(f"write_truth: {len(t)} times for {len(poses)} poses")
    lines = ["t,x,y,psi"] + [
        f"{_fmt(s)},{_fmt(x)},{_fmt(y)},{_fmt(p)}" for s, (x, y, p) in zip(t.tolist(), poses.tolist())
    ]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


TRAJECTORY_HEADER = trajectory_text.HEADER
"""trajectory.csv's columns: the pose, the upper triangle of its covariance (row-major),
and the localizer's state ("tracking", "lost" before a pose is known or after a loss)."""


def write_trajectory(path, rows):
    """trajectory.csv (and `localize --smooth`'s smoothed.csv, the same columns): rows (t,
    pose (3,), covariance (3, 3), mode), one per odom row; a pose not known yet is written
    as empty fields (nan)."""
    with TrajectoryWriter(path) as writer:
        for row in rows:
            writer.write(*row)


_FIELDS = trajectory_text.FIELDS  # t, the pose, the covariance's upper triangle
_formatted = trajectory_text.formatted


class TrajectoryWriter:
    """trajectory.csv written as it goes (``write(t, pose, covariance, mode)``, as
    ``write_trajectory``'s rows, ``write_floats`` or ``write_rows``), for a trajectory never
    held whole: rows held as floats (an array), formatted and written ``chunk`` at a time
    (``_formatted``; bounded memory). With ``worker`` the formatting and writing is done by
    a second process (logs.trajectory_text, the same text) while this one goes on; ``close``
    waits for it and raises OSError with its message if it failed. A context manager."""

    def __init__(self, path, chunk=16384, worker=False):
        self._path = Path(path)
        self._chunk = chunk
        self._values, self._modes = array.array("d"), []
        self._handle = self._worker = None
        if worker and sys.executable:
            command = [sys.executable, "-m", "anglestate.logs.trajectory_text", str(path)]
            try:
                self._worker = subprocess.Popen(command, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
            except OSError:
                self._worker = None  # no second process here: formatted in this one
            else:
                _widen(self._worker.stdin)
        if self._worker is None:
            self._handle = open(path, "w", encoding="utf-8", newline="")  # noqa: SIM115 (closed by close)
            self._handle.write(",".join(TRAJECTORY_HEADER) + "\n")

    def write(self, t, pose, cov, mode):
        """A row of pose (3,) and covariance (3, 3) (None: a pose not known yet)."""
        if pose is None:
            self.write_floats(t, None, None, mode)
        else:
            self.write_floats(t, np.asarray(pose, dtype=float).ravel(), np.asarray(cov, dtype=float).ravel(), mode)

    def write_floats(self, t, pose, cov, mode):
        """A row of pose 3 floats and covariance 9 (row-major; the upper triangle is
        written), as a filter's pose_and_covariance_floats gives them (None: not known yet)."""
        values = self._values
        values.append(t)
        if pose is None:
            values.extend(_NAN15)
        else:
            values.extend(pose)
            values.extend(cov)
            values.extend(_ZERO3)
        self._modes.append(mode)
        if len(self._modes) >= self._chunk:
            self.flush()

    def write_rows(self, states, count, stride, mode):
        """``count`` rows of one mode at once: states ``stride`` (_HELD) floats a row, its
        time, the pose (3), its covariance (9, row-major) and 3 more, as a pose filter's
        predict_odometry gives them (runtime.localizer.Recorder.rows)."""
        if stride != _HELD:
            raise ValueError(f"write_rows takes rows of {_HELD} floats, got a stride of {stride}")
        self._values.extend(states[: _HELD * count])
        self._modes.extend([mode] * count)
        if len(self._modes) >= self._chunk:
            self.flush()

    def flush(self):
        """Format and write the rows held (or hand them to the worker)."""
        held, modes = self._values, self._modes
        self._values, self._modes = array.array("d"), []
        values = np.frombuffer(held, dtype=float).reshape(-1, _HELD)[:, _WRITTEN].ravel()  # t, pose, upper triangle
        if self._worker is None:
            self._handle.write(_formatted(values, modes))
            return
        text = "\n".join(modes).encode("ascii")
        try:
            self._worker.stdin.write(trajectory_text.BLOCK.pack(len(modes), len(text)) + values.tobytes() + text)
        except BrokenPipeError:  # the worker stopped: its message
            self._wait()

    def _wait(self):
        """Close the worker's input and wait for it; OSError with its message if it failed."""
        worker, self._worker = self._worker, None
        self._handle = _CLOSED
        try:
            worker.stdin.close()
        except BrokenPipeError:
            pass
        failure = _finished(worker, f"{self._path}: not written")
        if failure is not None:
            raise failure

    def close(self):
        if self._handle is _CLOSED:
            return
        try:
            self.flush()
        finally:
            if self._worker is not None:
                self._wait()
            elif self._handle is not _CLOSED:
                self._handle.close()
                self._handle = _CLOSED

    def __enter__(self):
        return self

    def __exit__(self, *error):
        self.close()
        return False


_CLOSED = object()  # a closed TrajectoryWriter's handle
_HELD = ODOMETRY_ROW  # the floats a row is held as: t, pose, covariance (9), 3 more (predict_odometry's row)
_WRITTEN = [0, 1, 2, 3, 4, 5, 6, 8, 9, 12]  # t, the pose, the covariance's upper triangle
_NAN15 = (math.nan,) * (_HELD - 1)
_ZERO3 = (0.0,) * 3


def read_trajectory(path):
    """(t (n,), poses (n, 3), covariances (n, 3, 3), modes [str]) of a trajectory.csv."""
    rows = _rows(path)
    header = None
    t, poses, covs, modes = [], [], [], []
    for _line, fields in rows:
        if header is None and fields and not _is_number(fields[0]):
            header = fields
            continue
        values = [decimal(f) for f in fields[:10]]
        t.append(values[0])
        poses.append(values[1:4])
        xx, xy, xp, yy, yp, pp = values[4:10]
        covs.append([[xx, xy, xp], [xy, yy, yp], [xp, yp, pp]])
        modes.append(fields[10] if len(fields) > 10 else "")
    return np.array(t), np.array(poses).reshape(-1, 3), np.array(covs).reshape(-1, 3, 3), modes


def write_summary(path, summary):
    """summary.json: a dict, NaN and infinities written as null (strict JSON)."""

    def clean(value):
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {str(k): clean(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v) for v in value]
        if isinstance(value, np.generic):
            return clean(value.item())
        return value

    Path(path).write_text(json.dumps(clean(summary), indent=2) + "\n", encoding="utf-8")


# --------------------------------------------------------------------------------------
# Readers
# --------------------------------------------------------------------------------------


def _open(path):
    """The file opened for reading bytes, or LogFormatError saying why not."""
    try:
        return open(path, "rb")  # noqa: SIM115 (the caller closes it)
    except FileNotFoundError:
        raise LogFormatError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise LogFormatError(f"{path}: is a folder, expected a CSV file") from None
    except OSError as error:
        raise LogFormatError(f"{path}: cannot be read: {error.strerror or error}") from None


def _fields(path, number, raw):
    """The stripped fields of line ``number`` (bytes), or None for a comment or a blank line."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise LogFormatError(f"{path}:{number}: not UTF-8 text (byte {error.start} of the line)") from None
    content = text.split("#", 1)[0].strip()
    if not content:
        return None
    parts = next(csv.reader([content])) if '"' in content else content.split(",")
    return [f.strip() for f in parts]


def _lines(path):
    """(line number, [fields]) of a CSV, one line at a time (the file is never held whole):
    comments and blank lines dropped, fields stripped."""
    path = Path(path)
    with _open(path) as handle:
        for number, raw in enumerate(handle, 1):
            fields = _fields(path, number, raw)
            if fields is not None:
                yield number, fields


def _rows(path):
    """[(line number, [fields])] of a CSV (``_lines``, all of them)."""
    return list(_lines(path))


_DECIMAL = re.compile(r"[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|nan|inf|infinity)", re.IGNORECASE)
"""A number of these files: ASCII decimal (or nan / inf), nothing else float() accepts."""


def decimal(text):
    """float(text) for an ASCII decimal number (``_DECIMAL``); ValueError otherwise."""
    if _DECIMAL.fullmatch(text) is None:
        raise ValueError(f"not an ASCII decimal number: {text!r}")
    return float(text)


def _not_decimal(text):
    """A note for a text Python's float() reads but these files refuse ('1_0', '١٠')."""
    try:
        float(text)
    except ValueError:
        return ""
    return " (not an ASCII decimal number)"


def _is_number(text):
    return _DECIMAL.fullmatch(text) is not None


def _number(path, line, fields, k, what, finite=True):
    try:
        text = fields[k]
    except IndexError:
        raise LogFormatError(f"{path}:{line}: expected {what} in column {k + 1}, the row has {len(fields)}") from None
    try:
        value = decimal(text)
    except ValueError:
        raise LogFormatError(
            f"{path}:{line}: expected {what} in column {k + 1}, got {_show(text)}{_not_decimal(text)}"
        ) from None
    if finite and not math.isfinite(value):
        raise LogFormatError(f"{path}:{line}: expected a finite {what} in column {k + 1}, got {_show(text)}")
    return value


def _identifier(path, line, text, column):
    try:
        value = decimal(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value == math.floor(value) and abs(value) < 2.0**53):
        raise LogFormatError(
            f"{path}:{line}: expected an integer landmark id (or nothing) in column {column}, "
            f"got {_show(text)}{_not_decimal(text)}"
        )
    return int(value)


def _header(path, line, fields, header_first):
    """Whether a first row is the header (its first field not a number: it must start with
    ``header_first``)."""
    if _is_number(fields[0]):
        return False
    if fields[0].lower() != header_first:
        raise LogFormatError(
            f"{path}:{line}: expected a number (or a header row starting {header_first!r}) "
            f"in column 1, got {_show(fields[0])}"
        )
    return True


def _data_rows(path, header_first):
    """``_lines`` without the optional header row (``_header``)."""
    lines = _lines(path)
    for line, fields in lines:
        if not _header(path, line, fields, header_first):
            yield line, fields
        break
    yield from lines


def read_landmarks(path):
    """(ids [int], xy (n, 2)) of LANDMARKS.csv; duplicate ids and fewer than 3 refused."""
    ids, xy, seen = [], [], {}
    for line, fields in _data_rows(path, "id"):
        if len(fields) != 3:
            raise LogFormatError(f"{path}:{line}: expected 3 columns id,x,y, got {len(fields)}")
        identifier = _identifier(path, line, fields[0], 1)
        if identifier in seen:
            raise LogFormatError(f"{path}:{line}: landmark id {identifier} again (first on line {seen[identifier]})")
        seen[identifier] = line
        ids.append(identifier)
        xy.append((_number(path, line, fields, 1, "x (m)"), _number(path, line, fields, 2, "y (m)")))
    if len(ids) < 3:
        raise LogFormatError(f"{path}: expected at least 3 landmarks, got {len(ids)}")
    return ids, np.array(xy, dtype=float)


def read_truth(path):
    """(t (n,), poses (n, 3)) of TRUTH.csv, sorted by time."""
    t, poses = [], []
    for line, fields in _data_rows(path, "t"):
        if len(fields) != 4:
            raise LogFormatError(f"{path}:{line}: expected 4 columns t,x,y,psi, got {len(fields)}")
        t.append(_number(path, line, fields, 0, "a time t (s)"))
        poses.append([_number(path, line, fields, k, what) for k, what in ((1, "x (m)"), (2, "y (m)"), (3, "psi"))])
    if not t:
        raise LogFormatError(f"{path}: expected rows t,x,y,psi, found none")
    t = np.array(t)
    order = np.argsort(t, kind="stable")
    return t[order], np.array(poses, dtype=float)[order]


def arc(v, omega, dt):
    """The body-frame displacement (dx, dy, dpsi) after moving with forward speed v and turn
    rate omega for dt: the exact arc, runtime.se2.exp((v·dt, 0, ω·dt)) (the generated
    twist_displacement: dx = s·sinc θ, dy = s·(θ/2)·sinc²(θ/2), exact at θ = 0). A zero is
    +0.0, never −0.0."""
    dx, dy, dpsi = se2.exp_floats(v * dt, 0.0, omega * dt)
    return dx + 0.0, dy + 0.0, dpsi + 0.0


def read_events(path, *, finite=False):
    """[OdomRow | BearingRow] of EVENTS.csv, in file order (not sorted): ``iter_events``'s.

    Malformed rows raise LogFormatError naming the line. Non-finite numbers (``nan``) are
    kept as NaN when ``finite`` is False (the localizer names the row and counts or refuses
    it, as configured), refused here when True."""
    return list(iter_events(path, finite=finite))


def count_lines(path):
    """The number of lines of a file (an upper bound of its rows, for a progress bar); 0
    when it cannot be read (the reader then says why)."""
    try:
        with open(path, "rb") as handle:
            return sum(block.count(b"\n") for block in iter(lambda: handle.read(1 << 20), b""))
    except OSError:
        return 0


def iter_events(path, *, finite=False, chunk=16384, runs=False, worker=False):
    """The rows of ``read_events``, one at a time, parsed ``chunk`` lines at a time (a burst
    of parsing between bursts of localizing is faster than one row between each): memory
    independent of the log's length. With ``runs`` consecutive odom rows that read plainly
    come as one OdomRun (the localizer's add_odometry_run) in place of their OdomRows. An
    error in a row is raised once the rows before it have been taken. With ``worker`` the
    file is read by a second process (logs.event_reader) while this one takes the rows: the
    same rows and errors (read here when no second process can be started)."""
    if worker and sys.executable:
        flags = ("1" if finite else "0", "1" if runs else "0")
        command = [sys.executable, "-m", "anglestate.logs.event_reader", str(path), str(chunk), *flags]
        try:
            process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        except OSError:
            process = None
        if process is not None:
            _widen(process.stdout)
            yield from _from_reader(process)
            return
    path = Path(path)
    with _open(path) as handle:
        reader = _EventReader(path, finite)
        while True:
            lines = list(itertools.islice(handle, chunk))
            if not lines:
                return
            rows = []
            try:
                reader.block(lines, rows, runs)
            except LogFormatError:
                yield from rows
                raise
            yield from rows


def _widen(pipe):
    """A pipe's buffer made as large as the system allows (up to 1 MiB): the processes on
    either side wait for each other less often."""
    try:
        import fcntl

        fcntl.fcntl(pipe.fileno(), fcntl.F_SETPIPE_SZ, 1 << 20)
    except (ImportError, AttributeError, OSError):
        pass  # not Linux, or above the system's limit: the default buffer


def _finished(process, what):
    """Wait for a second process (its stdin or stdout closed, its stderr read first): None
    when it exited with status 0, else OSError with the last line it wrote to stderr, or
    ``what`` and its status."""
    message = process.stderr.read().decode(errors="replace").strip()
    process.stderr.close()
    if process.wait() == 0:
        return None
    return OSError(message.splitlines()[-1] if message else f"{what} ({process.returncode})")


def _from_reader(process):
    """iter_events' rows from an event_reader process; it is stopped when they are not all
    taken (the generator closed)."""
    try:
        while True:
            block = decode(process.stdout)
            if block is None:
                break
            rows, message, last = block
            yield from rows
            if message is not None:
                raise LogFormatError(message)
            if last:
                return
        failure = _finished(process, "the event reader stopped")
        raise failure or OSError(f"the event reader stopped ({process.returncode})")
    finally:
        if process.poll() is None:
            process.kill()
        process.stdout.close()
        process.stderr.close()
        process.wait()


_PLAIN = (b"#", b'"', b"_")
"""Bytes that send a block of lines to the line-by-line reader: a comment, a quoted field,
and the underscore (float() reads '1_0'; with these absent and the block ASCII, float()
of a field reads exactly the ASCII decimals ``decimal`` does)."""


class _EventReader:
    """EVENTS.csv's rows from blocks of lines. A block that is ASCII without ``_PLAIN``'s
    bytes is read field by field with float() (the same numbers as ``decimal``); any row it
    does not plainly read (the header, another kind, blank, an odd field, a non-finite
    number with ``finite``) and every row of any other block goes through ``_event``, which
    reads it or names what is wrong with it."""

    def __init__(self, path, finite):
        self.path, self.finite = path, finite
        self.number = 0  # the last line's number
        self.first = True  # the header row may still come
        self.last_motion_t = None  # the last odom or twist row's time (twist rows' intervals)

    def block(self, lines, rows, runs=False):
        """Append the rows of ``lines`` (bytes, in file order) to ``rows``; with ``runs``
        the plainly read odom rows one after the other as OdomRuns (``_runs``)."""
        joined = b"".join(lines)
        if not joined.isascii() or any(byte in joined for byte in _PLAIN):
            for raw in lines:
                self._slow(raw, rows)
            return
        if runs:
            self._runs(lines, rows)
            return
        self._rows(lines, rows)

    def _runs(self, lines, rows):
        """``_rows`` with the odom rows in OdomRuns: each stretch of lines that are plainly
        ``t,odom,dx,dy,dpsi`` (4 commas, odom the second field) read at once
        (``_stretch``); the other lines as ``_rows`` reads them."""
        stretch = []  # the odom lines after line self.number
        for raw in lines:
            comma = raw.find(b",")
            if raw.startswith(b"odom,", comma + 1) and raw.count(b",") == 4 and not self.first:
                stretch.append(raw)
                continue
            if stretch:
                self._stretch(stretch, rows)
                stretch = []
            self._rows([raw], rows)
        if stretch:
            self._stretch(stretch, rows)

    def _stretch(self, stretch, rows):
        """The OdomRun of consecutive plain odom lines after line ``number``, by float() of
        each field, or their rows line by line (``_rows``) when a field does not read so
        or, with ``finite``, a number is not finite."""
        joined = b"".join(stretch)
        fields = joined.replace(b",odom,", b",").replace(b"\n", b",").split(b",")
        if not fields[-1].strip():
            fields.pop()  # after the last newline
        try:
            values = list(map(float, fields)) if len(fields) == 4 * len(stretch) else None
        except ValueError:
            values = None
        if values is None or (self.finite and not all(map(math.isfinite, values))):
            self._rows(stretch, rows)  # as OdomRows, or the error of the line that does not read
            return
        times = values[0::4]
        del values[0::4]
        rows.append(OdomRun(times, values, self.number + 1))
        self.number += len(stretch)
        self.last_motion_t = times[-1]

    def _rows(self, lines, rows):
        """The rows of lines from the one after ``number`` on, each plainly read by float()
        of its fields, or by ``_slow`` (which names what is wrong)."""
        append, finite, isfinite = rows.append, self.finite, math.isfinite
        start = self.number
        for number, raw in enumerate(lines, start + 1):
            parts = raw.split(b",")
            try:
                kind = parts[1]
                if kind == b"odom" and len(parts) == 5 and not self.first:
                    t, dx, dy, dpsi = float(parts[0]), float(parts[2]), float(parts[3]), float(parts[4])
                    if not finite or (isfinite(t) and isfinite(dx) and isfinite(dy) and isfinite(dpsi)):
                        append(OdomRow(t, dx, dy, dpsi, number))
                        self.last_motion_t = t
                        continue
                elif kind == b"bearing" and len(parts) in (4, 5) and not self.first:
                    ident = parts[2]
                    if not ident or (ident.isdigit() and len(ident) < 16):
                        t, bearing = float(parts[0]), float(parts[3])
                        rng = float(parts[4]) if len(parts) == 5 else None
                        if not finite or (isfinite(t) and isfinite(bearing) and (rng is None or isfinite(rng))):
                            append(BearingRow(t, int(ident) if ident else None, bearing, rng, number))
                            continue
            except (IndexError, ValueError):
                pass
            self.number = number - 1
            self._slow(raw, rows)
        self.number = start + len(lines)

    def _slow(self, raw, rows):
        """One line read and checked field by field (``_fields``, ``_event``)."""
        self.number += 1
        fields = _fields(self.path, self.number, raw)
        if fields is None:
            return
        if self.first:
            self.first = False
            if _header(self.path, self.number, fields, "t"):
                return
        row = _event(self.path, self.number, fields, self.finite, self.last_motion_t)
        if type(row) is OdomRow:
            self.last_motion_t = row.t
        rows.append(row)


def _event(path, line, fields, finite, last_motion_t):
    """The row of one line's fields (a twist row's interval starts at last_motion_t), or
    LogFormatError naming what is wrong."""
    if len(fields) < 2:
        raise LogFormatError(
            f"{path}:{line}: expected t,odom,dx,dy,dpsi or t,bearing,ID,bearing, got {len(fields)} column(s)"
        )
    t = _number(path, line, fields, 0, "a time t (s)", finite)
    kind = fields[1].lower()
    if kind == "odom":
        if len(fields) != 5:
            raise LogFormatError(f"{path}:{line}: expected 5 columns t,odom,dx,dy,dpsi, got {len(fields)}")
        dx, dy, dpsi = (
            _number(path, line, fields, k, w, finite) for k, w in ((2, "dx (m)"), (3, "dy (m)"), (4, "dpsi (rad)"))
        )
        return OdomRow(t, dx, dy, dpsi, line)
    if kind == "twist":
        if len(fields) != 4:
            raise LogFormatError(f"{path}:{line}: expected 4 columns t,twist,v,omega, got {len(fields)}")
        v = _number(path, line, fields, 2, "v (m/s)", finite)
        omega = _number(path, line, fields, 3, "omega (rad/s)", finite)
        dt = 0.0 if last_motion_t is None else t - last_motion_t
        if dt < 0:
            raise LogFormatError(f"{path}:{line}: a twist row must come after the previous odom/twist row in time")
        return OdomRow(t, *arc(v, omega, dt), line)
    if kind == "bearing":
        if len(fields) not in (4, 5):
            raise LogFormatError(
                f"{path}:{line}: expected 4 columns t,bearing,ID,bearing (or a fifth, the range), got {len(fields)}"
            )
        landmark = None if fields[2] == "" else _identifier(path, line, fields[2], 3)
        bearing = _number(path, line, fields, 3, "a bearing (rad)", finite)
        rng = _number(path, line, fields, 4, "a range (m)", finite) if len(fields) == 5 and fields[4] else None
        return BearingRow(t, landmark, bearing, rng, line)
    raise LogFormatError(
        f"{path}:{line}: expected a row kind odom, bearing or twist in column 2, got {_show(fields[1])}"
    )
