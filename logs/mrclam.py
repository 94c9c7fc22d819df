"""UTIAS MRCLAM (Leung et al., IJRR 2011) → the pinned log files of `anglestate localize`.

One robot of one run becomes three files (docs/logs.md has the formats):

- ``LANDMARKS.csv`` from ``Landmark_Groundtruth.dat``: ``id,x,y``, the id being the MRCLAM
  subject number (6 … 20 in every run);
- ``EVENTS.csv`` from ``Robot{k}_Odometry.dat`` and ``Robot{k}_Measurement.dat``;
- ``TRUTH.csv`` from ``Robot{k}_Groundtruth.dat``: ``t,x,y,psi``.

Times are relative to the robot's first odometry stamp, computed in decimal so that a
stamp of 1248444188.862 s with a first stamp of 1248444187.886 s is written ``0.976`` and
not ``0.9760000705718994``. The origin is in ``convert.json`` (``time_origin``, the file's
own text), so absolute stamps are origin + t.

Odometry: MRCLAM gives (t, v, ω) rows, the commanded forward and angular velocity from that
stamp on. The interval from stamp i to stamp i+1 is integrated as the constant twist of row
i over the exact arc, s = v·Δt, θ = ω·Δt:

    dx = s·sin θ / θ,   dy = s·(1 − cos θ)/θ,   dpsi = θ

(events.arc: runtime.se2.exp((s, 0, θ)), the generated twist_displacement, with sinc so
that it is exact at θ = 0). Each interval is the ``odom`` row at stamp i+1; the first row is a zero
displacement at the first stamp, and the last row's velocities are not used. Rows with
equal stamps (Δt = 0) give zero displacements, one output row per input row.

The commanded speed is not what MRCLAM's robots drive: against the ground truth they go
about 4 % faster than commanded straight ahead, and slower while turning. ``speed_law=(a,
T)`` integrates v' = a·v·max(0, 1 − T·|ω|) instead of v (ω unchanged); ``fit_speed_law``
fits a and T to a robot's ground truth (docs/logs.md has the fit and the figures: a = 1.038,
T = 1.07 s from robots 1, 2, 4 and 5 of run 6). The default is the commands as they are.

Measurements: each barcode goes to its subject through ``Barcodes.dat``; a subject that is
a landmark (a row of ``Landmark_Groundtruth.dat``) gives a ``bearing`` row with that id. A
subject that is not a landmark (the other robots, 1 … 5) and a barcode that ``Barcodes.dat``
does not list are dropped and counted per subject or barcode, and so is a measurement
outside the odometry's time span (no odometry places the robot there). The ranges are not
written, unless ``ranges=True``, which appends the range (m) as a fifth field of each
bearing row (``t,bearing,ID,bearing,range``).

Every malformed line raises :class:`LogFormatError` naming the file, the line number and
what was expected. The output is deterministic: floats are written with ``repr`` (the
shortest text that reads back to the same float), rows in a fixed order.
"""

import json
import math
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np

from .events import arc, write_events, write_landmarks, write_truth

OUTPUTS = ("LANDMARKS.csv", "EVENTS.csv", "TRUTH.csv", "convert.json")


class LogFormatError(ValueError):
    """A missing or malformed input file; the message is one line naming the file and line."""


# ---- reading ------------------------------------------------------------------------------


def _rows(path, fields, expected):
    """(line number, [str fields]) of each data line of an MRCLAM .dat file: ``#`` lines and
    blank lines skipped, exactly ``fields`` whitespace-separated fields per line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii")
    except FileNotFoundError:
        raise LogFormatError(f"{path}: no such file (the MRCLAM run's {expected})") from None
    except UnicodeDecodeError as error:
        line = text_line(path, error.start)
        raise LogFormatError(f"{path}: line {line}: expected ASCII text ({expected})") from None
    except OSError as error:
        raise LogFormatError(f"{path}: cannot read it: {error.strerror or error}") from None
    for number, line in enumerate(text.splitlines(), 1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        parts = stripped.split()
        if len(parts) != fields:
            raise LogFormatError(
                f"{path}: line {number}: expected {fields} fields ({expected}), got {len(parts)}: {' '.join(parts)!r}"
            )
        yield number, parts


def text_line(path, offset):
    """The 1-based line number of byte ``offset`` of a file."""
    return Path(path).read_bytes()[:offset].count(b"\n") + 1


def _parse(path, number, text, kind, name):
    """One field: kind 'int' (a non-negative integer), 'float' (finite) or 'time' (a finite
    decimal, kept exact)."""
    try:
        if kind == "int":
            value = int(text)
            if value < 0:
                raise ValueError
            return value
        if kind == "time":
            value = Decimal(text)
            if not value.is_finite():
                raise InvalidOperation
            return value
        value = float(text)
        if not math.isfinite(value):
            raise ValueError
        return value
    except (ValueError, InvalidOperation):
        what = {"int": "a non-negative integer", "float": "a finite number", "time": "a finite time in s"}[kind]
        raise LogFormatError(f"{path}: line {number}: expected {what} for the {name}, got {text!r}") from None


def _table(path, columns, expected):
    """[(line number, values)] with ``columns`` a list of (name, kind)."""
    out = []
    for number, parts in _rows(path, len(columns), expected):
        out.append((number, [_parse(path, number, t, kind, name) for t, (name, kind) in zip(parts, columns)]))
    return out


def read_barcodes(path):
    """{barcode: subject} from Barcodes.dat (subject, barcode)."""
    mapping = {}
    for number, (subject, barcode) in _table(
        path, [("subject", "int"), ("barcode", "int")], "barcode table: subject, barcode"
    ):
        if barcode in mapping and mapping[barcode] != subject:
            raise LogFormatError(
                f"{path}: line {number}: expected each barcode once, barcode {barcode} is also subject "
                f"{mapping[barcode]}"
            )
        mapping[barcode] = subject
    return mapping


def read_landmarks(path):
    """{subject: (x, y)} from Landmark_Groundtruth.dat (subject, x, y, σx, σy), file order."""
    landmarks = {}
    columns = [("subject", "int"), ("x", "float"), ("y", "float"), ("x std-dev", "float"), ("y std-dev", "float")]
    for number, (subject, x, y, _sx, _sy) in _table(path, columns, "landmark ground truth: subject, x, y, sx, sy"):
        if subject in landmarks:
            raise LogFormatError(f"{path}: line {number}: expected each landmark once, subject {subject} repeats")
        landmarks[subject] = (x, y)
    if not landmarks:
        raise LogFormatError(f"{path}: expected at least one landmark row, found none")
    return landmarks


def checked_speed_law(speed_law):
    """(a, T) as floats, or None; a ValueError naming the value unless a > 0 and T ≥ 0."""
    if speed_law is None:
        return None
    try:
        a, t = (float(v) for v in speed_law)
    except (TypeError, ValueError):
        raise ValueError(f"speed law must be two numbers (a, T), got {speed_law!r}") from None
    if not (math.isfinite(a) and a > 0.0 and math.isfinite(t) and t >= 0.0):
        raise ValueError(f"speed law (a, T) needs a > 0 and T >= 0 s, got {speed_law!r}")
    return a, t


def driven_speed(v, omega, speed_law):
    """v' = a·v·max(0, 1 − T·|ω|), or v without a law."""
    if speed_law is None:
        return v
    a, t = speed_law
    return a * v * max(0.0, 1.0 - t * abs(omega))


def _read_odometry(path):
    return _table(
        path,
        [("time", "time"), ("forward velocity", "float"), ("angular velocity", "float")],
        "odometry: time, v, omega",
    )


def _read_truth(path):
    return _table(
        path,
        [("time", "time"), ("x", "float"), ("y", "float"), ("orientation", "float")],
        "ground truth: time, x, y, orientation",
    )


MIN_FIT_WINDOWS = 20
"""fit_speed_law refuses fewer windows than this (10 s of data at the default window)."""


def fit_speed_law(data_dir, robot, delay=0.2, window=0.5):
    """(a, T, windows): the least-squares fit of ds = a·∫v − a·T·∫v|ω| over ``window``-second
    windows of robot ``robot``'s run, ds the ground truth's travel (the chord projected on
    the mid-window heading), the integrals of the commands ``delay`` seconds earlier (they
    lead the motion). Windows with a gap of more than 0.1 s in the truth are left out."""
    data_dir = Path(data_dir)
    odometry = np.array([row for _n, row in _read_odometry(data_dir / f"Robot{robot}_Odometry.dat")], dtype=float)
    truth = np.array([row for _n, row in _read_truth(data_dir / f"Robot{robot}_Groundtruth.dat")], dtype=float)
    if len(odometry) < 2 or len(truth) < 2:
        raise LogFormatError(f"{data_dir}: robot {robot}: too few odometry or ground-truth rows to fit a speed law")
    t0 = odometry[0, 0]
    tc, v, w = odometry[:, 0] - t0, odometry[:, 1], odometry[:, 2]
    tt, psi = truth[:, 0] - t0, np.unwrap(truth[:, 3])
    low, high = max(tc[0], tt[0]) + 1.0, min(tc[-1], tt[-1]) - 2.0
    start = np.arange(low, high - window, window)
    end = start + window
    i, j = np.searchsorted(tt, start), np.searchsorted(tt, end)
    gaps = np.array([np.diff(tt[max(a - 1, 0) : b + 1]).max() if b > a else np.inf for a, b in zip(i, j)])
    keep = gaps < 0.1
    if keep.sum() < MIN_FIT_WINDOWS:
        raise LogFormatError(
            f"{data_dir}: robot {robot}: {int(keep.sum())} usable {window:g} s windows, at least "
            f"{MIN_FIT_WINDOWS} needed to fit a speed law"
        )
    step = np.diff(tc)

    def over_windows(rate):
        """∫ rate dt over each window, ``delay`` s earlier, rate held from stamp to stamp."""
        total = np.concatenate([[0.0], np.cumsum(rate[:-1] * step)])

        def at(time):
            k = np.clip(np.searchsorted(tc, time, side="right") - 1, 0, len(tc) - 1)
            return total[k] + rate[k] * (time - tc[k])

        return at(end - delay) - at(start - delay)

    x0, y0, p0 = (np.interp(start, tt, c) for c in (truth[:, 1], truth[:, 2], psi))
    x1, y1, p1 = (np.interp(end, tt, c) for c in (truth[:, 1], truth[:, 2], psi))
    middle = 0.5 * (p0 + p1)
    ds = (x1 - x0) * np.cos(middle) + (y1 - y0) * np.sin(middle)
    commanded, turning = over_windows(v), over_windows(v * np.abs(w))
    design = np.stack([commanded, turning], axis=1)[keep]
    (p, q), *_ = np.linalg.lstsq(design, ds[keep], rcond=None)
    if not p > 0.0:
        raise LogFormatError(f"{data_dir}: robot {robot}: the fitted speed scale is {p!r}, not positive")
    return float(p), float(-q / p), int(keep.sum())


def convert(data_dir, robot, out_dir, ranges=False, speed_law=None):
    """Convert robot ``robot`` of the MRCLAM run in ``data_dir`` into ``out_dir``; returns the
    counts (also written to out_dir/convert.json). speed_law: (a, T) or None (module
    docstring)."""
    speed_law = checked_speed_law(speed_law)
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    barcodes = read_barcodes(data_dir / "Barcodes.dat")
    landmarks = read_landmarks(data_dir / "Landmark_Groundtruth.dat")
    odometry_path = data_dir / f"Robot{robot}_Odometry.dat"
    odometry = _read_odometry(odometry_path)
    measurement_path = data_dir / f"Robot{robot}_Measurement.dat"
    measurements = _table(
        measurement_path,
        [("time", "time"), ("barcode", "int"), ("range", "float"), ("bearing", "float")],
        "measurement: time, barcode, range, bearing",
    )
    truth_path = data_dir / f"Robot{robot}_Groundtruth.dat"
    truth = _read_truth(truth_path)
    if not odometry:
        raise LogFormatError(f"{odometry_path}: expected at least one odometry row, found none")

    t0 = odometry[0][1][0]
    events = []  # (t, kind order, input order, row text): odometry before a bearing at one stamp
    previous = None
    for order, (number, (t, v, omega)) in enumerate(odometry):
        if previous is None:
            delta = (0.0, 0.0, 0.0)
        else:
            dt = t - previous[0]
            if dt < 0:
                raise LogFormatError(
                    f"{odometry_path}: line {number}: expected time stamps in order, {t} is before "
                    f"{previous[0]} of line {previous[3]}"
                )
            delta = arc(driven_speed(previous[1], previous[2], speed_law), previous[2], float(dt))
        events.append((t, 0, order, (float(t - t0), "odom", *delta)))
        previous = (t, v, omega, number)
    t_end = odometry[-1][1][0]

    robots, unknown, outside, kept = {}, {}, 0, 0
    for order, (_line, (t, barcode, distance, bearing)) in enumerate(measurements):
        subject = barcodes.get(barcode)
        if subject is None:
            unknown[barcode] = unknown.get(barcode, 0) + 1
        elif subject not in landmarks:
            robots[subject] = robots.get(subject, 0) + 1
        elif not t0 <= t <= t_end:
            outside += 1
        else:
            extra = (distance,) if ranges else ()
            events.append((t, 1, order, (float(t - t0), "bearing", subject, bearing, *extra)))
            kept += 1
    events.sort(key=lambda e: e[:3])

    out_dir.mkdir(parents=True, exist_ok=True)
    ids = list(landmarks)
    write_landmarks(out_dir / "LANDMARKS.csv", ids, [landmarks[i] for i in ids])
    comments = [
        f"MRCLAM robot {robot}: t in s after the first odometry stamp {t0} (convert.json time_origin)",
        "rows t,odom,dx,dy,dpsi (m, m, rad) and t,bearing,ID,bearing (rad)" + (",range (m)" if ranges else ""),
    ]
    if speed_law is not None:
        a, t = speed_law
        comments.append(f"odometry: the driven speed a*v*max(0, 1 - T*|omega|), a = {a!r}, T = {t!r} s")
    write_events(out_dir / "EVENTS.csv", [e[3] for e in events], comments)
    write_truth(out_dir / "TRUTH.csv", [float(row[0] - t0) for _n, row in truth], [row[1:] for _n, row in truth])
    counts = {
        "format": "MRCLAM",
        "robot": robot,
        "time_origin": str(t0),
        "time": "s after time_origin (the first odometry stamp)",
        "odometry_rows": len(odometry),
        "measurements": len(measurements),
        "bearing_rows": kept,
        "landmarks": len(landmarks),
        "truth_rows": len(truth),
        "ranges": bool(ranges),
        "speed_law": None if speed_law is None else {"a": speed_law[0], "T_s": speed_law[1]},
        "dropped": {
            "robot_subjects": {str(k): robots[k] for k in sorted(robots)},
            "unknown_barcodes": {str(k): unknown[k] for k in sorted(unknown)},
            "outside_odometry": outside,
        },
    }
    (out_dir / "convert.json").write_text(json.dumps(counts, indent=2) + "\n")
    return counts


def summary(counts):
    """One line of the counts."""
    dropped = counts["dropped"]
    robots = dropped["robot_subjects"]
    unknown = dropped["unknown_barcodes"]

    def listing(counted):
        return " (" + ", ".join(f"{k}: {n}" for k, n in counted.items()) + ")" if counted else ""

    return (
        f"robot {counts['robot']}: {counts['odometry_rows']} odom rows, {counts['bearing_rows']} bearings of "
        f"{counts['measurements']} measurements to {counts['landmarks']} landmarks, {counts['truth_rows']} truth "
        f"rows; dropped {sum(robots.values())} of robots{listing(robots)}, {sum(unknown.values())} of unknown "
        f"barcodes{listing(unknown)}, {dropped['outside_odometry']} outside the odometry; t0 {counts['time_origin']}"
    )
