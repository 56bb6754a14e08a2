"""Reading users' robot recordings: ROS 1 bags, ROS 2 bags (directory or .db3) and MCAP.

Everything goes through rosbags' AnyReader, except ROS 1 bags it cannot open (a damaged index,
a name not ending in .bag): those are read by scanning their records from the start
(`ros1_reader`). Every failure reaches the caller as a RecordingError with a one-line message
naming the file.

Scans come back as the sensor delivered them (`RawScans`, the sensor's own beams, frame and
clock; `laser_scans` checks and reassembles them); `coopuq.data.resample` maps them onto the
dataset's conventions. Poses come from odometry or from the TF tree (`tf_tree`).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from coopuq.data import bounded_decompress
from coopuq.data.foxglove_reader import (
    FOXGLOVE_LASER_SCAN,
    FOXGLOVE_TF,
    FoxgloveMcapSource,
    mcap_profile,
)
from coopuq.data.laser_scans import RawScans, assemble_scans
from coopuq.data.recording_errors import RecordingError, RecordingWarning, recording_error
from coopuq.data.ros1_reader import ROS1_MAGIC, Ros1ChunkReader
from coopuq.data.tf_tree import chain_poses, edges_from_samples, find_chain
from coopuq.io import UnsafeFileError, open_regular

__all__ = [
    "RawScans",
    "RecordingError",
    "RecordingWarning",
    "list_topics",
    "read_odometry",
    "read_scans",
    "read_tf_poses",
]

LASER_SCAN = "sensor_msgs/msg/LaserScan"
LASER_SCANS = (LASER_SCAN, FOXGLOVE_LASER_SCAN)
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage", *FOXGLOVE_TF)
ACCEPTED = (
    "ROS 1 bags, ROS 2 bags and MCAP files of the ros2 profile (sensor_msgs/LaserScan) "
    "or with Foxglove protobuf schemas (foxglove.LaserScan, as coopuq-dataset export writes)"
)

_MCAP_MAGIC = b"\x89MCAP"
_SQLITE_MAGIC = b"SQLite format 3\x00"

_fail = recording_error
bounded_decompress.install()  # no chunk of any recording inflates past its cap


def _sniff(path: Path) -> str:
    """'ros1', 'ros2' (rosbag2 directory, .db3 or ros2 .mcap) or 'foxglove' (protobuf .mcap)
    from the file's first bytes and an MCAP file's header."""
    if not path.exists():
        raise _fail(path, "no such file or directory")
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return "ros2"
        raise _fail(path, "a directory without metadata.yaml is not a ROS 2 bag")
    try:  # a FIFO or a device is refused before it is read (reading one could block)
        with os.fdopen(open_regular(path, what="the recording"), "rb") as f:
            head = f.read(16)
    except UnsafeFileError as err:
        raise _fail(path, str(err).removeprefix(f"{path}: ")) from None
    except OSError as err:
        raise _fail(path, f"cannot read it ({err.strerror or err})") from None
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    if head.startswith(_MCAP_MAGIC) or head.startswith(_SQLITE_MAGIC):
        if path.suffix not in (".mcap", ".db3"):
            raise _fail(path, "an MCAP or SQLite recording must be named .mcap or .db3")
        return _mcap_kind(path) if head.startswith(_MCAP_MAGIC) else "ros2"
    if not head:
        raise _fail(path, "the file is empty")
    raise _fail(path, f"not a ROS 1 bag, ROS 2 bag or MCAP file (starts with {head[:8]!r})")


def _mcap_kind(path: Path) -> str:
    """'ros2' for the ros2 profile, 'foxglove' for protobuf channels; anything else refused."""
    try:
        profile, encodings = mcap_profile(path)
    except Exception as err:
        reason = " ".join(str(err).split()) or type(err).__name__
        raise _fail(path, f"unreadable MCAP file, truncated or corrupt? ({reason})") from None
    if profile == "ros2" or (encodings and encodings <= {"cdr"}):
        return "ros2"
    if encodings == {"protobuf"}:
        return "foxglove"
    shown = ", ".join(sorted(encodings)) or "none"
    raise _fail(
        path,
        f"an MCAP file of profile {profile!r} with message encodings {shown}; import reads "
        f"{ACCEPTED}",
    )


def _stamp(msg: Any, log_ns: int) -> float:
    """Header stamp in seconds, or the receive time where the stamp is zero."""
    st = msg.header.stamp
    ns = int(st.sec) * 1_000_000_000 + int(st.nanosec)
    return (ns if ns else log_ns) * 1e-9


class _AnySource:
    """AnyReader behind the interface of Ros1ChunkReader: topics and deserialised messages."""

    def __init__(self, path: Path) -> None:
        typestore = get_typestore(Stores.LATEST)
        self.reader = AnyReader([path], default_typestore=typestore)
        self.reader.open()
        self.topics = {c.topic: c.msgtype for c in self.reader.connections}

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, Any]]:
        conns = [c for c in self.reader.connections if c.topic in topics]
        for conn, log_ns, raw in self.reader.messages(connections=conns):
            yield conn.topic, log_ns, self.reader.deserialize(raw, conn.msgtype)

    def close(self) -> None:
        self.reader.close()


@contextmanager
def _open(path: str | Path) -> Iterator[_AnySource | Ros1ChunkReader | FoxgloveMcapSource]:
    """Open a recording; any failure inside the block becomes a one-line RecordingError."""
    p = Path(path)
    kind = _sniff(p)
    source: _AnySource | Ros1ChunkReader | FoxgloveMcapSource | None = None
    try:
        try:
            if kind == "foxglove":
                source = FoxgloveMcapSource(p)
            elif kind == "ros1" and p.suffix != ".bag":
                source = Ros1ChunkReader(p)
            else:
                source = _AnySource(p)
        except RecordingError:
            raise
        except Exception as err:
            if kind != "ros1":
                raise
            source = Ros1ChunkReader(p)
            skipped = f", skipping {source.skipped} unreadable record(s)" if source.skipped else ""
            reason = " ".join(str(err).split()) or type(err).__name__
            warnings.warn(
                f"{p}: the bag's index is unusable ({reason[:100]}); read its "
                f"{len(source.chunks)} chunks sequentially instead{skipped}",
                RecordingWarning,
                stacklevel=4,
            )
        yield source
    except RecordingError:
        raise
    except Exception as err:
        what = {"ros1": "ROS 1 bag", "ros2": "ROS 2 bag / MCAP file", "foxglove": "MCAP file"}[kind]
        reason = " ".join(str(err).split()) or type(err).__name__
        raise _fail(p, f"unreadable {what}, truncated or corrupt? ({reason})") from None
    finally:
        if source is not None:
            source.close()


def _topics_line(topics: dict[str, str]) -> str:
    listed = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items()))
    return f"available: {listed}" if topics else "the recording has no topics"


def _check_topic(
    path: str | Path, topics: dict[str, str], topic: str, msgtypes: tuple[str, ...]
) -> None:
    if topic not in topics:
        raise _fail(Path(path), f"no topic {topic!r}; {_topics_line(topics)}")
    if topics[topic] not in msgtypes:
        raise _fail(Path(path), f"topic {topic!r} is {topics[topic]}, not {' or '.join(msgtypes)}")


def list_topics(path: str | Path) -> dict[str, str]:
    """Topic name → message type (ROS 2 spelling, e.g. sensor_msgs/msg/LaserScan)."""
    with _open(path) as src:
        return dict(src.topics)


def read_scans(path: str | Path, topic: str | None = None) -> RawScans:
    """All LaserScan messages of `topic` (default: the recording's only LaserScan topic).

    Scans are in receive order (see `RawScans`). Messages that cover consecutive angle ranges
    of one revolution are reassembled into whole scans (stamped with their first fragment);
    revolutions missing a fragment are dropped with a RecordingWarning. A message with an
    impossible sensor description is a RecordingError (`laser_scans`).
    """
    p = Path(path)
    with _open(p) as src:
        if topic is None:
            scans = sorted(t for t, m in src.topics.items() if m in LASER_SCANS)
            if len(scans) != 1:
                what = "no LaserScan topic" if not scans else f"several LaserScan topics {scans}"
                raise _fail(p, f"{what}; pass topic=...; {_topics_line(src.topics)}")
            topic = scans[0]
        _check_topic(p, src.topics, topic, LASER_SCANS)
        msgs = [(_stamp(m, ns), m) for _, ns, m in src.messages({topic})]
    return assemble_scans(p, topic, msgs)


def _yaws(quaternions: np.ndarray) -> np.ndarray:
    """Headings (rad) of the rotated x axis of quaternions (T, 4) x, y, z, w, normalised first
    (a driver's rounding leaves them slightly off unit); an all-zero one is NaN."""
    norm = np.linalg.norm(quaternions, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        x, y, z, w = (quaternions / np.where(norm > 0, norm, np.nan)).T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def read_odometry(path: str | Path, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """nav_msgs/Odometry poses: (stamps (T,) float64 s, poses (T, 3) x, y, yaw), sorted.

    A pose that is NaN or infinite, or whose orientation is the all-zero quaternion (no
    rotation at all), is a RecordingError naming the topic and how many are: interpolating
    over it would invent the robot's motion. Other quaternions are normalised.
    """
    p = Path(path)
    with _open(p) as src:
        _check_topic(p, src.topics, topic, (ODOMETRY,))
        rows = [
            (
                _stamp(m, ns),
                m.pose.pose.position.x,
                m.pose.pose.position.y,
                *(getattr(m.pose.pose.orientation, axis) for axis in "xyzw"),
            )
            for _, ns, m in src.messages({topic})
        ]
    if not rows:
        raise _fail(p, f"topic {topic!r} has no messages")
    with np.errstate(invalid="ignore", over="ignore"):
        raw = np.asarray(rows, dtype=np.float64)
        zero = np.isfinite(raw[:, 3:]).all(axis=1) & ~raw[:, 3:].any(axis=1)
        arr = np.column_stack([raw[:, :3], _yaws(raw[:, 3:])])
    if zero.any():
        first = int(np.flatnonzero(zero)[0])
        raise _fail(
            p,
            f"{topic}: {int(zero.sum())} of {len(rows)} odometry orientations are the all-zero "
            f"quaternion, which is no rotation (first: message {first + 1}); import with "
            "--scan-matching or --static instead",
        )
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise _fail(
            p,
            f"{topic}: {int(bad.sum())} of {len(rows)} odometry poses are NaN or infinite "
            f"(first: message {first + 1}); import with --scan-matching or --static instead",
        )
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    return arr[:, 0], arr[:, 1:]


def _read_edges(path: Path, topics: tuple[str, ...]):
    """All TF edges (parent, child) of the TF topics, and which of them are static."""
    samples: dict[tuple[str, str], list] = {}
    static: set[tuple[str, str]] = set()
    with _open(path) as src:
        present = {t for t in topics if src.topics.get(t) in TF_MESSAGES}
        if not present:
            raise _fail(path, f"no TF topic among {list(topics)}; {_topics_line(src.topics)}")
        for topic, ns, msg in src.messages(present):
            for tr in msg.transforms:
                key = (tr.header.frame_id.strip("/"), tr.child_frame_id.strip("/"))
                if topic.endswith("tf_static"):
                    static.add(key)
                v, q = tr.transform.translation, tr.transform.rotation
                samples.setdefault(key, []).append(
                    (_stamp(tr, ns), v.x, v.y, v.z, q.x, q.y, q.z, q.w)
                )
    try:
        return edges_from_samples(samples, static), static
    except ValueError as err:
        raise _fail(path, err) from None


def read_tf_poses(
    path: str | Path, parent: str, child: str, *, topics: tuple[str, ...] = ("/tf", "/tf_static")
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of frame `child` in frame `parent` from TF: (stamps (T,), poses (T, 3) x, y, yaw).

    The frames may be linked by a chain of edges in either direction (`tf_tree.chain_poses`:
    composed in 3-D, projected to the plane, at the stamps of the most frequent dynamic edge;
    a chain of static edges gives one sample).
    """
    p = Path(path)
    parent, child = parent.strip("/"), child.strip("/")
    edges, static = _read_edges(p, topics)
    frames = sorted({f for e in edges for f in e})
    for frame in (parent, child):
        if frame not in frames:
            raise _fail(p, f"no TF frame {frame!r}; frames: {', '.join(frames[:30])}")
    chain = find_chain(edges, parent, child)
    if chain is None or parent == child:
        raise _fail(p, f"TF has no chain of transforms from {parent!r} to {child!r}")
    return chain_poses(edges, static, chain)
