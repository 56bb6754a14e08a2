"""Small synthetic robot recordings (ROS 1 bag or MCAP) written with rosbags, for import tests.

A robot drives through a rectangular room with a box in it; its LiDAR scans are ray-cast, so
consecutive scans differ (a repeated scan is visible) and scan matching has walls to match.
Every LaserScan field can be overridden per message, and the header stamps are independent
of the receive times, so a test can make the sensor's clock jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from coopuq.sim.lidar import polygon_segments, scan

ROOM = np.array([[0, 0], [8, 0], [8, 6], [0, 6]], dtype=float)
BOX = np.array([[3.0, 2.0], [3.8, 2.0], [3.8, 2.6], [3.0, 2.6]])
SEGMENTS = polygon_segments([ROOM, BOX])
T0 = 1_700_000_000 * 10**9  # ns
PERIOD = 10**8  # ns: a 10 Hz sensor
BEAMS = 90


@dataclass
class Scan:
    """One LaserScan message's fields (ranges in metres, beam j at angle_min + j * inc)."""

    stamp_ns: int
    ranges: np.ndarray
    angle_min: float = -math.pi
    angle_increment: float = 2 * math.pi / BEAMS
    range_min: float = 0.05
    range_max: float = 10.0
    frame_id: str = "laser"
    receive_ns: int = 0  # 0: the stamp


@dataclass
class Recording:
    scans: list[Scan]
    odometry: list[tuple[int, float, float, float]] = field(default_factory=list)  # ns, x, y, yaw


def drive(n: int, start: float = 1.0, speed: float = 0.3) -> np.ndarray:
    """World poses (n, 3) of a robot driving along +x at `speed` m/s, 10 Hz, slowly turning."""
    t = np.arange(n) * 0.1
    return np.column_stack([start + speed * t, 1.2 + 0.05 * t, 0.02 * t])


def render(poses: np.ndarray) -> np.ndarray:
    """Scans (n, BEAMS) float32 from world poses (n, 3): beam j at -pi + j 2 pi / BEAMS."""
    angles = -math.pi + 2 * math.pi * np.arange(BEAMS) / BEAMS
    return scan(poses, angles, SEGMENTS, np.zeros((0, 3)), 10.0).astype(np.float32)


def recording(
    n: int = 30, stamps_ns: np.ndarray | None = None, odometry: bool = False, **fields
) -> Recording:
    """n scans of the drive, received at 10 Hz; header stamps `stamps_ns` (default: the
    receive times); LaserScan `fields` override every message's defaults."""
    poses = drive(n)
    ranges = render(poses)
    receive = T0 + PERIOD * np.arange(n)
    stamps = receive if stamps_ns is None else np.asarray(stamps_ns)
    scans = [
        replace(Scan(int(stamps[k]), ranges[k], receive_ns=int(receive[k])), **fields)
        for k in range(n)
    ]
    odom = [(int(receive[k]), *map(float, poses[k])) for k in range(n)] if odometry else []
    return Recording(scans, odom)


def _header(ts, ns: int, frame: str):
    time = ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    names = [name for name, _ in ts.fielddefs["std_msgs/msg/Header"][1]]
    extra = {"seq": 0} if "seq" in names else {}
    return ts.types["std_msgs/msg/Header"](stamp=time, frame_id=frame, **extra)


def _laser_scan(ts, s: Scan):
    n = len(s.ranges)
    return ts.types["sensor_msgs/msg/LaserScan"](
        header=_header(ts, s.stamp_ns, s.frame_id),
        angle_min=float(s.angle_min),
        angle_max=float(s.angle_min + s.angle_increment * max(n - 1, 0)),
        angle_increment=float(s.angle_increment),
        time_increment=0.0,
        scan_time=0.1,
        range_min=float(s.range_min),
        range_max=float(s.range_max),
        ranges=np.asarray(s.ranges, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def _odometry(ts, ns: int, x: float, y: float, yaw: float):
    t = ts.types
    zero = t["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.0)
    with np.errstate(invalid="ignore"):  # a fuzzed yaw may be inf: its quaternion is NaN
        qz, qw = float(np.sin(yaw / 2)), float(np.cos(yaw / 2))
    q = t["geometry_msgs/msg/Quaternion"](0.0, 0.0, qz, qw)
    pose = t["geometry_msgs/msg/Pose"](t["geometry_msgs/msg/Point"](x, y, 0.0), q)
    return t["nav_msgs/msg/Odometry"](
        header=_header(ts, ns, "odom"),
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose, np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            t["geometry_msgs/msg/Twist"](zero, zero), np.zeros(36)
        ),
    )


def write(rec: Recording, path: Path, kind: str = "ros1") -> Path:
    """Write `rec` as a ROS 1 bag (`path` itself) or an MCAP file; returns the file to import.

    MCAP goes through rosbags' rosbag2 writer into a folder beside `path`; the .mcap file in
    it is moved to `path`.
    """
    path = Path(path)
    if kind == "ros1":
        ts = get_typestore(Stores.ROS1_NOETIC)
        writer, serialize = Writer1(path), ts.serialize_ros1
    elif kind == "mcap":
        ts = get_typestore(Stores.ROS2_HUMBLE)
        folder = path.with_name(path.name + ".rosbag2")
        writer = Writer2(folder, version=9, storage_plugin=StoragePlugin.MCAP)
        serialize = ts.serialize_cdr
    else:
        raise ValueError(kind)
    messages = [
        ("/scan", "sensor_msgs/msg/LaserScan", s.receive_ns or s.stamp_ns, _laser_scan(ts, s))
        for s in rec.scans
    ]
    messages += [
        ("/odom", "nav_msgs/msg/Odometry", ns, _odometry(ts, ns, x, y, yaw))
        for ns, x, y, yaw in rec.odometry
    ]
    messages.sort(key=lambda m: m[2])
    with writer:
        conns: dict[str, object] = {}
        for topic, msgtype, ns, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], int(ns), serialize(msg, msgtype))
    if kind == "mcap":
        (inner,) = folder.glob("*.mcap")
        inner.rename(path)
    return path
