"""ROS 2 bags (the ``rosbags`` package, no ROS install) ↔ the pinned log files.

**Bag → EVENTS.csv** (:func:`convert`):

- ``nav_msgs/msg/Odometry`` on the odometry topic (default ``/odom``): each message's pose
  (of ``child_frame_id``, the robot body, in ``header.frame_id``, the odometry frame) is
  compared with the previous message's pose, and the difference expressed in the body frame
  at the previous message is the ``odom`` row: dx = cos ψ₀·Δx + sin ψ₀·Δy,
  dy = −sin ψ₀·Δx + cos ψ₀·Δy, dpsi = ψ₁ − ψ₀ wrapped to (−π, π]. Pose differences, not the
  twist: they are exactly what the robot's odometry integrated, with no assumption on how
  the twist varied between messages. The first message is a zero displacement at its stamp.
  Yaw is read from the quaternion (atan2(2(wz + xy), 1 − 2(y² + z²))); roll, pitch and z
  are ignored (planar).
- ``geometry_msgs/msg/PoseArray`` on the detections topic (default ``/reflectors``): the
  reflector positions in the sensor frame (``header.frame_id``), as reflector drivers
  publish them. Each pose's position gives one ``bearing`` row atan2(y, x) with an empty ID
  (the reflectors look alike; `anglestate localize` associates them); its orientation is
  ignored. With ``ranges=True`` the range hypot(x, y) is appended as a fifth field.

Times are each message's ``header.stamp``, in s after the first odometry stamp (written in
convert.json as ``time_origin``, ``sec.nanosec``). Dropped and counted: detections outside
the odometry's time span, a position at the sensor's origin (no bearing) and non-finite
positions. A missing topic, an empty bag, a topic of another message type and odometry
stamps going backwards raise :class:`BagError` (one line naming it). The map is not in a
bag: LANDMARKS.csv comes from the site survey, and TRUTH.csv is not written.

**trajectory.csv → bag** (:func:`trajectory_to_bag`): each row of `anglestate localize`'s
trajectory (a header starting ``t,x,y,psi``, then the pose covariance) becomes a
``geometry_msgs/msg/PoseWithCovarianceStamped``: position (x, y, 0), orientation the yaw
quaternion, covariance x, y, yaw at indices 0, 1, 5 of the row-major 6×6 (the other entries
zero). Rows whose pose is not known (nan) are skipped and counted.
"""

import functools
import json
import math
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np

from .events import write_events

ODOMETRY = "nav_msgs/msg/Odometry"
DETECTIONS = "geometry_msgs/msg/PoseArray"
POSE = "geometry_msgs/msg/PoseWithCovarianceStamped"


class BagError(ValueError):
    """A bag or trajectory that cannot be converted; the message is one line naming it."""


@functools.cache
def _rosbags():
    try:
        from rosbags.rosbag2 import Reader, Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise BagError(
            "needs the ros extra (rosbags is missing); install it with: pip install 'anglestate[ros]'"
        ) from None
    return Reader, Writer, get_typestore(Stores.ROS2_HUMBLE)


def wrap(angle):
    """To (−π, π] by floor-mod (the project's convention)."""
    return angle - 2.0 * math.pi * math.ceil((angle - math.pi) / (2.0 * math.pi))


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _stamp(header):
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _stamp_text(ns):
    sign, ns = ("-", -ns) if ns < 0 else ("", ns)
    return f"{sign}{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def _open(reader_class, bag):
    path = Path(bag)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    try:
        reader = reader_class(path)
        reader.open()
    except Exception as error:  # rosbags raises its own errors, and OSError, for what is not a bag
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise BagError(f"{path}: cannot be read as a ROS 2 bag: {message}") from None
    return reader


def _connections(bag, reader, topic, msgtype, option):
    found = [c for c in reader.connections if c.topic == topic]
    if not found:
        have = ", ".join(sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections)) or "none"
        raise BagError(f"{bag}: no topic {topic} ({msgtype}, {option}); the bag's topics: {have}")
    for c in found:
        if c.msgtype != msgtype:
            raise BagError(f"{bag}: topic {topic} holds {c.msgtype}, expected {msgtype} ({option})")
    return found


def _messages(reader, typestore, connections):
    for connection, _timestamp, raw in reader.messages(connections=connections):
        yield typestore.deserialize_cdr(raw, connection.msgtype)


def convert(bag, out_dir, odom_topic="/odom", detections_topic="/reflectors", ranges=False):
    """EVENTS.csv and convert.json in ``out_dir`` from the bag; returns the counts."""
    reader_class, _writer, typestore = _rosbags()
    reader = _open(reader_class, bag)
    try:
        if reader.message_count == 0:
            raise BagError(f"{bag}: the bag is empty (no messages)")
        odom_connections = _connections(bag, reader, odom_topic, ODOMETRY, "--odom-topic")
        detection_connections = _connections(bag, reader, detections_topic, DETECTIONS, "--detections-topic")
        odometry = []
        frames = {}
        for number, msg in enumerate(_messages(reader, typestore, odom_connections), 1):
            p = msg.pose.pose
            stamp = _stamp(msg.header)
            if odometry and stamp < odometry[-1][0]:
                raise BagError(
                    f"{bag}: {odom_topic} message {number}: header.stamp {_stamp_text(stamp)} is before the "
                    f"previous message's {_stamp_text(odometry[-1][0])}"
                )
            odometry.append((stamp, p.position.x, p.position.y, yaw_of(p.orientation)))
            frames.setdefault("odometry_frame", msg.header.frame_id)
            frames.setdefault("body_frame", msg.child_frame_id)
        if not odometry:
            raise BagError(f"{bag}: topic {odom_topic} has no messages (--odom-topic)")
        detections = []
        for msg in _messages(reader, typestore, detection_connections):
            frames.setdefault("sensor_frame", msg.header.frame_id)
            detections.append((_stamp(msg.header), [(q.position.x, q.position.y) for q in msg.poses]))
    finally:
        reader.close()

    t0, t_end = odometry[0][0], odometry[-1][0]

    def seconds(ns):
        return (ns - t0) / 1e9

    events = []  # (stamp, kind order, input order, row)
    previous = None
    for order, (stamp, x, y, psi) in enumerate(odometry):
        if previous is None:
            delta = (0.0, 0.0, 0.0)
        else:
            _s, x0, y0, psi0 = previous
            c, s = math.cos(psi0), math.sin(psi0)
            ddx, ddy = x - x0, y - y0
            delta = (c * ddx + s * ddy + 0.0, -s * ddx + c * ddy + 0.0, wrap(psi - psi0) + 0.0)
        events.append((stamp, 0, order, (seconds(stamp), "odom", *delta)))
        previous = (stamp, x, y, psi)

    kept = outside = at_origin = non_finite = empty = 0
    order = 0
    for stamp, positions in detections:
        if not positions:
            empty += 1
        for x, y in positions:
            order += 1
            if not (math.isfinite(x) and math.isfinite(y)):
                non_finite += 1
            elif x == 0.0 and y == 0.0:
                at_origin += 1
            elif not t0 <= stamp <= t_end:
                outside += 1
            else:
                extra = (math.hypot(x, y),) if ranges else ()
                events.append((stamp, 1, order, (seconds(stamp), "bearing", None, math.atan2(y, x), *extra)))
                kept += 1
    events.sort(key=lambda e: e[:3])

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    comments = [
        f"ROS 2 bag {Path(bag).name}: t in s after the first {odom_topic} stamp {_stamp_text(t0)} "
        "(convert.json time_origin)",
        f"odom rows from consecutive {ODOMETRY} poses; bearing rows from {DETECTIONS} on {detections_topic}",
    ]
    write_events(out_dir / "EVENTS.csv", [e[3] for e in events], comments)
    counts = {
        "format": "rosbag2",
        "odom_topic": odom_topic,
        "detections_topic": detections_topic,
        "frames": {k: frames.get(k, "") for k in ("odometry_frame", "body_frame", "sensor_frame")},
        "time_origin": _stamp_text(t0),
        "time": "s after time_origin (the first odometry header.stamp)",
        "odometry_messages": len(odometry),
        "odometry_rows": len(odometry),
        "detection_messages": len(detections),
        "detections": order,
        "bearing_rows": kept,
        "ranges": bool(ranges),
        "dropped": {
            "outside_odometry": outside,
            "at_sensor_origin": at_origin,
            "non_finite": non_finite,
        },
        "empty_detection_messages": empty,
    }
    (out_dir / "convert.json").write_text(json.dumps(counts, indent=2) + "\n", encoding="utf-8")
    return counts


def summary(counts):
    d = counts["dropped"]
    return (
        f"{counts['odometry_messages']} odometry messages on {counts['odom_topic']} -> {counts['odometry_rows']} odom "
        f"rows; {counts['detections']} detections in {counts['detection_messages']} messages on "
        f"{counts['detections_topic']} -> {counts['bearing_rows']} bearings (no id); dropped "
        f"{d['outside_odometry']} outside the odometry, {d['at_sensor_origin']} at the sensor's origin, "
        f"{d['non_finite']} non-finite; t0 {counts['time_origin']}"
    )


# ---- trajectory.csv → PoseWithCovarianceStamped ---------------------------------------------

_AXES = {"x": 0, "y": 1, "psi": 2, "yaw": 2}
_SIX = (0, 1, 5)  # x, y, yaw in the 6×6 (x, y, z, roll, pitch, yaw)


def _covariance_name(name):
    """(i, j) of a covariance column: cov_xx, cov_xpsi, … (the localizer's trajectory.csv) or
    c00 … c22; None for another column."""
    name = name.strip().lower()
    if len(name) == 3 and name[0] == "c" and name[1] in "012" and name[2] in "012":
        return int(name[1]), int(name[2])
    if name.startswith("cov_"):
        rest = name[4:]
        for a, i in _AXES.items():
            if rest.startswith(a) and rest[len(a) :] in _AXES:
                return i, _AXES[rest[len(a) :]]
    return None


def read_trajectory(path):
    """[(line, t text, x, y, psi, 3×3 covariance as nested lists)] of a trajectory.csv, and the
    count of rows without a pose (nan)."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise BagError(f"{path}: no such file (expected a trajectory.csv of anglestate localize)") from None
    except (OSError, UnicodeDecodeError) as error:
        raise BagError(f"{path}: cannot be read as text: {error}") from None
    numbered = [(n, line.split("#", 1)[0].strip()) for n, line in enumerate(lines, 1)]
    numbered = [(n, line) for n, line in numbered if line]
    if not numbered:
        raise BagError(f"{path}: empty; expected a header row starting t,x,y,psi")
    header_line, header = numbered[0]
    names = [f.strip() for f in header.split(",")]
    if [n.lower() for n in names[:4]] != ["t", "x", "y", "psi"]:
        raise BagError(f"{path}: line {header_line}: expected a header row starting t,x,y,psi, got {header!r}")
    columns = {}
    for k, name in enumerate(names):
        ij = _covariance_name(name)
        if ij is not None:
            columns.setdefault(ij, k)
    index = {}
    for i in range(3):
        for j in range(i, 3):
            k = columns.get((i, j), columns.get((j, i)))
            if k is None:
                raise BagError(
                    f"{path}: line {header_line}: expected the pose covariance columns after t,x,y,psi "
                    "(cov_xx,cov_xy,cov_xpsi,cov_yy,cov_ypsi,cov_psipsi or c00..c22), missing entry "
                    f"({'xyψ'[i]}, {'xyψ'[j]})"
                )
            index[(i, j)] = index[(j, i)] = k
    rows, unknown = [], 0
    for number, line in numbered[1:]:
        fields = [f.strip() for f in line.split(",")]
        if len(fields) < len(names) - (1 if names[-1].lower() == "mode" else 0):
            raise BagError(f"{path}: line {number}: expected {len(names)} fields as the header, got {len(fields)}")
        try:
            t = Decimal(fields[0])
            if not t.is_finite():
                raise InvalidOperation
        except InvalidOperation:
            raise BagError(
                f"{path}: line {number}: expected a finite time t (s) in column 1, got {fields[0]!r}"
            ) from None
        try:
            x, y, psi = (float(f) for f in fields[1:4])
            cov = [[float(fields[index[(i, j)]]) for j in range(3)] for i in range(3)]
        except ValueError:
            raise BagError(f"{path}: line {number}: expected numbers for the pose and its covariance") from None
        values = [x, y, psi] + [v for r in cov for v in r]
        if any(math.isnan(v) for v in values):
            unknown += 1
            continue
        if not all(math.isfinite(v) for v in values):
            raise BagError(f"{path}: line {number}: expected finite numbers for the pose and its covariance")
        rows.append((number, t, x, y, psi, cov))
    return rows, unknown


def trajectory_to_bag(trajectory, bag, topic="/anglestate/pose", frame_id="map", time_offset="0"):
    """Write the trajectory's poses into a new bag (rosbag2, sqlite3, metadata version 8);
    returns (messages written, rows skipped without a pose)."""
    _reader, writer_class, typestore = _rosbags()
    try:
        offset = Decimal(str(time_offset))
        if not offset.is_finite():
            raise InvalidOperation
    except InvalidOperation:
        raise BagError(f"--time-offset: expected a time in s, got {time_offset!r}") from None
    rows, unknown = read_trajectory(trajectory)
    bag = Path(bag)
    if bag.exists():
        raise BagError(f"{bag}: exists; the bag is written new (remove it or choose another name)")
    types = typestore.types
    Header, Time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    Pose, PoseCov, Stamped = (
        types["geometry_msgs/msg/Pose"],
        types["geometry_msgs/msg/PoseWithCovariance"],
        types[POSE],
    )
    Point, Quaternion = types["geometry_msgs/msg/Point"], types["geometry_msgs/msg/Quaternion"]
    stamps = []
    for number, t, *_ in rows:
        ns = int(((t + offset) * 1_000_000_000).to_integral_value())
        if not 0 <= ns < 2**63:
            raise BagError(
                f"{trajectory}: line {number}: t + --time-offset = {t + offset} s is not a ROS time "
                "(0 to 2^63 ns); set --time-offset"
            )
        stamps.append(ns)
    try:
        writer = writer_class(bag, version=8)
        writer.open()
    except Exception as error:
        raise BagError(f"{bag}: cannot be written: {str(error).splitlines()[0] if str(error) else error}") from None
    try:
        connection = writer.add_connection(topic, POSE, typestore=typestore)
        for ns, (_number, _t, x, y, psi, cov) in zip(stamps, rows):
            six = np.zeros(36)
            for i in range(3):
                for j in range(3):
                    six[_SIX[i] * 6 + _SIX[j]] = cov[i][j]
            msg = Stamped(
                header=Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=frame_id),
                pose=PoseCov(
                    pose=Pose(
                        position=Point(x=x, y=y, z=0.0),
                        orientation=Quaternion(x=0.0, y=0.0, z=math.sin(psi / 2), w=math.cos(psi / 2)),
                    ),
                    covariance=six,
                ),
            )
            writer.write(connection, ns, typestore.serialize_cdr(msg, POSE))
    finally:
        writer.close()
    return len(rows), unknown


def read_poses(bag, topic="/anglestate/pose"):
    """[(stamp ns, x, y, yaw, 3×3 covariance)] of the PoseWithCovarianceStamped on ``topic``
    (the reverse of :func:`trajectory_to_bag`; for checks)."""
    reader_class, _writer, typestore = _rosbags()
    reader = _open(reader_class, bag)
    try:
        connections = _connections(bag, reader, topic, POSE, "--topic")
        out = []
        for msg in _messages(reader, typestore, connections):
            p, c = msg.pose.pose, msg.pose.covariance
            cov = [[float(c[_SIX[i] * 6 + _SIX[j]]) for j in range(3)] for i in range(3)]
            out.append((_stamp(msg.header), p.position.x, p.position.y, yaw_of(p.orientation), cov))
    finally:
        reader.close()
    return out
