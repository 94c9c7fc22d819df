"""`anglestate convert mrclam` on a few synthetic lines in MRCLAM's own text format (headers,
tabs and padding as in the published files): the arc integration against a hand
computation, the barcode mapping, robots' and unknown barcodes dropped and counted,
relative decimal times, a malformed line reported with its line number."""

import json
import math

import numpy as np
import pytest

from anglestate.cli.main import main
from anglestate.logs import mrclam
from anglestate.runtime import se2

HEADER = (
    "# UTIAS Multi-Robot Cooperative Localization and Mapping Dataset\n"
    "# produced by Keith Leung (keith.leung@robotics.utias.utoronto.ca) 2009\n"
)

FILES = {
    "Barcodes.dat": HEADER + "# Barcode Data Fomat:\n# Subject #    Barcode #\n"
    "  1 \t   5\n  2 \t  14\n  6 \t  63\n  7 \t  81\n",
    "Landmark_Groundtruth.dat": HEADER + "# Landmark Groundtruth Data Fomat:\n"
    "# Subject #    x [m]    y [m]    x std-dev [m]    y std-dev [m]\n"
    "  6 \t 0.58831396 \t -4.28264845 \t 0.00004570 \t 0.00027395\n"
    "  7 \t 0.68214396 \t -4.44595833 \t 0.00005198 \t 0.00026762\n",
    "Robot2_Odometry.dat": HEADER + "# Odometry Data Fomat:\n"
    "# Time [s]    forward velocity [m/s]    angular velocity[rad/s]\n"
    "1248444187.886 \t  0.100 \t  0.500\n"
    "1248444188.086 \t  0.200 \t  0.000\n"
    "1248444188.586 \t  0.086 \t -0.398\n"
    "1248444188.586 \t  0.086 \t -0.398\n"
    "1248444188.862 \t  0.000 \t  0.000\n",
    "Robot2_Measurement.dat": HEADER + "# Measurement Data Fomat:\n"
    "# Time [s]    Subject #    range [m]    bearing [rad]\n"
    "1248444187.800 \t  63 \t  7.051 \t -0.036\n"
    "1248444188.086 \t  81 \t  7.234 \t -0.017\n"
    "1248444188.086 \t  63 \t  7.100 \t  0.010\n"
    "1248444188.500 \t   5 \t  2.758 \t  0.180\n"
    "1248444188.600 \t  34 \t  4.617 \t  0.352\n"
    "1248444188.700 \t   5 \t  3.548 \t  0.478\n",
    "Robot2_Groundtruth.dat": HEADER + "# Robot Groundtruth Data Fomat:\n"
    "# Time [s]    x [m]    y [m]    orientation [rad]\n"
    "1248444187.103 \t 2.64244640 \t 2.53304620 \t -1.67250000\n"
    "1248444187.886 \t 2.64245370 \t 2.53304640 \t -1.67240000\n",
}


def _run(tmp_path, files=FILES, ranges=False):
    data = tmp_path / "data"
    data.mkdir(exist_ok=True)
    for name, text in files.items():
        (data / name).write_text(text)
    return mrclam.convert(data, 2, tmp_path / "out", ranges=ranges), tmp_path / "out"


def _rows(path):
    return [line.split(",") for line in path.read_text().splitlines() if not line.startswith("#")]


def test_odometry_is_the_exact_arc_of_each_interval_and_times_are_relative_decimals(tmp_path):
    _counts, out = _run(tmp_path)
    odom = [row for row in _rows(out / "EVENTS.csv") if row[1] == "odom"]
    assert [row[0] for row in odom] == ["0.0", "0.2", "0.7", "0.7", "0.976"]  # exact, not 0.9760000705
    assert odom[0][2:] == ["0.0", "0.0", "0.0"]  # the first stamp: a zero displacement
    # 0.1 m/s and 0.5 rad/s over 0.2 s: s = 0.02 m, theta = 0.1 rad
    s, theta = 0.02, 0.1
    hand = (s * math.sin(theta) / theta, s * 2 * math.sin(theta / 2) ** 2 / theta, theta)  # (1 - cos)/theta
    got = [float(v) for v in odom[1][2:]]
    assert got == pytest.approx(hand, rel=1e-14, abs=1e-18)
    assert got == pytest.approx(se2.exp([s, 0.0, theta]).tolist(), rel=1e-15, abs=1e-18)
    assert odom[2][2:] == [repr(0.2 * 0.5), "0.0", "0.0"]  # straight: 0.2 m/s for 0.5 s
    assert odom[3][2:] == ["0.0", "0.0", "0.0"]  # a repeated stamp: dt = 0
    expected = se2.exp([0.086 * 0.276, 0.0, -0.398 * 0.276]).tolist()  # the repeated row's twist over 0.276 s
    assert [float(v) for v in odom[4][2:]] == pytest.approx(expected, rel=1e-15, abs=1e-18)


def test_barcodes_map_to_landmark_ids_and_the_others_are_counted(tmp_path):
    counts, out = _run(tmp_path)
    bearings = [row for row in _rows(out / "EVENTS.csv") if row[1] == "bearing"]
    # barcode 81 -> subject 7, 63 -> 6; at the odometry stamp 0.2, after the odom row
    assert bearings == [["0.2", "bearing", "7", "-0.017"], ["0.2", "bearing", "6", "0.01"]]
    dropped = counts["dropped"]
    assert dropped == {"robot_subjects": {"1": 2}, "unknown_barcodes": {"34": 1}, "outside_odometry": 1}
    assert counts["bearing_rows"] == 2 and counts["measurements"] == 6 and counts["odometry_rows"] == 5
    assert json.loads((out / "convert.json").read_text()) == counts
    assert counts["time_origin"] == "1248444187.886"
    assert (out / "LANDMARKS.csv").read_text() == "id,x,y\n6,0.58831396,-4.28264845\n7,0.68214396,-4.44595833\n"
    assert (
        out / "TRUTH.csv"
    ).read_text() == "t,x,y,psi\n-0.783,2.6424464,2.5330462,-1.6725\n0.0,2.6424537,2.5330464,-1.6724\n"


def test_events_are_in_time_order_with_odometry_first_at_a_shared_stamp(tmp_path):
    _counts, out = _run(tmp_path)
    rows = _rows(out / "EVENTS.csv")
    assert [(row[0], row[1]) for row in rows] == [
        ("0.0", "odom"),
        ("0.2", "odom"),
        ("0.2", "bearing"),
        ("0.2", "bearing"),
        ("0.7", "odom"),
        ("0.7", "odom"),
        ("0.976", "odom"),
    ]


def test_the_output_is_the_same_bytes_twice_and_ranges_are_an_extra_column(tmp_path):
    _run(tmp_path)
    first = {n: (tmp_path / "out" / n).read_bytes() for n in mrclam.OUTPUTS}
    _run(tmp_path)
    assert first == {n: (tmp_path / "out" / n).read_bytes() for n in mrclam.OUTPUTS}
    _counts, out = _run(tmp_path, ranges=True)
    bearings = [row for row in _rows(out / "EVENTS.csv") if row[1] == "bearing"]
    assert bearings[0] == ["0.2", "bearing", "7", "-0.017", "7.234"]


def test_the_cli_prints_one_summary_line_and_writes_the_files(tmp_path, capsys):
    _run(tmp_path)
    assert main(["convert", "mrclam", str(tmp_path / "data"), "2", str(tmp_path / "cli")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("robot 2: 5 odom rows, 2 bearings of 6 measurements to 2 landmarks, 2 truth rows;")
    assert "dropped 2 of robots (1: 2), 1 of unknown barcodes (34: 1), 1 outside the odometry" in lines[0]
    for name in mrclam.OUTPUTS:
        assert (tmp_path / "cli" / name).read_bytes() == (tmp_path / "out" / name).read_bytes()


@pytest.mark.parametrize(
    ("name", "line", "replacement", "expected"),
    [
        ("Robot2_Odometry.dat", 7, "1248444188.086 \t  0.200", "line 7: expected 3 fields"),
        ("Robot2_Odometry.dat", 6, "1248444187.886 \t  fast \t  0.500", "line 6: expected a finite number for the"),
        ("Robot2_Odometry.dat", 8, "1248444188.000 \t  0.1 \t  0.0", "line 8: expected time stamps in order"),
        ("Robot2_Measurement.dat", 9, "1248444188.500 \t 5.5 \t 2.758 \t 0.180", "line 9: expected a non-negative"),
        ("Robot2_Groundtruth.dat", 5, "1248444187.103 \t nan \t 2.5 \t -1.6", "line 5: expected a finite number"),
        ("Barcodes.dat", 6, "  1 \t   5 \t 7", "line 6: expected 2 fields"),
        ("Landmark_Groundtruth.dat", 5, "  6 \t 0.58 \t -4.28", "line 5: expected 5 fields"),
    ],
)
def test_a_malformed_line_is_one_line_naming_the_file_and_line_exit_2(
    tmp_path, capsys, name, line, replacement, expected
):
    files = dict(FILES)
    lines = files[name].splitlines()
    lines[line - 1] = replacement
    files[name] = "\n".join(lines) + "\n"
    with pytest.raises(mrclam.LogFormatError, match=expected):
        _run(tmp_path, files)
    assert main(["convert", "mrclam", str(tmp_path / "data"), "2", str(tmp_path / "cli")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"anglestate convert mrclam: {tmp_path / 'data' / name}: {expected}")


def test_a_missing_file_is_named(tmp_path, capsys):
    files = {k: v for k, v in FILES.items() if k != "Robot2_Measurement.dat"}
    data = tmp_path / "data"
    data.mkdir()
    for name, text in files.items():
        (data / name).write_text(text)
    assert main(["convert", "mrclam", str(data), "2", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"anglestate convert mrclam: {data / 'Robot2_Measurement.dat'}: no such file "
        "(the MRCLAM run's measurement: time, barcode, range, bearing)"
    )
    assert main(["convert", "mrclam", str(data), "3", str(tmp_path / "out")]) == 2
    assert "Robot3_Odometry.dat: no such file" in capsys.readouterr().err


def test_the_speed_law_scales_the_commanded_speed_and_is_recorded(tmp_path):
    """--speed-law A,T integrates A·v·max(0, 1 − T·|ω|) (ω unchanged): checked on the first
    interval by hand, and on a turn fast enough that the law stops the robot."""
    counts, out = _run(tmp_path)
    law = mrclam.convert(tmp_path / "data", 2, tmp_path / "law", speed_law=(1.04, 1.5))
    plain = [row for row in _rows(out / "EVENTS.csv") if row[1] == "odom"]
    scaled = [row for row in _rows(tmp_path / "law" / "EVENTS.csv") if row[1] == "odom"]
    s, theta = 1.04 * 0.1 * (1.0 - 1.5 * 0.5) * 0.2, 0.5 * 0.2
    assert [float(v) for v in scaled[1][2:]] == pytest.approx(se2.exp([s, 0.0, theta]).tolist(), rel=1e-15)
    assert float(scaled[2][2]) == pytest.approx(1.04 * float(plain[2][2]), rel=1e-15)  # straight: a·v
    assert law["speed_law"] == {"a": 1.04, "T_s": 1.5} and counts["speed_law"] is None
    mrclam.convert(tmp_path / "data", 2, tmp_path / "stop", speed_law=(1.0, 3.0))  # 1 − 3·0.5 < 0
    stopped = [row for row in _rows(tmp_path / "stop" / "EVENTS.csv") if row[1] == "odom"]
    assert stopped[1][2:4] == ["0.0", "0.0"] and float(stopped[1][4]) == pytest.approx(0.1)


@pytest.mark.parametrize("text", ["1.04", "0,1", "1,-1", "a,b", "nan,1"])
def test_a_bad_speed_law_is_refused_naming_it(tmp_path, capsys, text):
    data = tmp_path / "data"
    data.mkdir()
    for name, body in FILES.items():
        (data / name).write_text(body)
    with pytest.raises(SystemExit) as exit_info:
        main(["convert", "mrclam", str(data), "2", str(tmp_path / "out"), "--speed-law", text])
    assert exit_info.value.code == 2
    assert "speed law" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_fit_speed_law_recovers_the_law_of_a_synthetic_run(tmp_path):
    """A robot that drives a·v·(1 − T·|ω|) 0.2 s after each command: the fit gives a and T
    back from its ground truth, to twice the fit's own bias on it."""
    a, t_law, delay, dt = 1.04, 1.05, 0.2, 0.05
    rng = np.random.default_rng(5)
    times = np.arange(0.0, 200.0, dt)
    v = np.repeat(rng.uniform(0.05, 0.25, len(times) // 40 + 1), 40)[: len(times)]
    w = np.repeat(rng.uniform(-0.5, 0.5, len(times) // 40 + 1), 40)[: len(times)]
    fine = 0.005  # the truth integrated exactly (an arc per fine step) at 200 Hz
    now = fine * np.arange(int(200.0 / fine))
    i = np.maximum(np.searchsorted(times, now - delay, side="right") - 1, 0)
    moving = now >= delay
    speed = np.where(moving, a * v[i] * np.maximum(0.0, 1.0 - t_law * np.abs(w[i])), 0.0) * fine
    turn = np.where(moving, w[i], 0.0) * fine
    heading = np.concatenate([[0.0], np.cumsum(turn)[:-1]])  # at the start of each step
    along, across = speed * np.sinc(turn / np.pi), speed * (1.0 - np.cos(turn)) / np.where(turn == 0, 1.0, turn)
    step_x = np.cos(heading) * along - np.sin(heading) * across
    step_y = np.sin(heading) * along + np.cos(heading) * across
    x = np.concatenate([[0.0], np.cumsum(step_x)[:-1]])
    y = np.concatenate([[0.0], np.cumsum(step_y)[:-1]])
    truth = list(zip(now, x, y, np.angle(np.exp(1j * heading))))
    data = tmp_path / "data"
    data.mkdir()
    base = 1248444187.0
    (data / "Robot1_Odometry.dat").write_text(
        HEADER + "".join(f"{base + s:.3f}\t{vi:.5f}\t{wi:.5f}\n" for s, vi, wi in zip(times, v, w))
    )
    (data / "Robot1_Groundtruth.dat").write_text(
        HEADER + "".join(f"{base + s:.3f}\t{x:.8f}\t{y:.8f}\t{p:.8f}\n" for s, x, y, p in truth[::2])
    )
    fitted_a, fitted_t, windows = mrclam.fit_speed_law(data, 1, delay=delay)
    assert windows > 300
    # the fit's own bias on this noise-free run (the chord of a 0.5 s window): 1.2e-4 in a, 2.5e-3 in T
    assert fitted_a == pytest.approx(a, abs=5e-4) and fitted_t == pytest.approx(t_law, abs=5e-3)


def test_fit_speed_law_refuses_a_run_too_short_to_fit(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    (data / "Robot1_Odometry.dat").write_text(HEADER + "".join(f"{100.0 + 0.1 * k:.3f}\t0.1\t0.0\n" for k in range(40)))
    (data / "Robot1_Groundtruth.dat").write_text(
        HEADER + "".join(f"{100.0 + 0.01 * k:.3f}\t{0.001 * k:.6f}\t0.0\t0.0\n" for k in range(400))
    )
    with pytest.raises(mrclam.LogFormatError, match="windows, at least 20 needed"):
        mrclam.fit_speed_law(data, 1)
