"""The pinned files of `anglestate localize` (logs/events.py): writers and readers round
trip bit for bit, optional headers and comments, the extensions (range column, twist rows).
CONFIG.toml: tests/test_localizer_config.py."""

import math

import numpy as np
import pytest

from anglestate.logs import events as ev


def test_events_round_trip_bit_for_bit(tmp_path):
    rng = np.random.default_rng(1)
    rows = []
    for k in range(200):
        t = 0.01 * k + float(rng.uniform(0, 1e-3))
        if k % 3:
            rows.append(ev.OdomRow(t, *map(float, rng.normal(size=3) * [0.01, 0.001, 0.02])))
        else:
            ident = None if k % 2 else int(rng.integers(6, 21))
            rows.append(ev.BearingRow(t, ident, float(rng.uniform(-math.pi, math.pi))))
    rows.append(ev.BearingRow(3.0, 7, -0.5, 2.25))
    path = tmp_path / "EVENTS.csv"
    ev.write_events(path, rows, comments=["made by a test"], header=True)
    back = ev.read_events(path)
    assert [r._replace(line=0) for r in back] == rows
    assert path.read_text().startswith("# made by a test\nt,kind")


def test_tuples_in_column_order_are_written_as_rows(tmp_path):
    path = tmp_path / "EVENTS.csv"
    ev.write_events(path, [(0.0, "odom", 0.0, 0.0, 0.0), (0.5, "bearing", None, 0.25), (0.5, "bearing", 6, 0.5, 3.0)])
    assert path.read_text() == "0.0,odom,0.0,0.0,0.0\n0.5,bearing,,0.25\n0.5,bearing,6,0.5,3.0\n"


def test_landmarks_and_truth_round_trip(tmp_path):
    xy = np.array([[0.58831396, -4.28264845], [0.1 + 0.2, 1e-17], [-3.0, 2.0]])
    ev.write_landmarks(tmp_path / "L.csv", [6, 7, 8], xy)
    ids, back = ev.read_landmarks(tmp_path / "L.csv")
    assert ids == [6, 7, 8] and np.array_equal(back, xy)
    t = np.array([0.0, 0.1, 0.2])
    poses = np.array([[1.0, 2.0, 3.0], [1.1, 2.1, -3.1], [1.2, 2.2, 0.0]])
    ev.write_truth(tmp_path / "T.csv", t, poses)
    tb, pb = ev.read_truth(tmp_path / "T.csv")
    assert np.array_equal(tb, t) and np.array_equal(pb, poses)


def test_headers_comments_and_blank_lines_are_optional(tmp_path):
    path = tmp_path / "L.csv"
    path.write_text("# a map\n\n6, 0.5, 1.0  # the door\n7,1,2\n\n8,-1,0\n")
    ids, xy = ev.read_landmarks(path)
    assert ids == [6, 7, 8] and xy.tolist() == [[0.5, 1.0], [1.0, 2.0], [-1.0, 0.0]]


def test_a_twist_row_is_the_exact_arc_since_the_previous_motion_row(tmp_path):
    path = tmp_path / "EVENTS.csv"
    path.write_text("0.0,odom,0,0,0\n0.5,twist,0.2,0.4\n")
    rows = ev.read_events(path)
    dx, dy, dpsi = rows[1].dx, rows[1].dy, rows[1].dpsi
    theta, s = 0.2, 0.1
    assert math.isclose(dpsi, theta) and math.isclose(dx, s * math.sin(theta) / theta)
    assert math.isclose(dy, s * (1 - math.cos(theta)) / theta)


def test_nan_is_kept_for_the_localizer_to_name_unless_refused(tmp_path):
    path = tmp_path / "EVENTS.csv"
    path.write_text("0.0,odom,0,0,0\n0.5,bearing,6,nan\n")
    assert math.isnan(ev.read_events(path)[1].bearing)
    with pytest.raises(ev.LogFormatError, match=r"EVENTS\.csv:2: expected a finite a bearing"):
        ev.read_events(path, finite=True)


def test_trajectory_round_trip(tmp_path):
    cov = np.array([[1e-4, 2e-6, 3e-6], [2e-6, 4e-4, 5e-6], [3e-6, 5e-6, 1e-3]])
    rows = [(0.0, None, None, "searching"), (0.1, np.array([1.0, 2.0, 0.5]), cov, "tracking")]
    ev.write_trajectory(tmp_path / "trajectory.csv", rows)
    text = (tmp_path / "trajectory.csv").read_text().splitlines()
    assert text[0].startswith("t,x,y,psi,cov_xx,cov_xy,cov_xpsi,cov_yy,cov_ypsi,cov_psipsi")
    t, poses, covs, modes = ev.read_trajectory(tmp_path / "trajectory.csv")
    assert np.isnan(poses[0]).all() and np.array_equal(poses[1], rows[1][1]) and np.array_equal(covs[1], cov)
    assert modes == ["searching", "tracking"]


def test_every_row_form_reads_the_same_in_any_chunk(tmp_path):
    """EVENTS.csv read a block at a time (an ASCII block field by field, any other line by
    line): the same rows and line numbers whatever the chunk, through a header, CRLF, blank
    lines, spaces, upper-case kinds, leading zeros, an empty range, inf, a twist row and a
    comment at the end of a row."""
    text = (
        "t,kind,a,b,c\r\n0.0,odom,0,0,0\n\n0.1,bearing,11,0.5\n0.1,bearing,,0.25,3.5\r\n"
        "0.2, odom ,1e-3,-0.0,.5\n0.3,ODOM,1,2,0.1\n0.4,bearing,007,0.5,\n0.5,odom,inf,0,0\n"
        "0.7,twist,0.2,0\n0.8,bearing,11,0.5 # seen\n0.9,bearing,6.0,-1E-1\n"
    )
    path = tmp_path / "EVENTS.csv"
    path.write_bytes(text.encode())
    expected = [
        ev.OdomRow(0.0, 0.0, 0.0, 0.0, 2),
        ev.BearingRow(0.1, 11, 0.5, None, 4),
        ev.BearingRow(0.1, None, 0.25, 3.5, 5),
        ev.OdomRow(0.2, 1e-3, 0.0, 0.5, 6),
        ev.OdomRow(0.3, 1.0, 2.0, 0.1, 7),
        ev.BearingRow(0.4, 7, 0.5, None, 8),
        ev.OdomRow(0.5, math.inf, 0.0, 0.0, 9),
        ev.OdomRow(0.7, *ev.arc(0.2, 0.0, 0.7 - 0.5), 10),
        ev.BearingRow(0.8, 11, 0.5, None, 11),
        ev.BearingRow(0.9, 6, -0.1, None, 12),
    ]
    for chunk in (1, 2, 3, 5, 64):
        rows = list(ev.iter_events(path, chunk=chunk))
        assert rows == expected and [r.line for r in rows] == [r.line for r in expected], chunk
    with pytest.raises(ev.LogFormatError, match=r"EVENTS\.csv:9: expected a finite dx \(m\) in column 3, got 'inf'$"):
        ev.read_events(path, finite=True)
