"""Reading recordings (real fixtures and synthetic bags) and resampling them."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from coopuq.data.recordings import (
    RecordingError,
    RecordingWarning,
    list_topics,
    read_odometry,
    read_scans,
    read_tf_poses,
)
from coopuq.data.resample import (
    interpolate_poses,
    resample_beams,
    resample_times,
    valid_returns,
)
from coopuq.data.schema import BeamLayout
from coopuq.geometry import frame_to_world, wrap_angle
from coopuq.sim.lidar import beam_angles
from tests.conftest import REAL_FIXTURES

REAL = REAL_FIXTURES
HOKUYO1 = REAL / "hokuyo_indoor_ros1.bag"
HOKUYO2 = REAL / "hokuyo_indoor_ros2.mcap"
BAD_INDEX = REAL / "hokuyo_indoor_ros1_bad_index.bag"
NARROW = REAL / "safety_scanner_narrow_fov_ros2.mcap"
LAYOUT = BeamLayout(angles=beam_angles(720), max_range=7.0)

needs_fixtures = pytest.mark.skipif(
    not REAL.is_dir(), reason=f"real recordings not found at {REAL} (a checkout without shared/)"
)


def _assert_one_line(err: pytest.ExceptionInfo, *parts: str) -> None:
    text = str(err.value)
    assert "\n" not in text and len(text) < 400, text
    for part in parts:
        assert part in text, text


# --- the real fixtures -------------------------------------------------------------------


@needs_fixtures
def test_hokuyo_ros1_bag() -> None:
    scans = read_scans(HOKUYO1)
    assert scans.topic == "/scan" and scans.frame_id == "laser"
    assert scans.ranges.shape == (360, 681) and scans.ranges.dtype == np.float32
    assert scans.stamps.dtype == np.float64 and np.all(np.diff(scans.stamps) > 0)
    assert scans.stamps[-1] - scans.stamps[0] == pytest.approx(35.8, abs=0.05)
    angle_max = scans.angle_min + 680 * scans.angle_increment
    assert scans.angle_min == pytest.approx(-2.086, abs=1e-3)
    assert angle_max == pytest.approx(2.086, abs=1e-3)
    assert (scans.range_min, scans.range_max) == pytest.approx((0.02, 5.6))
    assert np.mean(scans.ranges == 0.0) == pytest.approx(0.05, abs=0.01)
    assert scans.messages_per_scan == 1
    assert list_topics(HOKUYO1) == {"/scan": "sensor_msgs/msg/LaserScan"}


@needs_fixtures
def test_ros2_mcap_is_the_same_recording() -> None:
    ros1, ros2 = read_scans(HOKUYO1), read_scans(HOKUYO2)
    assert np.array_equal(ros1.ranges, ros2.ranges)
    assert np.array_equal(ros1.stamps, ros2.stamps)
    assert (ros1.angle_min, ros1.angle_increment) == (ros2.angle_min, ros2.angle_increment)


@needs_fixtures
def test_bad_index_bag_is_recovered_by_a_sequential_scan() -> None:
    # rosbags' reader fails on this file's index (an AssertionError deep inside it); the
    # chunks themselves are intact, so every message comes back, with a warning.
    with pytest.warns(RecordingWarning, match="index is unusable"):
        recovered = read_scans(BAD_INDEX)
    good = read_scans(HOKUYO1)
    assert recovered.ranges.shape == (360, 681)
    assert np.array_equal(recovered.ranges, good.ranges)
    assert np.array_equal(recovered.stamps, good.stamps)
    assert recovered.frame_id == "laser"  # written "/laser" by the old driver


@needs_fixtures
def test_narrow_fov_scanner_fragments_are_reassembled() -> None:
    # The fixture README describes only the first message. The PSEN scanner publishes each
    # revolution (2750 beams of 0.1 deg over -2.40..2.40 rad, 275 deg) as 6 messages of
    # 500, 500, 500, 500, 500 and 250 beams; 794 messages = 132 whole revolutions plus 2
    # fragments of a revolution cut off at the end of the recording.
    with AnyReader([NARROW]) as reader:
        conns = [c for c in reader.connections if c.topic == "/laser_scanner/scan"]
        raw = [reader.deserialize(d, c.msgtype) for c, _, d in reader.messages(connections=conns)]
    assert len(raw) == 794
    assert len(raw[0].ranges) == 500
    assert raw[0].angle_min == pytest.approx(-2.40, abs=1e-3)
    assert raw[0].angle_max == pytest.approx(-1.53, abs=2e-3)

    with pytest.warns(RecordingWarning, match="dropped 1 revolution"):
        scans = read_scans(NARROW)
    assert scans.messages_per_scan == 6
    assert scans.ranges.shape == (132, 2750)
    assert scans.frame_id == "laser_1_scan" and scans.range_max == 40.0
    assert scans.angle_min == pytest.approx(-2.40, abs=1e-3)
    assert scans.angle_min + 2749 * scans.angle_increment == pytest.approx(2.398, abs=1e-3)
    for i in (0, 57, 131):
        expected = np.concatenate([m.ranges for m in raw[6 * i : 6 * i + 6]])
        assert np.array_equal(scans.ranges[i], expected)
        stamp = raw[6 * i].header.stamp
        assert scans.stamps[i] == pytest.approx(stamp.sec + 1e-9 * stamp.nanosec, abs=1e-6)
    # Header stamps are regular (one revolution per ~30 ms); delivery was in bursts.
    assert np.median(np.diff(scans.stamps)) == pytest.approx(0.030, abs=0.001)


@needs_fixtures
def test_narrow_fov_resampled_to_10_hz_and_720_beams() -> None:
    with pytest.warns(RecordingWarning):
        scans = read_scans(NARROW)
    ticks, index = resample_times(scans.stamps, rate_hz=10.0)
    assert scans.stamps[-1] - scans.stamps[0] == pytest.approx(3.93, abs=0.01)
    assert len(ticks) == 40 and np.allclose(np.diff(ticks), 0.1)
    assert np.all(scans.stamps[index] <= ticks + 1e-9)
    assert np.all(ticks - scans.stamps[index] < 0.031)

    out = resample_beams(
        scans.ranges[index],
        scans.angle_min,
        scans.angle_increment,
        scans.range_min,
        scans.range_max,
        LAYOUT,
    )
    assert out.shape == (40, 720) and out.dtype == np.float32
    angle_max = scans.angle_min + 2749 * scans.angle_increment
    half = math.pi / 720  # half a target increment
    outside = (LAYOUT.angles < scans.angle_min - half) | (LAYOUT.angles > angle_max + half)
    inside = (LAYOUT.angles > scans.angle_min + half) & (LAYOUT.angles < angle_max - half)
    assert outside.sum() > 150 and np.all(out[:, outside] == 7.0)
    assert np.all(out[:, inside] < 1.0)  # a test bench: everything within 0.8 m


@needs_fixtures
def test_tf_static_of_the_narrow_fov_recording() -> None:
    stamps, poses = read_tf_poses(NARROW, "laser_1_mount_link", "laser_1_scan")
    assert stamps.shape == (1,) and poses.shape == (1, 3)
    assert poses[0] == pytest.approx([0.051, -0.0015, 0.0], abs=1e-9)
    # The scan frame is rolled by pi (mounted upside down); inverting keeps yaw 0.
    _, inverse = read_tf_poses(NARROW, "/laser_1_scan", "laser_1_mount_link")
    assert inverse[0] == pytest.approx([-0.051, -0.0015, 0.0], abs=1e-9)
    with pytest.raises(RecordingError) as err:
        read_tf_poses(NARROW, "odom", "laser_1")
    _assert_one_line(err, "'odom'", "laser_1_mount_link")


@needs_fixtures
def test_missing_topic_names_it_and_lists_the_others() -> None:
    with pytest.raises(RecordingError) as err:
        read_scans(NARROW, topic="/front/scan")
    _assert_one_line(err, str(NARROW), "'/front/scan'", "/laser_scanner/scan", "/tf_static")
    with pytest.raises(RecordingError) as err:
        read_odometry(HOKUYO1, "/odom")
    _assert_one_line(err, "'/odom'", "/scan (sensor_msgs/msg/LaserScan)")
    with pytest.raises(RecordingError) as err:
        read_odometry(HOKUYO1, "/scan")
    _assert_one_line(err, "not nav_msgs/msg/Odometry")
    with pytest.raises(RecordingError) as err:
        read_tf_poses(HOKUYO1, "odom", "laser")
    _assert_one_line(err, "no TF topic")


@needs_fixtures
@pytest.mark.parametrize("name", [HOKUYO1.name, HOKUYO2.name, NARROW.name])
@pytest.mark.parametrize("fraction", [0.5, 0.9])
def test_truncated_recordings_fail_in_one_line(tmp_path: Path, name: str, fraction: float) -> None:
    data = (REAL / name).read_bytes()
    cut = tmp_path / name
    cut.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(RecordingError) as err:
        read_scans(cut)
    _assert_one_line(err, str(cut))


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [
        ("garbage.bag", b"this is not a bag\n" * 50, "not a ROS 1 bag"),
        ("garbage.mcap", b"\x00\x01\x02" * 100, "not a ROS 1 bag"),
        ("empty.db3", b"", "empty"),
        ("fake.mcap", b"\x89MCAP0\r\n" + b"\x00" * 64, "unreadable"),
        ("header_only.bag", b"#ROSBAG V2.0\n" + b"\xff" * 64, ""),
    ],
)
def test_files_that_are_not_recordings(tmp_path: Path, name: str, content: bytes, expected: str):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(RecordingError) as err:
        read_scans(path)
    _assert_one_line(err, str(path), expected)


def test_missing_path_and_plain_directory(tmp_path: Path) -> None:
    with pytest.raises(RecordingError) as err:
        list_topics(tmp_path / "nope.bag")
    _assert_one_line(err, "no such file")
    with pytest.raises(RecordingError) as err:
        list_topics(tmp_path)
    _assert_one_line(err, "metadata.yaml")


# --- synthetic bags with odometry and TF ---------------------------------------------------

TF_MSG = "geometry_msgs/TransformStamped[] transforms"


def _quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _header(ts, ns: int, frame: str):
    time = ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    names = [name for name, _ in ts.fielddefs["std_msgs/msg/Header"][1]]
    extra = {"seq": 0} if "seq" in names else {}
    return ts.types["std_msgs/msg/Header"](stamp=time, frame_id=frame, **extra)


def _pose(ts, x: float, y: float, z: float, yaw: float):
    t = ts.types
    q = t["geometry_msgs/msg/Quaternion"](*_quat(yaw))
    return t["geometry_msgs/msg/Pose"](t["geometry_msgs/msg/Point"](x, y, z), q)


def _odometry(ts, ns: int, x: float, y: float, yaw: float):
    t = ts.types
    zero = t["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.0)
    return t["nav_msgs/msg/Odometry"](
        header=_header(ts, ns, "odom"),
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](_pose(ts, x, y, 0.0, yaw), np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            t["geometry_msgs/msg/Twist"](zero, zero), np.zeros(36)
        ),
    )


def _tf(ts, ns: int, parent: str, child: str, x: float, y: float, z: float, yaw: float):
    t = ts.types
    transform = t["geometry_msgs/msg/Transform"](
        t["geometry_msgs/msg/Vector3"](x, y, z), t["geometry_msgs/msg/Quaternion"](*_quat(yaw))
    )
    stamped = t["geometry_msgs/msg/TransformStamped"](_header(ts, ns, parent), child, transform)
    return t["tf2_msgs/msg/TFMessage"]([stamped])


def _scan(ts, ns: int, ranges: np.ndarray):
    return ts.types["sensor_msgs/msg/LaserScan"](
        header=_header(ts, ns, "laser"),
        angle_min=-1.0,
        angle_max=1.0,
        angle_increment=0.5,
        time_increment=0.0,
        scan_time=0.1,
        range_min=0.1,
        range_max=10.0,
        ranges=ranges.astype(np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


T0 = 1_700_000_000 * 10**9
ODOM_T = T0 + np.arange(20) * 10**8  # 10 Hz
ODOM_POSE = np.column_stack([0.1 * np.arange(20), 0.05 * np.arange(20), 2.5 + 0.1 * np.arange(20)])
MAP_T = T0 + np.array([0, 9, 19]) * 10**8  # map → odom at a lower rate, x = 1 + 0.1 s


def _messages(ts) -> list[tuple[str, str, int, object]]:
    """(topic, type, log time ns, message) of the synthetic recording."""
    out = []
    for k, ns in enumerate(ODOM_T):
        x, y, yaw = ODOM_POSE[k]
        out.append(("/odom", "nav_msgs/msg/Odometry", ns, _odometry(ts, int(ns), x, y, yaw)))
        tf = _tf(ts, int(ns), "odom", "base_link", x, y, 0.0, yaw)
        out.append(("/tf", "tf2_msgs/msg/TFMessage", ns, tf))
        # Stamp 0 on the second scan: the reader falls back to the receive time.
        stamp = 0 if k == 1 else int(ns)
        scan = _scan(ts, stamp, np.array([1.0, 2.0, 0.0, np.inf, 3.0]) + k)
        out.append(("/scan", "sensor_msgs/msg/LaserScan", ns, scan))
    for ns in MAP_T:
        tf = _tf(ts, int(ns), "map", "odom", 1.0 + 0.1 * (ns - T0) / 1e9, 2.0, 0.0, 0.5)
        out.append(("/tf", "tf2_msgs/msg/TFMessage", ns, tf))
    static = _tf(ts, int(T0), "base_link", "laser", 0.2, 0.0, 0.3, math.pi / 2)
    out.append(("/tf_static", "tf2_msgs/msg/TFMessage", T0, static))
    out.append(("/rear/scan", "sensor_msgs/msg/LaserScan", T0, _scan(ts, T0, np.ones(5))))
    return sorted(out, key=lambda m: m[2])


def _write(path: Path, kind: str) -> Path:
    """Write the synthetic recording as a ROS 1 bag or a ROS 2 bag (sqlite3 or mcap)."""
    if kind == "ros1":
        ts = get_typestore(Stores.ROS1_NOETIC)
        ts.register(get_types_from_msg(TF_MSG, "tf2_msgs/msg/TFMessage"))
        writer, serialize = Writer1(path), ts.serialize_ros1
    else:
        ts = get_typestore(Stores.ROS2_HUMBLE)
        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer, serialize = Writer2(path, version=9, storage_plugin=plugin), ts.serialize_cdr
    with writer:
        conns: dict[str, object] = {}
        for topic, msgtype, ns, msg in _messages(ts):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], int(ns), serialize(msg, msgtype))
    return path


@pytest.fixture(scope="module", params=["ros1", "sqlite3", "mcap"])
def synthetic(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    name = "synthetic.bag" if request.param == "ros1" else f"synthetic_{request.param}"
    return _write(tmp_path_factory.mktemp(request.param) / name, request.param)


def test_synthetic_topics_and_scans(synthetic: Path) -> None:
    topics = list_topics(synthetic)
    assert topics["/odom"] == "nav_msgs/msg/Odometry"
    assert topics["/tf"] == topics["/tf_static"] == "tf2_msgs/msg/TFMessage"
    with pytest.raises(RecordingError) as err:
        read_scans(synthetic)
    _assert_one_line(err, "several LaserScan topics", "/rear/scan", "/scan")
    scans = read_scans(synthetic, "/scan")
    assert scans.ranges.shape == (20, 5) and scans.ranges.dtype == np.float32
    assert np.allclose(scans.stamps, ODOM_T * 1e-9)  # stamp 0 → receive time
    assert scans.ranges[3, 3] == np.inf and scans.ranges[3, 4] == 6.0


@pytest.mark.parametrize("kind", ["sqlite3", "mcap"])
def test_ros2_storage_file_alone(tmp_path: Path, kind: str) -> None:
    bag = _write(tmp_path / "bag", kind)
    (storage,) = [p for p in bag.iterdir() if p.suffix in (".db3", ".mcap")]
    assert np.array_equal(read_scans(storage, "/scan").ranges, read_scans(bag, "/scan").ranges)


def test_ros1_bag_with_another_name_is_read_without_its_index(tmp_path: Path) -> None:
    bag = _write(tmp_path / "robot.bag", "ros1")
    active = tmp_path / "robot.bag.active"  # what rosbag record leaves while recording
    active.write_bytes(bag.read_bytes())
    assert np.array_equal(read_scans(active, "/scan").ranges, read_scans(bag, "/scan").ranges)
    assert list_topics(active) == list_topics(bag)
    assert np.array_equal(read_odometry(active, "/odom")[1], read_odometry(bag, "/odom")[1])


def test_synthetic_odometry(synthetic: Path) -> None:
    stamps, poses = read_odometry(synthetic, "/odom")
    assert np.allclose(stamps, ODOM_T * 1e-9)
    assert np.allclose(poses[:, :2], ODOM_POSE[:, :2])
    assert np.allclose(wrap_angle(poses[:, 2] - ODOM_POSE[:, 2]), 0.0, atol=1e-9)


def test_synthetic_tf_chain(synthetic: Path) -> None:
    stamps, poses = read_tf_poses(synthetic, "odom", "base_link")
    assert np.allclose(stamps, ODOM_T * 1e-9) and np.allclose(poses[:, :2], ODOM_POSE[:, :2])

    # map → odom (interpolated) ∘ odom → base_link ∘ base_link → laser (static), by hand in 2-D.
    stamps, poses = read_tf_poses(synthetic, "map", "laser")
    seconds = (ODOM_T - T0) / 1e9
    map_odom = np.column_stack([1.0 + 0.1 * seconds, np.full(20, 2.0), np.full(20, 0.5)])
    base = np.column_stack(
        [frame_to_world(ODOM_POSE[:, None, :2], map_odom)[:, 0], ODOM_POSE[:, 2] + 0.5]
    )
    laser_xy = frame_to_world(np.broadcast_to([[0.2, 0.0]], (20, 1, 2)), base)[:, 0]
    assert np.allclose(stamps, ODOM_T * 1e-9)
    assert np.allclose(poses[:, :2], laser_xy, atol=1e-9)
    assert np.allclose(wrap_angle(poses[:, 2] - base[:, 2] - math.pi / 2), 0.0, atol=1e-9)

    # Against the edges' direction: the odom origin seen from the laser, mapped back by the
    # laser's pose in odom, is the odom origin again.
    _, inverse = read_tf_poses(synthetic, "laser", "odom")
    _, forward = read_tf_poses(synthetic, "odom", "laser")
    assert np.allclose(frame_to_world(inverse[:, None, :2], forward)[:, 0], 0.0, atol=1e-9)
    assert np.allclose(wrap_angle(inverse[:, 2] + forward[:, 2]), 0.0, atol=1e-9)
    with pytest.raises(RecordingError) as err:
        read_tf_poses(synthetic, "map", "camera")
    _assert_one_line(err, "'camera'", "base_link")


# --- resampling ----------------------------------------------------------------------------


def test_valid_returns() -> None:
    r = np.array([0.0, 0.05, 0.1, 5.0, 10.0, 10.5, np.nan, np.inf, -1.0], dtype=np.float32)
    expected = [False, False, True, True, True, False, False, False, False]
    assert valid_returns(r, 0.1, 10.0).tolist() == expected


def test_resample_beams_four_to_eight_by_hand() -> None:
    layout = BeamLayout(angles=beam_angles(8), max_range=7.0)  # -pi, -3pi/4, ..., 3pi/4
    # Beams at -pi/2, -pi/4, 0, pi/4: each lands on one target beam; the FOV is -5pi/8..3pi/8.
    r = np.array([[1.0, 2.0, 0.0, np.nan], [np.inf, 8.0, 0.01, 3.0]], dtype=np.float32)
    out = resample_beams(r, -math.pi / 2, math.pi / 4, 0.05, 10.0, layout)
    # 0, NaN, inf and below range_min: no return; 8 m is valid but clips to 7 m.
    assert out.tolist() == [[7, 7, 1, 2, 7, 7, 7, 7], [7, 7, 7, 7, 7, 3, 7, 7]]
    assert out.dtype == np.float32


def test_resample_beams_sparser_source_uses_the_beam_footprint() -> None:
    # Four beams 90 deg apart at -pi + 0.1 + j pi/2 cover the whole circle; the target beams
    # between them take the source beam whose +-45 deg footprint contains them.
    layout = BeamLayout(angles=beam_angles(8), max_range=7.0)
    r = np.array([[1.0, 2.0, 3.0, 4.0]], dtype=np.float32)
    out = resample_beams(r, -math.pi + 0.1, math.pi / 2, 0.0, 10.0, layout)
    assert out.tolist() == [[1, 1, 2, 2, 3, 3, 4, 4]]


def test_resample_beams_denser_source_takes_the_sector_minimum() -> None:
    # 16 beams at -pi + 0.05 + j pi/8: target k (sector +-pi/8) owns sources 2k - 1 and 2k.
    layout = BeamLayout(angles=beam_angles(8), max_range=7.0)
    r = np.arange(1, 17, dtype=np.float32)[None, ::-1] / 4  # 4.0, 3.75, ..., 0.25
    out = resample_beams(r, -math.pi + 0.05, math.pi / 8, 0.0, 10.0, layout)
    expected = [min(r[0, 2 * k - 1], r[0, 2 * k]) for k in range(8)]
    assert out[0].tolist() == expected
    r[0, 15] = 0.0  # an invalid reading does not count in its sector
    assert resample_beams(r, -math.pi + 0.05, math.pi / 8, 0.01, 10.0, layout)[0, 0] == r[0, 0]


def test_resample_beams_wraps_angles_beyond_pi() -> None:
    layout = BeamLayout(angles=beam_angles(4), max_range=7.0)  # -pi, -pi/2, 0, pi/2
    r = np.array([[1.0, 2.0, 3.0, 4.0]], dtype=np.float32)  # 0, pi/2, pi, 3pi/2
    out = resample_beams(r, 0.0, math.pi / 2, 0.0, 10.0, layout)
    assert out.tolist() == [[3, 4, 1, 2]]


@pytest.mark.parametrize(
    ("ranges", "angle_min", "increment", "layout", "expected"),
    [
        (np.ones((2, 4)), 0.0, 0.0, LAYOUT, "angle_increment"),
        (np.ones((2, 4)), 0.0, -0.1, LAYOUT, "angle_increment"),
        (np.ones((2, 400)), 0.0, 0.1, LAYOUT, "does not match the number of beams"),
        (np.ones(4), 0.0, 0.1, LAYOUT, "(T, B_src)"),
        (np.ones((2, 0)), 0.0, 0.1, LAYOUT, "(T, B_src)"),
        (
            np.ones((2, 30)),
            2.5,
            0.01,
            BeamLayout(angles=np.linspace(-0.5, 0.5, 11), max_range=7.0),
            "fall into no beam",
        ),
    ],
)
def test_resample_beams_unmappable_sensors(ranges, angle_min, increment, layout, expected) -> None:
    with pytest.raises(RecordingError, match=re.escape(expected)):
        resample_beams(ranges, angle_min, increment, 0.0, 10.0, layout)


def test_resample_times_bursty_duplicated_unsorted() -> None:
    stamps = np.array([0.0, 0.02, 0.02, 0.04, 0.31, 0.31, 0.32, 0.33, 0.55, 0.12, 0.61])
    ticks, index = resample_times(stamps, rate_hz=10.0)
    assert np.allclose(ticks, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    # latest at or before: 0.0, 0.04, 0.12, 0.12, 0.33, 0.33, 0.55; of the equal 0.31s the
    # later one is index 5.
    assert index.tolist() == [0, 3, 9, 9, 7, 7, 8]
    ticks, index = resample_times(stamps, rate_hz=10.0, mode="nearest")
    assert index.tolist() == [0, 9, -1, 5, -1, 8, 10]
    ticks, index = resample_times(np.array([0.0, 0.05, 0.5]), rate_hz=10.0, mode="nearest")
    assert index.tolist() == [0, 1, -1, -1, -1, 2]
    empty_ticks, empty_index = resample_times(np.zeros(0))
    assert empty_ticks.shape == empty_index.shape == (0,)


def test_resample_times_keeps_a_sample_on_a_tick() -> None:
    stamps = 1e9 + np.arange(50) * 0.1  # large epoch stamps: rounding must not lose ticks
    ticks, index = resample_times(stamps)
    assert len(ticks) == 50 and index.tolist() == list(range(50))


def test_interpolate_poses_shortest_arc() -> None:
    stamps = np.array([1.0, 0.0, 2.0, 2.0])
    poses = np.array([[1.0, 2.0, -3.0], [0.0, 0.0, 3.0], [9.0, 9.0, 0.0], [2.0, 4.0, -2.5]])
    out = interpolate_poses(stamps, poses, np.array([-1.0, 0.0, 0.5, 1.5, 2.0, 3.0]))
    assert np.allclose(out[:, :2], [[0, 0], [0, 0], [0.5, 1.0], [1.5, 3.0], [2, 4], [2, 4]])
    # 3.0 → -3.0 goes through pi (0.28 rad), not through 0 (6 rad).
    mid = wrap_angle(3.0 + 0.5 * (2 * math.pi - 6.0))
    expected = [3.0, 3.0, mid, -2.75, -2.5, -2.5]
    assert np.allclose(wrap_angle(out[:, 2] - np.array(expected)), 0.0)
    assert np.all((out[:, 2] >= -math.pi) & (out[:, 2] < math.pi))
