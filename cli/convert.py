"""`anglestate convert`: public log formats to the pinned files of `anglestate localize`, and
a trajectory back into a ROS 2 bag (docs/logs.md)."""

import sys
import time

from .outputs import OutputError, Staging, check_folder
from .stdout import say


def _robot(text):
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a robot number (1 to 5 in MRCLAM), got {text!r}")
    return value


def _staged(command, path, convert, inputs):
    """convert(staging folder) -> counts, its files renamed into the output folder only when
    it succeeds (cli/outputs.py: a failure creates nothing); (counts, files) or None after
    one line on stderr."""
    try:
        folder = check_folder(path, inputs)
        with Staging(folder) as staged:
            counts = convert(staged.root)
            return counts, staged.commit()
    except (OutputError, ValueError) as error:  # LogFormatError, BagError: ValueErrors naming the file
        print(f"anglestate convert {command}: {error}", file=sys.stderr)
        return None


def _speed_law(text):
    import argparse

    from ..logs.mrclam import checked_speed_law

    try:
        return checked_speed_law(text.split(","))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"{error} (write A,T, e.g. 1.038,1.07)") from None


def cmd_mrclam(args):
    from ..logs import mrclam

    start = time.perf_counter()
    done = _staged(
        "mrclam",
        args.out_dir,
        lambda folder: mrclam.convert(args.data_dir, args.robot, folder, ranges=args.ranges, speed_law=args.speed_law),
        (),
    )
    if done is None:
        return 2
    counts, files = done
    say([f"{mrclam.summary(counts)} ({time.perf_counter() - start:.2f} s)", f"wrote {', '.join(map(str, files))}"])
    return 0


def cmd_rosbag(args):
    from ..logs import rosbag

    start = time.perf_counter()
    done = _staged(
        "rosbag",
        args.out_dir,
        lambda folder: rosbag.convert(
            args.bag, folder, odom_topic=args.odom_topic, detections_topic=args.detections_topic, ranges=args.ranges
        ),
        (),
    )
    if done is None:
        return 2
    counts, files = done
    say([f"{rosbag.summary(counts)} ({time.perf_counter() - start:.2f} s)", f"wrote {', '.join(map(str, files))}"])
    return 0


def cmd_trajectory_to_bag(args):
    from ..logs import rosbag

    try:
        count, skipped = rosbag.trajectory_to_bag(
            args.trajectory, args.bag, topic=args.topic, frame_id=args.frame_id, time_offset=args.time_offset
        )
    except rosbag.BagError as error:
        print(f"anglestate convert trajectory-to-bag: {error}", file=sys.stderr)
        return 2
    print(
        f"wrote {count} geometry_msgs/msg/PoseWithCovarianceStamped on {args.topic} to {args.bag}"
        f" ({skipped} rows without a pose skipped)"
    )
    return 0


def register(sub, command):
    """Add `convert` and its formats to the top-level subparsers (``command``: main's _command)."""
    parser = command(
        sub,
        "convert",
        "convert MRCLAM runs and ROS 2 bags to the localize log files",
        "convert a public log (an UTIAS MRCLAM run, a ROS 2 bag) into LANDMARKS.csv, EVENTS.csv and "
        "TRUTH.csv for `anglestate localize`, or a trajectory.csv into a ROS 2 bag (docs/logs.md)",
    )
    formats = parser.add_subparsers(dest="format", required=True, metavar="FORMAT", title="formats")
    mrc = formats.add_parser(
        "mrclam",
        help="one robot of an UTIAS MRCLAM run (Leung et al., IJRR 2011)",
        description="one robot of an UTIAS MRCLAM run: Barcodes.dat, Landmark_Groundtruth.dat and "
        "Robot{ROBOT}_{Odometry,Measurement,Groundtruth}.dat into OUT_DIR/LANDMARKS.csv, EVENTS.csv, "
        "TRUTH.csv and convert.json (the counts); times relative to the first odometry stamp",
    )
    mrc.add_argument("data_dir", metavar="DATA_DIR", help="folder of the run's .dat files")
    mrc.add_argument("robot", metavar="ROBOT", type=_robot, help="robot number (1 to 5)")
    mrc.add_argument("out_dir", metavar="OUT_DIR", help="folder for the converted files (created)")
    mrc.add_argument("--ranges", action="store_true", help="append each measurement's range (m) to its bearing row")
    mrc.add_argument(
        "--speed-law",
        metavar="A,T",
        type=_speed_law,
        help="integrate the driven speed A*v*max(0, 1 - T*|omega|) instead of the commanded v "
        "(run 6: 1.038,1.07; docs/logs.md)",
    )
    mrc.set_defaults(func=cmd_mrclam)
    bag = formats.add_parser(
        "rosbag",
        help="a ROS 2 bag of nav_msgs/msg/Odometry and geometry_msgs/msg/PoseArray detections",
        description="a ROS 2 bag: nav_msgs/msg/Odometry (consecutive poses become body-frame odom rows) and "
        "reflector detections as geometry_msgs/msg/PoseArray in the sensor frame (each position a bearing "
        "atan2(y, x), no id) into OUT_DIR/EVENTS.csv and convert.json",
    )
    bag.add_argument("bag", metavar="BAG", help="the bag's folder (with its metadata.yaml)")
    bag.add_argument("out_dir", metavar="OUT_DIR", help="folder for the converted files (created)")
    bag.add_argument("--odom-topic", default="/odom", metavar="TOPIC", help="nav_msgs/msg/Odometry (default /odom)")
    bag.add_argument(
        "--detections-topic",
        default="/reflectors",
        metavar="TOPIC",
        help="geometry_msgs/msg/PoseArray of reflector positions in the sensor frame (default /reflectors)",
    )
    bag.add_argument("--ranges", action="store_true", help="append each detection's range hypot(x, y) (m)")
    bag.set_defaults(func=cmd_rosbag)
    back = formats.add_parser(
        "trajectory-to-bag",
        help="a trajectory.csv of `anglestate localize` into a bag of PoseWithCovarianceStamped",
        description="write a trajectory.csv (header t,x,y,psi then the 3x3 pose covariance) as "
        "geometry_msgs/msg/PoseWithCovarianceStamped messages (x, y, yaw at indices 0, 1, 5 of the 6x6) into "
        "a new ROS 2 bag",
    )
    back.add_argument("trajectory", metavar="TRAJECTORY.csv", help="trajectory.csv of `anglestate localize`")
    back.add_argument("bag", metavar="BAG", help="the bag folder to create (must not exist)")
    back.add_argument("--topic", default="/anglestate/pose", help="topic (default /anglestate/pose)")
    back.add_argument("--frame-id", default="map", help="header.frame_id (default map)")
    back.add_argument(
        "--time-offset",
        default="0",
        metavar="SECONDS",
        help="added to each t for the stamps, e.g. the time_origin of convert.json (default 0)",
    )
    back.set_defaults(func=cmd_trajectory_to_bag)
    return parser
