"""trajectory.csv's text: its header, its rows' format, and the second process that formats
them beside the localizer (logs.events.TrajectoryWriter(worker=True)).

Run as ``python -m anglestate.logs.trajectory_text PATH``: writes the header to PATH, then
reads blocks from stdin until it closes, each <n rows, bytes of modes> (two unsigned 32-bit
little-endian integers), n × FIELDS doubles (native order) and the modes ("\\n"-joined
ASCII), and appends their lines. SIGINT is ignored: the writer closes stdin and waits (a
run stopped by Ctrl-C leaves no half-written file beside it: cli/outputs.Staging). On an
error writing PATH it prints one line to stderr and exits with status 2. Imports nothing
heavy (no numpy): it starts in a few tens of milliseconds.
"""

import array
import signal
import struct
import sys

HEADER = ("t", "x", "y", "psi", "cov_xx", "cov_xy", "cov_xpsi", "cov_yy", "cov_ypsi", "cov_psipsi", "mode")
"""trajectory.csv's columns: the pose, the upper triangle of its covariance (row-major),
and the localizer's state ("tracking", "lost" before a pose is known or after a loss)."""

FIELDS = 10
"""The floats of a row: t, the pose, the covariance's upper triangle."""

_ROW = "%r," + ",".join(["%.17g"] * (FIELDS - 1)) + ",%s\n"
BLOCK = struct.Struct("<II")
"""A block's head: its rows, the bytes of its modes."""


def formatted(values, modes):
    """The lines (one str) of rows given as ``values``, FIELDS floats per row in one flat
    array('d') or 1-D numpy array, and their modes: t by repr (the log's own text when it was written shortest), the
    pose and covariance with 17 significant digits (%.17g: each reads back as the same
    double, and formats faster than the shortest text); a pose not known yet is NaN,
    written nan."""
    floats = values.tolist()
    count = len(modes)
    fields = [None] * ((FIELDS + 1) * count)  # each row's floats, then its mode: one % for all
    for k in range(FIELDS):
        fields[k :: FIELDS + 1] = floats[k::FIELDS]
    fields[FIELDS :: FIELDS + 1] = modes
    return (_ROW * count) % tuple(fields)


def _read(stream, size):
    data = stream.read(size)
    if len(data) != size:
        raise EOFError(f"a block cut short ({len(data)} of {size} bytes)")
    return data


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stream = sys.stdin.buffer
    try:
        with open(argv[0], "w", encoding="utf-8", newline="") as handle:
            handle.write(",".join(HEADER) + "\n")
            while True:
                head = stream.read(BLOCK.size)
                if not head:
                    return 0
                if len(head) != BLOCK.size:
                    raise EOFError(f"a block's head cut short ({len(head)} of {BLOCK.size} bytes)")
                count, size = BLOCK.unpack(head)
                values = array.array("d")
                values.frombytes(_read(stream, 8 * FIELDS * count))
                modes = _read(stream, size).decode("ascii").split("\n") if count else []
                handle.write(formatted(values, modes))
    except (OSError, EOFError) as error:
        print(f"{argv[0]}: {getattr(error, 'strerror', None) or error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
