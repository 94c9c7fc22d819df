"""`anglestate convert rosbag` and `trajectory-to-bag` on bags this test writes with rosbags:
odometry poses to body-frame odom rows, PoseArray detections to unidentified bearings,
a trajectory round-tripped through PoseWithCovarianceStamped, and the one-line errors."""

import math

import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag2 import Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from anglestate.cli.main import main  # noqa: E402
from anglestate.logs import rosbag  # noqa: E402
from anglestate.runtime import se2  # noqa: E402

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
T0 = 1_700_000_000 * 10**9 + 250_000_000  # ns


def _header(ns, frame):
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame
    )


def _pose(x, y, yaw):
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )


def _odometry(ns, x, y, yaw):
    import numpy as np

    return T["nav_msgs/msg/Odometry"](
        header=_header(ns, "odom"),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(x, y, yaw), covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](
                linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            ),
            covariance=np.zeros(36),
        ),
    )


def _detections(ns, points):
    return T["geometry_msgs/msg/PoseArray"](header=_header(ns, "laser"), poses=[_pose(x, y, 0.0) for x, y in points])


POSES = [(0.0, 0.0, 0.0), (0.1, 0.0, 0.1), (0.2, 0.05, 3.1), (0.15, 0.1, -3.1)]  # the last turn crosses ±π
DETECTIONS = [(-1, [(1.0, 1.0)]), (50, [(2.0, 0.0), (0.0, -3.0), (0.0, 0.0)]), (100, []), (400, [(1.0, -1.0)])]


def _write_bag(path, odom=POSES, detections=DETECTIONS, odom_topic="/odom", detections_topic="/reflectors"):
    with Writer(path, version=8) as writer:
        if odom is not None:
            c = writer.add_connection(odom_topic, "nav_msgs/msg/Odometry", typestore=TS)
            for k, pose in enumerate(odom):
                ns = T0 + k * 100_000_000  # 0.1 s apart
                writer.write(c, ns, TS.serialize_cdr(_odometry(ns, *pose), "nav_msgs/msg/Odometry"))
        if detections is not None:
            c = writer.add_connection(detections_topic, "geometry_msgs/msg/PoseArray", typestore=TS)
            for ms, points in detections:
                ns = T0 + ms * 1_000_000
                writer.write(c, ns, TS.serialize_cdr(_detections(ns, points), "geometry_msgs/msg/PoseArray"))
    return path


def _rows(path):
    return [line.split(",") for line in path.read_text().splitlines() if not line.startswith("#")]


def test_odometry_poses_become_body_frame_odom_rows_and_detections_bearings(tmp_path):
    bag = _write_bag(tmp_path / "bag")
    counts = rosbag.convert(bag, tmp_path / "out")
    rows = _rows(tmp_path / "out" / "EVENTS.csv")
    assert [(r[0], r[1]) for r in rows] == [
        ("0.0", "odom"),
        ("0.05", "bearing"),
        ("0.05", "bearing"),
        ("0.1", "odom"),
        ("0.2", "odom"),
        ("0.3", "odom"),
    ]
    odom = [[float(v) for v in r[2:]] for r in rows if r[1] == "odom"]
    assert odom[0] == [0.0, 0.0, 0.0]
    for k in range(1, len(POSES)):  # start ⊕ Δ = end, the yaw through the quaternion
        expected = se2.between(POSES[k - 1], POSES[k])
        assert odom[k] == pytest.approx(expected.tolist(), abs=1e-12)
    assert odom[3][2] == pytest.approx(2 * math.pi - 6.2, abs=1e-12)  # 3.1 → -3.1 is a small left turn
    assert [r[2:] for r in rows if r[1] == "bearing"] == [["", "0.0"], ["", repr(math.atan2(-3.0, 0.0))]]
    assert counts["dropped"] == {"outside_odometry": 2, "at_sensor_origin": 1, "non_finite": 0}
    assert counts["detections"] == 5 and counts["bearing_rows"] == 2 and counts["empty_detection_messages"] == 1
    assert counts["frames"] == {"odometry_frame": "odom", "body_frame": "base_link", "sensor_frame": "laser"}
    assert counts["time_origin"] == "1700000000.250000000"


def test_the_cli_names_the_topics_and_ranges_are_a_fifth_column(tmp_path, capsys):
    bag = _write_bag(tmp_path / "bag", odom_topic="/wheel/odom", detections_topic="/nav350/reflectors")
    argv = ["convert", "rosbag", str(bag), str(tmp_path / "out"), "--odom-topic", "/wheel/odom"]
    assert main(argv + ["--detections-topic", "/nav350/reflectors", "--ranges"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("4 odometry messages on /wheel/odom -> 4 odom rows; 5 detections in 4 messages on ")
    bearings = [r for r in _rows(tmp_path / "out" / "EVENTS.csv") if r[1] == "bearing"]
    assert bearings[1][2:] == ["", repr(math.atan2(-3.0, 0.0)), "3.0"]


@pytest.mark.parametrize(
    ("kwargs", "argv", "expected"),
    [
        ({"odom": None, "detections": None}, [], "the bag is empty (no messages)"),
        ({"odom_topic": "/odometry"}, [], "no topic /odom (nav_msgs/msg/Odometry, --odom-topic); the bag's topics: "),
        ({}, ["--detections-topic", "/odom"], "topic /odom holds nav_msgs/msg/Odometry, expected geometry_msgs/msg/"),
        ({"odom": []}, [], "topic /odom has no messages (--odom-topic)"),
    ],
)
def test_a_missing_topic_an_empty_bag_a_wrong_type_are_one_line_exit_2(tmp_path, capsys, kwargs, argv, expected):
    bag = _write_bag(tmp_path / "bag", **kwargs)
    assert main(["convert", "rosbag", str(bag), str(tmp_path / "out"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"anglestate convert rosbag: {bag}: {expected}"), err


def test_not_a_bag_is_one_line(tmp_path, capsys):
    (tmp_path / "folder").mkdir()
    assert main(["convert", "rosbag", str(tmp_path / "folder"), str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "cannot be read as a ROS 2 bag" in err
    assert main(["convert", "rosbag", str(tmp_path / "nothing"), str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.strip().endswith("nothing: no such bag")


TRAJECTORY = (
    "t,x,y,psi,cov_xx,cov_xy,cov_xpsi,cov_yy,cov_ypsi,cov_psipsi,mode\n"
    "0.0,nan,nan,nan,nan,nan,nan,nan,nan,nan,lost\n"
    "0.5,1.25,-0.5,3.0,0.01,0.002,-0.001,0.02,0.003,0.0004,tracking\n"
    "1.25,1.5,-0.25,-2.5,0.011,-0.002,0.001,0.021,-0.003,0.0005,tracking\n"
)


def test_a_trajectory_round_trips_through_pose_with_covariance_stamped(tmp_path, capsys):
    (tmp_path / "trajectory.csv").write_text(TRAJECTORY)
    argv = ["convert", "trajectory-to-bag", str(tmp_path / "trajectory.csv"), str(tmp_path / "poses")]
    assert main(argv + ["--time-offset", "1248444187.886"]) == 0
    assert "wrote 2 geometry_msgs/msg/PoseWithCovarianceStamped" in capsys.readouterr().out
    poses = rosbag.read_poses(tmp_path / "poses")
    assert [p[0] for p in poses] == [1248444188_386_000_000, 1248444189_136_000_000]  # exact ns
    stamp, x, y, yaw, cov = poses[0]
    assert (x, y) == (1.25, -0.5) and yaw == pytest.approx(3.0, abs=1e-15)
    assert cov == [[0.01, 0.002, -0.001], [0.002, 0.02, 0.003], [-0.001, 0.003, 0.0004]]
    assert poses[1][3] == pytest.approx(-2.5, abs=1e-15)
    assert main(argv) == 2  # the bag exists
    assert "exists" in capsys.readouterr().err


def test_c_named_covariance_columns_and_a_missing_entry(tmp_path, capsys):
    full = "t,x,y,psi," + ",".join(f"c{i}{j}" for i in range(3) for j in range(3)) + "\n"
    full += "2.0,1.0,2.0,0.5," + ",".join(str((i + 1) * 10 + j) for i in range(3) for j in range(3)) + "\n"
    (tmp_path / "full.csv").write_text(full)
    rosbag.trajectory_to_bag(tmp_path / "full.csv", tmp_path / "bag")
    ((stamp, _x, _y, _yaw, cov),) = rosbag.read_poses(tmp_path / "bag")
    assert stamp == 2 * 10**9 and cov == [
        [10.0, 11.0, 12.0],
        [11.0, 21.0, 22.0],
        [12.0, 22.0, 32.0],
    ]  # the upper triangle
    (tmp_path / "bad.csv").write_text("t,x,y,psi,cov_xx,cov_xy,cov_yy\n0,1,2,3,4,5,6\n")
    assert main(["convert", "trajectory-to-bag", str(tmp_path / "bad.csv"), str(tmp_path / "bag2")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "line 1: expected the pose covariance columns" in err and "missing entry (x, ψ)" in err
