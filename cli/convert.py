"""`anglestate convert`: public log formats to the pinned files of `anglestate localize`, and
a trajectory back into a ROS 2 bag (docs/logs.md)."""

import sys
import time
from pathlib import Path


def _robot(text):
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a robot number (1 to 5 in MRCLAM), got {text!r}")
    return value


def _out_dir(command, path):
    """The output folder, created and proved writable; None (after one line) when it is not."""
    folder = Path(path)
    reason = "it is a file, not a folder" if folder.exists() and not folder.is_dir() else None
    if reason is None:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            probe = folder / ".anglestate-write-test"
            probe.write_text("")
            probe.unlink()
        except OSError as error:
            reason = error.strerror or str(error)
    if reason:
        print(f"anglestate convert {command}: cannot write to the output folder {folder}: {reason}", file=sys.stderr)
        return None
    return folder


def cmd_mrclam(args):
    from ..logs import mrclam

    folder = _out_dir("mrclam", args.out_dir)
    if folder is None:
        return 2
    start = time.perf_counter()
    try:
        counts = mrclam.convert(args.data_dir, args.robot, folder, ranges=args.ranges)
    except mrclam.LogFormatError as error:
        print(f"anglestate convert mrclam: {error}", file=sys.stderr)
        return 2
    print(f"{mrclam.summary(counts)} ({time.perf_counter() - start:.2f} s)")
    print(f"wrote {', '.join(str(folder / n) for n in mrclam.OUTPUTS)}")
    return 0


def register(sub, command):
    """Add `convert` and its formats to the top-level subparsers (``command``: main's _command)."""
    parser = command(
        sub,
        "convert",
        "convert MRCLAM runs to the localize log files",
        "convert a public log (an UTIAS MRCLAM run) into LANDMARKS.csv, EVENTS.csv and "
        "TRUTH.csv for `anglestate localize` (docs/logs.md)",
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
    mrc.set_defaults(func=cmd_mrclam)
    return parser
