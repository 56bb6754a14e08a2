"""MCAP files with Foxglove's protobuf schemas (what `coopuq-dataset export` writes), read as ROS.

rosbags reads MCAP of the `ros2` profile only. Files written with Foxglove's schemas (our own
exports, Foxglove's SDKs) carry `foxglove.LaserScan` and `foxglove.FrameTransform(s)` messages
instead; this source decodes them with mcap-protobuf-support (the schemas travel inside the
file, so nothing is imported or run) and hands them on in the shape of their ROS counterparts
(`sensor_msgs/LaserScan`, `tf2_msgs/TFMessage`), so `laser_scans` and `tf_tree` take them as
they are:

- LaserScan: ``angle_min = start_angle``, ``angle_increment = (end - start) / (B - 1)``,
  ``range_min = 0`` and ``range_max = +inf`` (the schema has no limits; REP 117's +inf, as
  export writes a beam without a return, stays "no return"). A scan whose `pose` is not the
  identity (a sensor mounted off its frame's origin) is refused: its beams would be misplaced.
- FrameTransforms: each transform as a TF edge ``parent_frame_id -> child_frame_id``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from coopuq.data.recording_errors import recording_error

__all__ = ["FOXGLOVE_LASER_SCAN", "FOXGLOVE_TF", "FoxgloveMcapSource", "mcap_profile"]

FOXGLOVE_LASER_SCAN = "foxglove.LaserScan"
FOXGLOVE_TF = ("foxglove.FrameTransforms", "foxglove.FrameTransform")


def mcap_profile(path: Path) -> tuple[str, set[str]]:
    """(header profile, message encodings of its channels) of the MCAP file `path`."""
    with path.open("rb") as f:
        reader = make_reader(f)
        profile = reader.get_header().profile
        summary = reader.get_summary()
        channels = summary.channels.values() if summary is not None else []
        return profile, {c.message_encoding for c in channels}


def _time(ts: Any) -> SimpleNamespace:
    return SimpleNamespace(sec=int(ts.seconds), nanosec=int(ts.nanos))


def _header(ts: Any, frame: str) -> SimpleNamespace:
    return SimpleNamespace(stamp=_time(ts), frame_id=frame)


def _is_identity(pose: Any) -> bool:
    """No offset and no rotation (an unset quaternion, all zero, counts as none)."""
    p, q = pose.position, pose.orientation
    return p.x == p.y == p.z == 0.0 and q.x == q.y == q.z == 0.0


def laser_scan_as_ros(msg: Any) -> SimpleNamespace:
    """A foxglove.LaserScan in the shape of a sensor_msgs/LaserScan; ValueError if misplaced."""
    if msg.HasField("pose") and not _is_identity(msg.pose):
        raise ValueError(
            f"foxglove.LaserScan in frame {msg.frame_id!r} has a non-identity pose; "
            "import reads scans at their frame's origin only"
        )
    n = len(msg.ranges)
    start, end = float(msg.start_angle), float(msg.end_angle)
    increment = (end - start) / (n - 1) if n > 1 else 2.0 * math.pi
    return SimpleNamespace(
        header=_header(msg.timestamp, msg.frame_id),
        angle_min=start,
        angle_increment=increment,
        range_min=0.0,
        range_max=math.inf,
        ranges=list(msg.ranges),
    )


def _transform_as_ros(tr: Any) -> SimpleNamespace:
    v, q = tr.translation, tr.rotation
    return SimpleNamespace(
        header=_header(tr.timestamp, tr.parent_frame_id),
        child_frame_id=tr.child_frame_id,
        transform=SimpleNamespace(
            translation=SimpleNamespace(x=v.x, y=v.y, z=v.z),
            rotation=SimpleNamespace(x=q.x, y=q.y, z=q.z, w=q.w),
        ),
    )


def transforms_as_ros(schema: str, msg: Any) -> SimpleNamespace:
    """foxglove.FrameTransform(s) in the shape of a tf2_msgs/TFMessage."""
    items = msg.transforms if schema == "foxglove.FrameTransforms" else [msg]
    return SimpleNamespace(transforms=[_transform_as_ros(tr) for tr in items])


class FoxgloveMcapSource:
    """A protobuf MCAP behind the interface of recordings' sources: topics and messages.

    `topics` maps topic → schema name (e.g. foxglove.LaserScan); `messages` yields
    (topic, log time ns, message) in log-time order, scans and transforms in ROS shape.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file = path.open("rb")
        try:
            self._reader = make_reader(self._file, decoder_factories=[DecoderFactory()])
            summary = self._reader.get_summary()
            if summary is None:
                raise recording_error(path, "MCAP file without a summary (not finished?)")
            self.topics = {
                c.topic: summary.schemas[c.schema_id].name if c.schema_id else ""
                for c in summary.channels.values()
            }
        except BaseException:
            self._file.close()
            raise

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, Any]]:
        for schema, channel, message, decoded in self._reader.iter_decoded_messages(
            topics=sorted(topics), log_time_order=True
        ):
            name = schema.name if schema is not None else ""
            if name == FOXGLOVE_LASER_SCAN:
                try:
                    decoded = laser_scan_as_ros(decoded)
                except ValueError as err:
                    raise recording_error(self.path, f"{channel.topic}: {err}") from None
            elif name in FOXGLOVE_TF:
                decoded = transforms_as_ros(name, decoded)
            yield channel.topic, int(message.log_time), decoded

    def close(self) -> None:
        self._file.close()
