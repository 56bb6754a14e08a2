"""ROS 1 bags read record by record, without their index.

rosbags' reader needs a bag's index records; bags whose index is damaged (an old writer, a
recording cut short) or that are still named `.bag.active` are read here instead, from the
chunks alone (the index is redundant: every connection and message is inside a chunk).
"""

from __future__ import annotations

import mmap
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.msg import normalize_msgtype

from coopuq.data import bounded_decompress
from coopuq.data.recording_errors import recording_error

__all__ = ["ROS1_MAGIC", "Ros1ChunkReader", "normalize_topic"]

ROS1_MAGIC = b"#ROSBAG V2.0\n"
_OP_MSG, _OP_CHUNK, _OP_CONNECTION = 2, 5, 7
_COMPRESSIONS = ("none", "bz2", "lz4")
_MAX_HEADER = 1 << 20  # bytes; a record header claiming more is garbage


class Ros1ChunkReader:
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
            raise recording_error(path, "no readable chunk in the bag (truncated or corrupt)")
        self.conns: dict[int, tuple[str, str]] = {}
        types: dict[str, Any] = {}
        for data in map(self._decompress, self.chunks):
            for fields, body in self._inner(data):
                if fields["op"] == bytes([_OP_CONNECTION]):
                    conn = _fields(body, 0, len(body))
                    if conn is None:
                        raise recording_error(path, "corrupt connection record in a chunk")
                    msgtype = normalize_msgtype(conn["type"].decode())
                    types.update(get_types_from_msg(conn["message_definition"].decode(), msgtype))
                    topic = normalize_topic(fields["topic"].decode())
                    self.conns[_u32(fields["conn"])] = (topic, msgtype)
        # Standard types fill in what old definitions name differently (roslib/Header).
        self.typestore = get_typestore(Stores.EMPTY)
        self.typestore.register({**get_typestore(Stores.ROS1_NOETIC).fielddefs, **types})
        self.topics = dict(self.conns.values())

    def _chunks(self) -> Iterator[tuple[dict[str, bytes], int, int]]:
        buf, pos, n = self.buf, len(ROS1_MAGIC), len(self.buf)
        data_start = pos
        while pos < n:
            rec = _record(buf, pos)
            if rec is None:
                # The previous record's length was wrong: look for a chunk inside its data.
                pos = self._resync(data_start)
                continue
            fields, data_start, end = rec
            if end > n:
                raise recording_error(
                    self.path, f"truncated: a record at byte {pos} runs past the end ({n})"
                )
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
                    raise recording_error(
                        self.path, f"truncated: the chunk at byte {start} is cut short"
                    )
                return start
        raise recording_error(self.path, f"corrupt chunk header near byte {hit}")

    def _decompress(self, chunk: tuple[dict[str, bytes], int, int]) -> bytes:
        fields, start, end = chunk
        kind = fields.get("compression", b"").decode(errors="replace")
        if kind not in _COMPRESSIONS:
            raise recording_error(self.path, f"unknown chunk compression {kind!r}")
        limit = bounded_decompress.MAX_CHUNK_BYTES
        if "size" in fields and _u32(fields["size"]) > limit:
            problem = f"the chunk at byte {start} declares more than {limit:,} bytes"
            raise recording_error(self.path, problem)
        try:
            data = bounded_decompress.bounded(kind, self.buf[start:end])
        except Exception as err:
            problem = f"corrupt {kind} chunk at byte {start}: {err}"
            raise recording_error(self.path, problem) from None
        if "size" in fields and len(data) != _u32(fields["size"]):
            problem = f"corrupt chunk at byte {start}: wrong uncompressed size"
            raise recording_error(self.path, problem)
        return data

    def _inner(self, data: bytes) -> Iterator[tuple[dict[str, bytes], bytes]]:
        pos = 0
        while pos < len(data):
            rec = _record(data, pos)
            if rec is None or rec[2] > len(data):
                raise recording_error(self.path, f"corrupt record inside a chunk (offset {pos})")
            yield rec[0], data[rec[1] : rec[2]]
            pos = rec[2]

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, Any]]:
        """(topic, receive time ns, deserialised message) of `topics`, in the bag's order."""
        for data in map(self._decompress, self.chunks):
            for fields, body in self._inner(data):
                if fields["op"] != bytes([_OP_MSG]):
                    continue
                conn = self.conns.get(_u32(fields["conn"]))
                if conn is None:
                    raise recording_error(
                        self.path, "a message refers to a connection the bag never defines"
                    )
                topic, msgtype = conn
                if topic in topics:
                    t = fields["time"]
                    log_ns = _u32(t[:4]) * 1_000_000_000 + _u32(t[4:8])
                    yield topic, log_ns, self.typestore.deserialize_ros1(body, msgtype)

    def close(self) -> None:
        self.buf.close()


def normalize_topic(name: str) -> str:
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
    if size > min(n - pos - 8, _MAX_HEADER):
        return None
    fields = _fields(buf, pos + 4, pos + 4 + size)
    if fields is None or len(fields.get("op", b"")) != 1:
        return None
    start = pos + 8 + size
    return fields, start, start + _u32(buf[start - 4 : start])
