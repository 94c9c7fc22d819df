"""The blocks of rows the event reader process sends (logs.event_reader) and
logs.events.iter_events(worker=True) takes: ``encode`` and ``decode``.

    head     five unsigned 32-bit little-endian integers: items, ints, floats, the bytes
             of an error message (0: none), 1 when the file ended after this block
    kinds    one byte per item: RUN (OdomRun), ODOM (OdomRow), BEARING (BearingRow)
    ints     signed 64-bit: a run's line and row count, an odom row's line, a bearing row's
             line, flags (1: an id, 2: a range) and id
    floats   doubles: a run's times then its displacements, an odom row's t, dx, dy, dpsi,
             a bearing row's t, bearing and range (when it has one)
    message  the LogFormatError's text (UTF-8), raised after the block's rows

(native byte order: the two processes are on one machine).
"""

import array
import struct

from ..runtime.localizer.rows import BearingRow, OdomRow, OdomRun

RUN, ODOM, BEARING = 0, 1, 2
HEAD = struct.Struct("<IIIII")


def encode(rows, message, last):
    """One block's bytes: rows (OdomRun, OdomRow, BearingRow), the error message or None."""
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
