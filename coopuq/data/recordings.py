"""Reading users' robot recordings: ROS 1 bags, ROS 2 bags (directory or .db3) and MCAP.

Everything goes through rosbags' AnyReader, except ROS 1 bags it cannot open (a damaged index,
a name not ending in .bag): those are read by scanning their records from the start, which
needs only the chunks (the index is redundant). Every failure reaches the caller as a
RecordingError with a one-line message naming the file.

Scans come back as the sensor delivered them (`RawScans`, the sensor's own beams, frame and
clock); `coopuq.data.resample` maps them onto the dataset's conventions. Safety scanners such
as the PSEN scan publish one revolution as several LaserScan messages over consecutive angle
ranges; those fragments are reassembled into whole scans.
"""

from __future__ import annotations

import bz2
import mmap
import warnings
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lz4.frame
import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.msg import normalize_msgtype
from scipy.spatial.transform import Rotation, Slerp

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
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")

_ROS1_MAGIC = b"#ROSBAG V2.0\n"
_MCAP_MAGIC = b"\x89MCAP"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_OP_MSG, _OP_CHUNK, _OP_CONNECTION = 2, 5, 7
_DECOMPRESS = {"none": bytes, "bz2": bz2.decompress, "lz4": lz4.frame.decompress}


class RecordingError(ValueError):
    """A recording that cannot be read as asked; the message is one line naming the file."""


class RecordingWarning(UserWarning):
    """A recording was read, but only after repairing or dropping something."""


@dataclass
class RawScans:
    """The LaserScan messages of one topic, as the sensor delivered them.

    Beam j of every scan points at angle_min + j * angle_increment in frame `frame_id`.
    """

    stamps: np.ndarray  # (T,) float64 seconds, non-decreasing: header stamps (receive time if 0)
    ranges: np.ndarray  # (T, B_src) float32 metres, unfiltered (0, inf, NaN kept)
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    frame_id: str
    topic: str
    messages_per_scan: int = 1  # > 1 when fragments were reassembled into whole scans


def _fail(path: Path, problem: object) -> RecordingError:
    text = " ".join(str(problem).split()) or type(problem).__name__
    return RecordingError(f"{path}: {text[:300]}")


def _sniff(path: Path) -> str:
    """'ros1' or 'ros2' (rosbag2 directory, .db3 or .mcap) from the file's first bytes."""
    if not path.exists():
        raise _fail(path, "no such file or directory")
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return "ros2"
        raise _fail(path, "a directory without metadata.yaml is not a ROS 2 bag")
    with path.open("rb") as f:
        head = f.read(16)
    if head.startswith(_ROS1_MAGIC):
        return "ros1"
    if head.startswith(_MCAP_MAGIC) or head.startswith(_SQLITE_MAGIC):
        if path.suffix not in (".mcap", ".db3"):
            raise _fail(path, "an MCAP or SQLite recording must be named .mcap or .db3")
        return "ros2"
    if not head:
        raise _fail(path, "the file is empty")
    raise _fail(path, f"not a ROS 1 bag, ROS 2 bag or MCAP file (starts with {head[:8]!r})")


def _stamp(msg: Any, log_ns: int) -> float:
    """Header stamp in seconds, or the receive time where the stamp is zero."""
    st = msg.header.stamp
    ns = int(st.sec) * 1_000_000_000 + int(st.nanosec)
    return (ns if ns else log_ns) * 1e-9


class _Ros1Scan:
    """A ROS 1 bag read record by record, without its index.

    Unreadable stretches between chunks (a wrongly sized index record, garbage) are skipped by
    searching for the next chunk header; a chunk that is cut short or does not parse is an
    error, since its messages would be lost silently.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        with path.open("rb") as f:
            self.buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            self._scan()
        except BaseException:
            self.buf.close()
            raise

    def _scan(self) -> None:
        """Find the chunks, the connections in them and the message types."""
        path = self.path
        self.skipped = 0
        self.chunks = list(self._chunks())
        if not self.chunks and self.skipped:
            raise _fail(path, "no readable chunk in the bag (truncated or corrupt)")
        self.conns: dict[int, tuple[str, str]] = {}
        types: dict[str, Any] = {}
        for data in map(self._decompress, self.chunks):
            for fields, body in self._inner(data):
                if fields["op"] == bytes([_OP_CONNECTION]):
                    conn = _fields(body, 0, len(body))
                    if conn is None:
                        raise _fail(path, "corrupt connection record in a chunk")
                    msgtype = normalize_msgtype(conn["type"].decode())
                    types.update(get_types_from_msg(conn["message_definition"].decode(), msgtype))
                    topic = _normalize_topic(fields["topic"].decode())
                    self.conns[_u32(fields["conn"])] = (topic, msgtype)
        # Standard types fill in what old definitions name differently (roslib/Header).
        self.typestore = get_typestore(Stores.EMPTY)
        self.typestore.register({**get_typestore(Stores.ROS1_NOETIC).fielddefs, **types})
        self.topics = dict(self.conns.values())

    def _chunks(self) -> Iterator[tuple[dict[str, bytes], int, int]]:
        buf, pos, n = self.buf, len(_ROS1_MAGIC), len(self.buf)
        data_start = pos
        while pos < n:
            rec = _record(buf, pos)
            if rec is None:
                # The previous record's length was wrong: look for a chunk inside its data.
                pos = self._resync(data_start)
                continue
            fields, data_start, end = rec
            if end > n:
                raise _fail(self.path, f"truncated: a record at byte {pos} runs past the end ({n})")
            if fields["op"] == bytes([_OP_CHUNK]):
                yield fields, data_start, end
            pos = end

    def _resync(self, pos: int) -> int:
        """Start of the next chunk record after `pos`, or the end of the file when no chunk
        follows; a chunk header that is there but broken is an error."""
        self.skipped += 1
        hit = self.buf.find(b"\x04\x00\x00\x00op=" + bytes([_OP_CHUNK]), pos)
        if hit < 0:
            return len(self.buf)
        for start in range(hit - 4, max(pos, hit - 1024) - 1, -1):
            rec = _record(self.buf, start)
            if rec is not None and rec[0]["op"] == bytes([_OP_CHUNK]):
                if rec[2] > len(self.buf):
                    raise _fail(self.path, f"truncated: the chunk at byte {start} is cut short")
                return start
        raise _fail(self.path, f"corrupt chunk header near byte {hit}")

    def _decompress(self, chunk: tuple[dict[str, bytes], int, int]) -> bytes:
        fields, start, end = chunk
        kind = fields.get("compression", b"").decode(errors="replace")
        decompress = _DECOMPRESS.get(kind)
        if decompress is None:
            raise _fail(self.path, f"unknown chunk compression {kind!r}")
        try:
            data = decompress(self.buf[start:end])
        except Exception as err:
            raise _fail(self.path, f"corrupt {kind} chunk at byte {start}: {err}") from None
        if "size" in fields and len(data) != _u32(fields["size"]):
            raise _fail(self.path, f"corrupt chunk at byte {start}: wrong uncompressed size")
        return data

    def _inner(self, data: bytes) -> Iterator[tuple[dict[str, bytes], bytes]]:
        pos = 0
        while pos < len(data):
            rec = _record(data, pos)
            if rec is None or rec[2] > len(data):
                raise _fail(self.path, f"corrupt record inside a chunk (offset {pos})")
            yield rec[0], data[rec[1] : rec[2]]
            pos = rec[2]

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, Any]]:
        for data in map(self._decompress, self.chunks):
            for fields, body in self._inner(data):
                if fields["op"] != bytes([_OP_MSG]):
                    continue
                conn = self.conns.get(_u32(fields["conn"]))
                if conn is None:
                    raise _fail(self.path, "a message refers to a connection the bag never defines")
                topic, msgtype = conn
                if topic in topics:
                    t = fields["time"]
                    log_ns = _u32(t[:4]) * 1_000_000_000 + _u32(t[4:8])
                    yield topic, log_ns, self.typestore.deserialize_ros1(body, msgtype)

    def close(self) -> None:
        self.buf.close()


def _normalize_topic(name: str) -> str:
    """Topic spelling as rosbags gives it: no repeated or trailing slashes."""
    return "/" * name.startswith("/") + "/".join(x for x in name.split("/") if x)


def _u32(b: bytes) -> int:
    return int.from_bytes(b[:4], "little")


def _fields(buf: Any, start: int, end: int) -> dict[str, bytes] | None:
    """A ROS 1 header (length-prefixed name=value fields) filling buf[start:end], or None."""
    out, pos = {}, start
    while pos < end:
        if pos + 4 > end:
            return None
        size = _u32(buf[pos : pos + 4])
        field = bytes(buf[pos + 4 : pos + 4 + size])
        if pos + 4 + size > end or b"=" not in field:
            return None
        name, _, value = field.partition(b"=")
        try:
            out[name.decode()] = value
        except UnicodeDecodeError:
            return None
        pos += 4 + size
    return out


def _record(buf: Any, pos: int) -> tuple[dict[str, bytes], int, int] | None:
    """The record at `pos`: (header fields, data start, data end), or None when no header
    parses there. The data end may lie past the end of `buf` (a truncated file)."""
    n = len(buf)
    if pos + 4 > n:
        return None
    size = _u32(buf[pos : pos + 4])
    if size > min(n - pos - 8, 1 << 20):
        return None
    fields = _fields(buf, pos + 4, pos + 4 + size)
    if fields is None or len(fields.get("op", b"")) != 1:
        return None
    start = pos + 8 + size
    return fields, start, start + _u32(buf[start - 4 : start])


class _AnySource:
    """AnyReader behind the interface of _Ros1Scan: topics and deserialised messages."""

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
def _open(path: str | Path) -> Iterator[_AnySource | _Ros1Scan]:
    """Open a recording; any failure inside the block becomes a one-line RecordingError."""
    p = Path(path)
    kind = _sniff(p)
    source: _AnySource | _Ros1Scan | None = None
    try:
        try:
            if kind == "ros1" and p.suffix != ".bag":
                source = _Ros1Scan(p)
            else:
                source = _AnySource(p)
        except RecordingError:
            raise
        except Exception as err:
            if kind != "ros1":
                raise
            source = _Ros1Scan(p)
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
        what = {"ros1": "ROS 1 bag", "ros2": "ROS 2 bag / MCAP file"}[kind]
        reason = " ".join(str(err).split()) or type(err).__name__
        raise _fail(p, f"unreadable {what}, truncated or corrupt? ({reason})") from None
    finally:
        if source is not None:
            source.close()


def _topics_line(topics: dict[str, str]) -> str:
    listed = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items()))
    return f"available: {listed}" if topics else "the recording has no topics"


def _check_topic(path: str | Path, topics: dict[str, str], topic: str, msgtype: str) -> None:
    if topic not in topics:
        raise _fail(Path(path), f"no topic {topic!r}; {_topics_line(topics)}")
    if topics[topic] != msgtype:
        raise _fail(Path(path), f"topic {topic!r} is {topics[topic]}, not {msgtype}")


def list_topics(path: str | Path) -> dict[str, str]:
    """Topic name → message type (ROS 2 spelling, e.g. sensor_msgs/msg/LaserScan)."""
    with _open(path) as src:
        return dict(src.topics)


def read_scans(path: str | Path, topic: str | None = None) -> RawScans:
    """All LaserScan messages of `topic` (default: the recording's only LaserScan topic).

    Scans are sorted by stamp. Messages that cover consecutive angle ranges of one revolution
    are reassembled into whole scans (stamped with their first fragment); revolutions missing
    a fragment are dropped with a RecordingWarning.
    """
    p = Path(path)
    with _open(p) as src:
        if topic is None:
            scans = sorted(t for t, m in src.topics.items() if m == LASER_SCAN)
            if len(scans) != 1:
                what = "no LaserScan topic" if not scans else f"several LaserScan topics {scans}"
                raise _fail(p, f"{what}; pass topic=...; {_topics_line(src.topics)}")
            topic = scans[0]
        _check_topic(p, src.topics, topic, LASER_SCAN)
        msgs = [(_stamp(m, ns), m) for _, ns, m in src.messages({topic})]
    if not msgs:
        raise _fail(p, f"topic {topic!r} has no messages")
    return _assemble(p, topic, msgs)


def _assemble(path: Path, topic: str, msgs: list[tuple[float, Any]]) -> RawScans:
    """Stack LaserScan messages [(stamp, msg)] in receive order, reassembling fragments."""
    first = msgs[0][1]
    inc = float(first.angle_increment)
    for _, m in msgs:
        same = (m.range_min, m.range_max, m.header.frame_id) == (
            first.range_min,
            first.range_max,
            first.header.frame_id,
        )
        if not same or abs(m.angle_increment - inc) > 1e-6 * abs(inc):
            raise _fail(path, f"{topic}: the sensor's increment, limits or frame change over time")
    a0 = min(float(m.angle_min) for _, m in msgs)
    pieces: dict[int, int] = {}  # first beam of a fragment → its number of beams
    offsets = []
    for _, m in msgs:
        x = (float(m.angle_min) - a0) / inc if inc else 0.0
        off = int(round(x))
        if abs(x - off) > 0.05 or pieces.setdefault(off, len(m.ranges)) != len(m.ranges):
            raise _fail(path, f"{topic}: scans change their beam layout and are not fragments")
        offsets.append(off)
    starts = sorted(pieces)
    if any(a + pieces[a] != b for a, b in zip(starts, starts[1:], strict=False)):
        raise _fail(path, f"{topic}: scan fragments overlap or leave gaps between their angles")
    stamps, rows, dropped, group = [], [], 0, {}
    group_stamp = 0.0
    for (stamp, m), off in zip(msgs, offsets, strict=True):
        if off == starts[0] or off in group:
            dropped += bool(group)
            group, group_stamp = {}, stamp
        group[off] = m.ranges
        if len(group) == len(starts):
            stamps.append(group_stamp)
            rows.append(np.concatenate([group[a] for a in starts]).astype(np.float32))
            group = {}
    dropped += bool(group)
    if dropped and len(starts) > 1:
        warnings.warn(
            f"{path}: {topic}: dropped {dropped} revolution(s) missing some of their "
            f"{len(starts)} fragments",
            RecordingWarning,
            stacklevel=3,
        )
    if not rows:
        raise _fail(path, f"{topic}: no complete scan")
    order = np.argsort(np.asarray(stamps), kind="stable")
    return RawScans(
        stamps=np.asarray(stamps, dtype=np.float64)[order],
        ranges=np.stack(rows)[order],
        angle_min=a0,
        angle_increment=inc,
        range_min=float(first.range_min),
        range_max=float(first.range_max),
        frame_id=str(first.header.frame_id).strip("/"),
        topic=topic,
        messages_per_scan=len(starts),
    )


def _yaw(q: Any) -> float:
    """Heading (rad) of a quaternion message's rotated x axis."""
    return float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))


def read_odometry(path: str | Path, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """nav_msgs/Odometry poses: (stamps (T,) float64 s, poses (T, 3) x, y, yaw), sorted."""
    p = Path(path)
    with _open(p) as src:
        _check_topic(p, src.topics, topic, ODOMETRY)
        rows = [
            (
                _stamp(m, ns),
                m.pose.pose.position.x,
                m.pose.pose.position.y,
                _yaw(m.pose.pose.orientation),
            )
            for _, ns, m in src.messages({topic})
        ]
    if not rows:
        raise _fail(p, f"topic {topic!r} has no messages")
    arr = np.asarray(rows, dtype=np.float64)
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    return arr[:, 0], arr[:, 1:]


@dataclass
class _Edge:
    """Transform samples of one TF edge: the child frame's pose in the parent frame (3-D)."""

    stamps: np.ndarray  # (N,) float64 seconds, increasing
    trans: np.ndarray  # (N, 3)
    rot: Rotation  # N rotations

    def at(self, t: np.ndarray) -> tuple[np.ndarray, Rotation]:
        """Interpolated at times t (Q,), holding the ends → ((Q, 3), Q rotations)."""
        if self.stamps.size == 1:
            quat = np.repeat(self.rot.as_quat(), t.size, axis=0)
            return np.repeat(self.trans, t.size, axis=0), Rotation.from_quat(quat)
        tc = np.clip(t, self.stamps[0], self.stamps[-1])
        trans = np.stack([np.interp(tc, self.stamps, c) for c in self.trans.T], axis=-1)
        return trans, Slerp(self.stamps, self.rot)(tc)


def _read_edges(
    path: Path, topics: tuple[str, ...]
) -> tuple[dict[tuple[str, str], _Edge], set[tuple[str, str]]]:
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
    edges = {}
    for key, rows in samples.items():
        arr = np.asarray(rows, dtype=np.float64)
        arr = arr[np.argsort(arr[:, 0], kind="stable")]
        if key in static:
            arr = arr[-1:]
        arr = arr[np.append(arr[1:, 0] != arr[:-1, 0], True)]  # last of equal stamps wins
        if not (np.isfinite(arr).all() and (np.linalg.norm(arr[:, 4:], axis=1) > 0).all()):
            raise _fail(path, f"TF {key[0]!r} -> {key[1]!r} has a non-finite or zero transform")
        edges[key] = _Edge(arr[:, 0], arr[:, 1:4], Rotation.from_quat(arr[:, 4:]))
    return edges, static


def _chain(edges: dict, parent: str, child: str) -> list[tuple[tuple[str, str], bool]] | None:
    """Edges from parent to child as [(edge, forward)], by breadth-first search, or None."""
    links: dict[str, list] = {}
    for a, b in edges:
        links.setdefault(a, []).append((b, (a, b), True))
        links.setdefault(b, []).append((a, (a, b), False))
    back: dict[str, tuple | None] = {parent: None}
    todo = deque([parent])
    while todo:
        frame = todo.popleft()
        for nxt, edge, forward in links.get(frame, []):
            if nxt not in back:
                back[nxt] = (frame, edge, forward)
                todo.append(nxt)
    if child not in back:
        return None
    path, frame = [], child
    while back[frame] is not None:
        frame, edge, forward = back[frame]
        path.append((edge, forward))
    return path[::-1]


def read_tf_poses(
    path: str | Path, parent: str, child: str, *, topics: tuple[str, ...] = ("/tf", "/tf_static")
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of frame `child` in frame `parent` from TF: (stamps (T,), poses (T, 3) x, y, yaw).

    The frames may be linked by a chain of edges in either direction; it is composed in 3-D
    and projected to the plane at the end. The stamps are those of the chain's most frequently
    published dynamic edge; other dynamic edges are interpolated there (held at their ends);
    a chain of static edges gives one sample.
    """
    p = Path(path)
    parent, child = parent.strip("/"), child.strip("/")
    edges, static = _read_edges(p, topics)
    frames = sorted({f for e in edges for f in e})
    for frame in (parent, child):
        if frame not in frames:
            raise _fail(p, f"no TF frame {frame!r}; frames: {', '.join(frames[:30])}")
    chain = _chain(edges, parent, child)
    if chain is None or parent == child:
        raise _fail(p, f"TF has no chain of transforms from {parent!r} to {child!r}")
    dynamic = [edges[e] for e, _ in chain if e not in static]
    times = (
        max(dynamic, key=lambda e: e.stamps.size).stamps if dynamic else edges[chain[0][0]].stamps
    )
    trans, rot = np.zeros((times.size, 3)), Rotation.identity(times.size)
    for edge, forward in chain:
        t_e, r_e = edges[edge].at(times)
        if not forward:
            r_e = r_e.inv()
            t_e = -r_e.apply(t_e)
        trans, rot = trans + rot.apply(t_e), rot * r_e
    x_axis = rot.apply(np.array([1.0, 0.0, 0.0]))
    return times.copy(), np.column_stack([trans[:, :2], np.arctan2(x_axis[:, 1], x_axis[:, 0])])
