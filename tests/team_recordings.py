"""Two-robot recordings made from the real Hokuyo fixture, for the cooperative import tests.

The same recording plays two robots: robot 1's scans are robot 0's, `shift_ns` later on the
shared clock and in its own frame. With `tf`, one ROS 2 MCAP holds both scan topics and a /tf
from `map` to each robot's laser frame along a known trajectory (robot 1's is robot 0's moved
by `OFFSET`); without it, one MCAP per robot holds its /scan only.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from tests.conftest import REAL_FIXTURES

HOKUYO = REAL_FIXTURES / "hokuyo_indoor_ros2.mcap"
OFFSET = (2.0, 1.0, np.pi / 2)  # robot 1's trajectory: robot 0's, moved by this pose


def hokuyo_scans(n: int) -> list:
    """The first n LaserScan messages of the fixture (deserialised, ROS 2 types)."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    out = []
    with AnyReader([HOKUYO], default_typestore=ts) as reader:
        for conn, _, raw in reader.messages():
            out.append(reader.deserialize(raw, conn.msgtype))
            if len(out) == n:
                break
    return out


def stamp_ns(msg) -> int:
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)


def trajectory(seconds: np.ndarray) -> np.ndarray:
    """Robot 0's laser pose (T, 3) in `map` at `seconds` since its first scan."""
    return np.column_stack([0.3 * seconds, 0.2 * np.sin(seconds), 0.05 * seconds])


def moved(poses: np.ndarray, by=OFFSET) -> np.ndarray:
    """Poses (T, 3) with the rigid motion `by` applied (by ∘ pose)."""
    x, y, th = by
    c, s = np.cos(th), np.sin(th)
    px, py = poses[:, 0], poses[:, 1]
    return np.column_stack([x + c * px - s * py, y + s * px + c * py, poses[:, 2] + th])


def _restamped(ts, msg, ns: int, frame: str):
    time = ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    header = dataclasses.replace(msg.header, stamp=time, frame_id=frame)
    return dataclasses.replace(msg, header=header)


def _tf(ts, ns: int, frame: str, pose: np.ndarray):
    t = ts.types
    time = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    x, y, th = (float(v) for v in pose)
    tr = t["geometry_msgs/msg/TransformStamped"](
        header=t["std_msgs/msg/Header"](stamp=time, frame_id="map"),
        child_frame_id=frame,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x, y, 0.0),
            rotation=t["geometry_msgs/msg/Quaternion"](0.0, 0.0, np.sin(th / 2), np.cos(th / 2)),
        ),
    )
    return t["tf2_msgs/msg/TFMessage"](transforms=[tr])


def _write(path: Path, messages: list[tuple[str, str, int, object]]) -> Path:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    folder = path.with_name(path.name + ".rosbag2")
    messages = sorted(messages, key=lambda m: m[2])
    with Writer2(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns: dict[str, object] = {}
        for topic, msgtype, ns, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], ns, ts.serialize_cdr(msg, msgtype))
    (inner,) = folder.glob("*.mcap")
    inner.rename(path)
    shutil.rmtree(folder)
    return path


def robot_messages(ts, scans: list, robot: int, shift_ns: int, topic: str, tf: bool):
    """The messages of one robot: its scans (and its /tf) `shift_ns` after the fixture's."""
    first = stamp_ns(scans[0])
    out = []
    for msg in scans:
        ns = stamp_ns(msg) + shift_ns
        frame = f"robot_{robot}_laser"
        out.append((topic, "sensor_msgs/msg/LaserScan", ns, _restamped(ts, msg, ns, frame)))
        if tf:
            pose = trajectory(np.array([(stamp_ns(msg) - first) * 1e-9]))
            pose = moved(pose) if robot == 1 else pose
            out.append(("/tf", "tf2_msgs/msg/TFMessage", ns, _tf(ts, ns, frame, pose[0])))
    return out


def two_robots_one_mcap(path: Path, n: int, shift_ns: int) -> Path:
    """/robot_0/scan, /robot_1/scan and their /tf to `map` in one ROS 2 MCAP."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    scans = hokuyo_scans(n)
    messages = []
    for robot in (0, 1):
        shift = shift_ns if robot else 0
        messages += robot_messages(ts, scans, robot, shift, f"/robot_{robot}/scan", tf=True)
    return _write(Path(path), messages)


def one_mcap_per_robot(folder: Path, n: int, shift_ns: int) -> list[Path]:
    """robot_0.mcap and robot_1.mcap, each with a /scan and no TF."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    scans = hokuyo_scans(n)
    paths = []
    for robot in (0, 1):
        msgs = robot_messages(ts, scans, robot, shift_ns if robot else 0, "/scan", tf=False)
        paths.append(_write(Path(folder) / f"robot_{robot}.mcap", msgs))
    return paths
