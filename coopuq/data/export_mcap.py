"""Export one recorded episode as an MCAP file to open and scrub through in Foxglove.

Channels (Foxglove protobuf schemas; every message's log and publish time is
``start_ns + timestamps[t]`` in nanoseconds, and its header timestamp is the same instant):

- ``/tf`` (``foxglove.FrameTransforms``): world → ``robot_<i>`` for the robots active at step t.
- ``/robot_<i>/pose`` (``foxglove.PoseInFrame``, frame ``world``): while robot i is active.
- ``/robot_<i>/scan`` (``foxglove.LaserScan``, frame ``robot_<i>``): while robot i is active.
  Beams without a return (range ≥ ``layout.max_range``) are written as +inf (REP 117), so
  Foxglove draws hits only.
- ``/robot_<i>/ground_truth`` (``foxglove.Grid``, frame ``robot_<i>``): with ``ground_truth``
  only, while robot i is active: one little-endian float32 field ``occupancy``, its pose the
  grid's lower-left corner (−S/2·res, −S/2·res) so that ``grid[r, c]`` lands where
  docs/conventions.md puts it (columns along +x, rows along +y).
- ``/scene`` (``foxglove.SceneUpdate``, frame ``world``): when the episode has a world or goals:
  arena walls, obstacles, goals, robots and pedestrians, every step.

The same input gives the same bytes: times come from the episode alone and nothing is random.
The file is written under a temporary name carrying the export's marker and renamed when
complete; temporaries that an export killed with SIGKILL left beside the same file are removed
by the next export to it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector2_pb2 import Vector2
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.writer import Writer

from coopuq.data.mcap_scene import WORLD_FRAME, SceneStream, offset_pose
from coopuq.data.schema import SCHEMA_VERSION, BeamLayout, EpisodeData
from coopuq.io import atomic_write, orphaned_temporaries

GroundTruth = Callable[[int, int], np.ndarray]

OWNER = "export"  # the marker on this module's temporary files


def export_episode_mcap(
    ep: EpisodeData,
    layout: BeamLayout,
    path: str | os.PathLike[str],
    ground_truth: GroundTruth | None = None,
    grid_resolution: float = 0.1,
    *,
    start_ns: int = 0,
) -> Path:
    """Write episode `ep` to the MCAP file `path` and return its path.

    `ground_truth(robot, t)` gives robot's (S, S) occupancy grid in its ego frame at step t
    (simulated data); it is called for active robots only. `start_ns` is the episode's start
    on the file's clock. The file is written under a temporary name in the same directory and
    renamed once complete, so an error leaves neither a partial file nor the temporary one.
    """
    steps = EpisodeMessages(ep, layout, ground_truth, grid_resolution, start_ns=start_ns)
    path = Path(path)
    _remove_dead_exports(path)
    with atomic_write(path, OWNER) as tmp:
        with open(tmp, "xb") as stream:
            writer = Writer(stream)
            writer.add_metadata("coopuq.episode", steps.metadata())
            for t in range(ep.num_steps):
                steps.write(writer, t, steps.at(t))
            writer.finish()
    return path


def _remove_dead_exports(path: Path) -> None:
    """Remove temporaries of exports to `path` whose process is gone (killed mid-write)."""
    for tmp in orphaned_temporaries(path, OWNER):
        tmp.unlink(missing_ok=True)


# ---------------------------------------------------------------------------------------------
# Validation and timing


def _scan_angles(layout: BeamLayout) -> tuple[float, float]:
    """(start_angle, end_angle) of a LaserScan, which can only hold evenly spaced beams."""
    a = np.asarray(layout.angles, dtype=np.float64)
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError("layout.angles must be a non-empty 1-D array of finite angles")
    if a.size > 1:
        step = (a[-1] - a[0]) / (a.size - 1)
        if step == 0.0 or not np.allclose(np.diff(a), step, rtol=0.0, atol=1e-6):
            raise ValueError("a foxglove.LaserScan needs evenly spaced beam angles")
    return float(a[0]), float(a[-1])


def _check_episode(ep: EpisodeData, layout: BeamLayout, grid_resolution: float) -> None:
    """Raise ValueError where the episode's arrays disagree in shape with each other."""
    if np.ndim(ep.scans) != 3 or ep.scans.shape[2] != layout.num_beams:
        raise ValueError(f"scans must be (T, N, {layout.num_beams}), got {np.shape(ep.scans)}")
    t, n, _ = ep.scans.shape
    expected = {"poses": (t, n, 3), "active": (t, n), "timestamps": (t,)}
    if ep.goals is not None:
        expected["goals"] = (n, 2)
    arrays = {name: getattr(ep, name) for name in expected}
    if ep.world is not None:
        m = np.shape(ep.world.human_radius)[0]
        expected |= {"human_position": (t, m, 2), "human_legs": (t, m, 2, 3)}
        arrays |= {name: getattr(ep.world, name) for name in ("human_position", "human_legs")}
    for name, shape in expected.items():
        if np.shape(arrays[name]) != shape:
            raise ValueError(f"{name} has shape {np.shape(arrays[name])}, expected {shape}")
    if not (np.isfinite(grid_resolution) and grid_resolution > 0.0):
        raise ValueError(f"grid_resolution must be finite and > 0, got {grid_resolution!r}")


def _log_times(timestamps: np.ndarray, start_ns: int) -> np.ndarray:
    """(T,) int64 nanosecond log times ``start_ns + timestamps``; must not run backwards."""
    ts = np.asarray(timestamps, dtype=np.float64)
    if not np.all(np.isfinite(ts)):
        raise ValueError("timestamps must be finite")
    times = int(start_ns) + np.rint(ts * 1e9).astype(np.int64)
    if times.size and (times[0] < 0 or np.any(np.diff(times) < 0)):
        raise ValueError("log times must be >= 0 and non-decreasing")
    return times


def _metadata(ep: EpisodeData, layout: BeamLayout) -> dict[str, str]:
    """The episode's description as MCAP metadata (string values; JSON where structured)."""
    return {
        "schema_version": str(SCHEMA_VERSION),
        "num_steps": str(ep.num_steps),
        "num_robots": str(ep.num_robots),
        "num_beams": str(layout.num_beams),
        "max_range": repr(float(layout.max_range)),
        "no_return": "inf",
        "robot_radius": repr(float(ep.robot_radius)),
        "events": json.dumps(list(ep.events)),
        "meta": json.dumps(ep.meta, sort_keys=True, default=str),
    }


# ---------------------------------------------------------------------------------------------
# The per-step messages


class EpisodeMessages:
    """An episode's messages step by step, as export writes them (and the forecast MCAP and
    the live viewer send them beside theirs): `at(t)` lists (topic, message) of step t,
    transforms first so that the rest can be placed at once."""

    def __init__(
        self,
        ep: EpisodeData,
        layout: BeamLayout,
        ground_truth: GroundTruth | None = None,
        grid_resolution: float = 0.1,
        *,
        start_ns: int = 0,
        scene: SceneStream | None = None,
    ) -> None:
        self.angles = _scan_angles(layout)
        _check_episode(ep, layout, grid_resolution)
        self.times = _log_times(ep.timestamps, start_ns)
        self.ep, self.layout = ep, layout
        self.ground_truth, self.grid_resolution = ground_truth, grid_resolution
        if scene is None and (ep.world is not None or ep.goals is not None):
            scene = SceneStream(ep)
        self.scene = scene  # a live viewer shares one across its one-step episodes

    def metadata(self) -> dict[str, str]:
        return _metadata(self.ep, self.layout)

    def stamp(self, t: int) -> Timestamp:
        return timestamp(int(self.times[t]))

    def at(self, t: int) -> list[tuple[str, object]]:
        ep, stamp = self.ep, self.stamp(t)
        max_range = np.float32(self.layout.max_range)
        robots = [int(i) for i in np.flatnonzero(ep.active[t])]
        messages: list[tuple[str, object]] = []
        if robots:
            messages.append(("/tf", _transforms(ep.poses[t], robots, stamp)))
        if self.scene is not None:
            messages.append(("/scene", self.scene.update(t, stamp, ep)))
        for i in robots:
            pose = PoseInFrame(timestamp=stamp, frame_id=WORLD_FRAME, pose=_pose(ep.poses[t, i]))
            messages.append((f"/robot_{i}/pose", pose))
            scan = _laser_scan(ep.scans[t, i], max_range, self.angles, i, stamp)
            messages.append((f"/robot_{i}/scan", scan))
            if self.ground_truth is not None:
                grid = self.ground_truth(i, t)
                if np.ndim(grid) != 2 or np.shape(grid)[0] != np.shape(grid)[1]:
                    raise ValueError(
                        f"ground truth grids must be square (S, S), got shape {np.shape(grid)}"
                    )
                message = grid_message(
                    np.asarray(grid)[None], ("occupancy",), self.grid_resolution, i, stamp
                )
                messages.append((f"/robot_{i}/ground_truth", message))
        return messages

    def write(self, writer: Writer, t: int, messages: list[tuple[str, object]]) -> None:
        """Write `messages` at step t's log time."""
        ns = int(self.times[t])
        for topic, message in messages:
            writer.write_message(topic, message, log_time=ns, publish_time=ns, sequence=t)


def timestamp(ns: int) -> Timestamp:
    """A protobuf Timestamp for `ns` nanoseconds on the file's clock."""
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _yaw_quaternion(theta: float) -> Quaternion:
    """The rotation by `theta` about +z."""
    return Quaternion(x=0.0, y=0.0, z=float(np.sin(theta / 2)), w=float(np.cos(theta / 2)))


def _pose(pose: np.ndarray) -> Pose:
    """A 2-D pose (x, y, θ) as a Foxglove Pose on the floor."""
    x, y, theta = (float(v) for v in pose)
    return Pose(position=Vector3(x=x, y=y, z=0.0), orientation=_yaw_quaternion(theta))


def _transforms(poses: np.ndarray, robots: Sequence[int], stamp: Timestamp) -> FrameTransforms:
    """world → robot_<i> for each robot i in `robots`; `poses` is the step's (N, 3)."""
    transforms = []
    for i in robots:
        x, y, theta = (float(v) for v in poses[i])
        transforms.append(
            FrameTransform(
                timestamp=stamp,
                parent_frame_id=WORLD_FRAME,
                child_frame_id=f"robot_{i}",
                translation=Vector3(x=x, y=y, z=0.0),
                rotation=_yaw_quaternion(theta),
            )
        )
    return FrameTransforms(transforms=transforms)


def _laser_scan(
    ranges: np.ndarray,
    max_range: np.float32,
    angles: tuple[float, float],
    robot: int,
    stamp: Timestamp,
) -> LaserScan:
    """One scan in robot's frame, beams without a return as +inf."""
    r = np.asarray(ranges, dtype=np.float32)
    r = np.where(r >= max_range, np.float32(np.inf), r)
    return LaserScan(
        timestamp=stamp,
        frame_id=f"robot_{robot}",
        pose=offset_pose(0.0, 0.0),
        start_angle=angles[0],
        end_angle=angles[1],
        ranges=r.tolist(),
    )


def grid_message(
    layers: np.ndarray, names: Sequence[str], resolution: float, robot: int, stamp: Timestamp
) -> Grid:
    """F ego-frame (S, S) layers (F, S, S) as one float32 Foxglove Grid of F fields, centred on
    robot `robot`: its pose is the grid's lower-left corner (−S/2·res, −S/2·res), so that
    layer[r, c] lands where docs/conventions.md puts it (columns along +x, rows along +y)."""
    g = np.asarray(layers)
    if g.ndim != 3 or g.shape[1] != g.shape[2] or g.shape[0] != len(names):
        raise ValueError(f"grid layers must be (F, S, S) with F = {len(names)}, got {g.shape}")
    fields, size = g.shape[0], g.shape[1]
    corner = -0.5 * size * resolution
    return Grid(
        timestamp=stamp,
        frame_id=f"robot_{robot}",
        pose=offset_pose(corner, corner),
        column_count=size,
        cell_size=Vector2(x=resolution, y=resolution),
        row_stride=4 * fields * size,
        cell_stride=4 * fields,
        fields=[
            PackedElementField(name=name, offset=4 * k, type=PackedElementField.FLOAT32)
            for k, name in enumerate(names)
        ],
        data=np.ascontiguousarray(np.moveaxis(g, 0, -1), dtype="<f4").tobytes(),
    )
