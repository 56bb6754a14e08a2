"""LaserScan messages of one topic → `RawScans`: checked, put in one beam order, reassembled.

Every message's sensor description is checked before it is used, and a message that no
sensor could have sent (NaN or infinite angles, a zero increment, NaN limits, range_max below
range_min, no ranges) is a one-line RecordingError naming the file, the topic, the message
and the field. A clockwise sensor (negative angle_increment) has its beams reversed into
counter-clockwise order. Safety scanners such as the PSEN scan publish one revolution as
several messages over consecutive angle ranges; those fragments are reassembled.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopuq.data.recording_errors import RecordingWarning, recording_error

__all__ = ["RawScans", "assemble_scans"]

_TWO_PI = 2.0 * math.pi
_MAX_OFFSET = 1e7  # beams; a fragment further from the first than this is not one


@dataclass
class RawScans:
    """The LaserScan messages of one topic, as the sensor delivered them.

    Beam j of every scan points at angle_min + j * angle_increment in frame `frame_id`
    (angle_increment > 0). Scans are in the order they were received; their stamps are the
    sensor's clock and may jump or go back where that clock did (`resample.split_at_gaps`).
    """

    stamps: np.ndarray  # (T,) float64 seconds, receive order: header stamps (receive time if 0)
    ranges: np.ndarray  # (T, B_src) float32 metres, unfiltered (0, inf, NaN kept)
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    frame_id: str
    topic: str
    messages_per_scan: int = 1  # > 1 when fragments were reassembled into whole scans


@dataclass(frozen=True)
class _Sensor:
    """One message's beam geometry and limits, beams in counter-clockwise order."""

    angle_min: float
    increment: float
    range_min: float
    range_max: float
    frame: str
    ranges: np.ndarray  # (B,) float32


def _sensor(m: Any) -> _Sensor:
    """The checked sensor description of LaserScan `m`; ValueError naming the bad field."""
    angle_min, inc = float(m.angle_min), float(m.angle_increment)
    range_min, range_max = float(m.range_min), float(m.range_max)
    ranges = np.asarray(m.ranges, dtype=np.float32)
    if not (math.isfinite(angle_min) and abs(angle_min) <= 2 * _TWO_PI):
        raise ValueError(f"angle_min is {angle_min}; it must be an angle within +-4 pi rad")
    if not (math.isfinite(inc) and inc != 0.0 and abs(inc) <= _TWO_PI):
        raise ValueError(
            f"angle_increment is {inc}; it must be finite, non-zero and within +-2 pi rad"
        )
    if not (math.isfinite(range_min) and range_min >= 0.0):
        raise ValueError(f"range_min is {range_min}; it must be finite and >= 0")
    if math.isnan(range_max) or range_max <= 0.0:
        raise ValueError(f"range_max is {range_max}; it must be a number > 0")
    if range_max < range_min:
        raise ValueError(f"range_max {range_max:g} is below range_min {range_min:g}")
    if ranges.ndim != 1 or ranges.size == 0:
        raise ValueError("the message has no ranges")
    if inc < 0.0:  # clockwise: the same beams, listed counter-clockwise
        angle_min, inc, ranges = angle_min + inc * (ranges.size - 1), -inc, ranges[::-1]
    if ranges.size * inc > _TWO_PI + inc:
        raise ValueError(
            f"{ranges.size} beams at angle_increment {inc:.6g} rad span "
            f"{math.degrees(ranges.size * inc):.1f} deg > 360 deg"
        )
    frame = str(m.header.frame_id).strip("/")
    return _Sensor(angle_min, inc, range_min, range_max, frame, ranges)


def _check(path: Path, topic: str, msgs: list[tuple[float, Any]]) -> list[_Sensor]:
    """Each message's sensor, all of one sensor: RecordingError at the first that is not."""
    sensors = []
    for k, (stamp, m) in enumerate(msgs):
        try:
            sensors.append(_sensor(m))
        except ValueError as err:
            where = f"message {k + 1} of {len(msgs)} (stamp {stamp:.3f} s)"
            raise recording_error(path, f"{topic}: {where}: {err}") from None
    first = sensors[0]
    for k, s in enumerate(sensors):
        if (s.range_min, s.range_max) != (first.range_min, first.range_max):
            raise recording_error(
                path,
                f"{topic}: the sensor's limits change over time (message {k + 1}: range "
                f"{s.range_min:g}..{s.range_max:g} m, first: {first.range_min:g}.."
                f"{first.range_max:g} m)",
            )
        if s.frame != first.frame:
            raise recording_error(
                path, f"{topic}: the frame changes over time ({first.frame!r}, then {s.frame!r})"
            )
        if abs(s.increment - first.increment) > 1e-6 * first.increment:
            raise recording_error(
                path,
                f"{topic}: angle_increment changes over time ({first.increment:.6g} rad, then "
                f"{s.increment:.6g} rad in message {k + 1})",
            )
    return sensors


def assemble_scans(path: Path, topic: str, msgs: list[tuple[float, Any]]) -> RawScans:
    """Stack LaserScan messages [(stamp, msg)] in receive order, reassembling fragments.

    Messages that cover consecutive angle ranges of one revolution are joined into whole
    scans (stamped with their first fragment); revolutions missing a fragment are dropped
    with a RecordingWarning.
    """
    if not msgs:
        raise recording_error(path, f"topic {topic!r} has no messages")
    sensors = _check(path, topic, msgs)
    inc = sensors[0].increment
    a0 = min(s.angle_min for s in sensors)
    pieces: dict[int, int] = {}  # first beam of a fragment → its number of beams
    offsets = []
    for s in sensors:
        x = (s.angle_min - a0) / inc
        if not (math.isfinite(x) and x < _MAX_OFFSET):
            raise recording_error(path, f"{topic}: scans change their beam layout")
        off = int(round(x))
        if abs(x - off) > 0.05 or pieces.setdefault(off, s.ranges.size) != s.ranges.size:
            raise recording_error(
                path, f"{topic}: scans change their beam layout and are not fragments"
            )
        offsets.append(off)
    starts = sorted(pieces)
    if any(a + pieces[a] != b for a, b in zip(starts, starts[1:], strict=False)):
        raise recording_error(
            path, f"{topic}: scan fragments overlap or leave gaps between their angles"
        )
    beams = starts[-1] + pieces[starts[-1]]
    if beams * inc > _TWO_PI + inc:
        raise recording_error(
            path,
            f"{topic}: {len(starts)} fragments of {beams} beams at {inc:.6g} rad span "
            f"{math.degrees(beams * inc):.1f} deg > 360 deg",
        )
    stamps, rows, dropped, group = [], [], 0, {}
    group_stamp = 0.0
    for (stamp, _), s, off in zip(msgs, sensors, offsets, strict=True):
        if off == starts[0] or off in group:
            dropped += bool(group)
            group, group_stamp = {}, stamp
        group[off] = s.ranges
        if len(group) == len(starts):
            stamps.append(group_stamp)
            rows.append(np.concatenate([group[a] for a in starts]))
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
        raise recording_error(path, f"{topic}: no complete scan")
    first = sensors[0]
    return RawScans(
        stamps=np.asarray(stamps, dtype=np.float64),
        ranges=np.stack(rows).astype(np.float32, copy=False),
        angle_min=a0,
        angle_increment=inc,
        range_min=first.range_min,
        range_max=first.range_max,
        frame_id=first.frame,
        topic=topic,
        messages_per_scan=len(starts),
    )
