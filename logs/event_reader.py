"""EVENTS.csv read by a second process beside the localizer (logs.events.iter_events with
worker=True): the same rows, or the same error after the same rows, as read in one process.

Run as ``python -m anglestate.logs.event_reader PATH CHUNK FINITE RUNS`` (FINITE and RUNS 0
or 1): reads PATH CHUNK lines at a time as iter_events does and writes the rows to stdout
in blocks (logs.row_blocks). SIGINT is ignored: the reader is stopped by the process that
started it.
"""

import signal
import sys

from . import events
from .row_blocks import encode


def main(argv=None):
    path, chunk, finite, runs = (sys.argv[1:] if argv is None else argv)[:4]
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    out = sys.stdout.buffer
    rows = []
    try:
        for row in events.iter_events(path, finite=finite == "1", chunk=int(chunk), runs=runs == "1"):
            rows.append(row)
            if len(rows) >= 1024:
                out.write(encode(rows, None, False))
                rows = []
        out.write(encode(rows, None, True))
    except events.LogFormatError as error:
        out.write(encode(rows, str(error), True))
    except BrokenPipeError:  # the localizer stopped reading
        return 0
    out.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
