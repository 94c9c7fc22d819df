"""EVENTS.csv read by a second process beside the localizer (logs.events.iter_events with
worker=True): the same rows, or the same error after the same rows, as read in one process.

Run as ``python -m anglestate.logs.event_reader PATH CHUNK FINITE RUNS`` (FINITE and RUNS 0
or 1): reads PATH CHUNK lines at a time as iter_events does and writes each block of rows
to stdout as

    head     five unsigned 32-bit little-endian integers: items, ints, floats, the bytes
             of an error message (0: none), 1 when the file ended after this block
    kinds    one byte per item: RUN (OdomRun), ODOM (OdomRow), BEARING (BearingRow)
    ints     signed 64-bit: a run's line and row count, an odom row's line, a bearing row's
             line, flags (1: an id, 2: a range) and id
    floats   doubles: a run's times then its displacements, an odom row's t, dx, dy, dpsi,
             a bearing row's t, bearing and range (when it has one)
    message  the LogFormatError's text (UTF-8), raised after the block's rows

(native byte order: the two processes are on one machine). SIGINT is ignored: the reader
is stopped by the process that started it.
"""

import array
import signal
import struct
import sys

RUN, ODOM, BEARING = 0, 1, 2
HEAD = struct.Struct("<IIIII")


def encode(rows, message, last):
    """One block's bytes: rows (OdomRun, OdomRow, BearingRow), the error message or None."""
    from ..runtime.localizer.rows import OdomRow, OdomRun

    kinds, ints, floats = bytearray(), array.array("q"), array.array("d")
    for row in rows:
        kind = type(row)
        if kind is OdomRun:
            kinds.append(RUN)
            ints.extend((row.line, len(row.t)))
            floats.extend(row.t)
            floats.extend(row.delta)
        elif kind is OdomRow:
            kinds.append(ODOM)
            ints.append(row.line)
            floats.extend(row[:4])
        else:
            kinds.append(BEARING)
            flags = (row.landmark is not None) | 2 * (row.range is not None)
            ints.extend((row.line, flags, 0 if row.landmark is None else row.landmark))
            floats.extend((row.t, row.bearing) if row.range is None else (row.t, row.bearing, row.range))
    text = b"" if message is None else message.encode()
    head = HEAD.pack(len(kinds), len(ints), len(floats), len(text), int(last))
    return head + bytes(kinds) + ints.tobytes() + floats.tobytes() + text


def decode(stream):
    """(rows, message or None, last) of the next block read from stream, or None at its end."""
    from ..runtime.localizer.rows import BearingRow, OdomRow, OdomRun

    head = stream.read(HEAD.size)
    if len(head) < HEAD.size:
        return None
    items, count_ints, count_floats, size, last = HEAD.unpack(head)
    kinds = stream.read(items)
    ints = array.array("q")
    ints.frombytes(stream.read(8 * count_ints))
    floats = array.array("d")
    floats.frombytes(stream.read(8 * count_floats))
    message = stream.read(size).decode() if size else None
    if len(kinds) != items or len(ints) != count_ints or len(floats) != count_floats:
        return None  # cut short: the reader stopped (its status says why)
    ints, floats = ints.tolist(), floats.tolist()
    rows, i, f = [], 0, 0
    for kind in kinds:
        if kind == RUN:
            line, count = ints[i], ints[i + 1]
            i += 2
            rows.append(OdomRun(floats[f : f + count], floats[f + count : f + 4 * count], line))
            f += 4 * count
        elif kind == ODOM:
            rows.append(OdomRow(floats[f], floats[f + 1], floats[f + 2], floats[f + 3], ints[i]))
            i += 1
            f += 4
        else:
            line, flags, landmark = ints[i : i + 3]
            i += 3
            ranged = flags & 2
            rows.append(
                BearingRow(
                    floats[f], landmark if flags & 1 else None, floats[f + 1], floats[f + 2] if ranged else None, line
                )
            )
            f += 3 if ranged else 2
    return rows, message, bool(last)


def main(argv=None):
    from . import events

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
