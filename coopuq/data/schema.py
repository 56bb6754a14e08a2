"""What a dataset stores: one `EpisodeData` per episode, many episodes per HDF5 shard.

An episode holds, for each of its T steps (10 Hz) and N robots, the scan taken at step t, the
pose at which it was taken and the robot's velocity, plus, for simulated data, the world state
needed for ground truth (pedestrian legs and bodies, obstacle polygons, arena). Real recordings
have no world state (`world` is None): their labels are the future observed scans.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SCHEMA_VERSION = 1
LABELS_WORLD = "world"  # ground truth rasterised from the recorded world state
LABELS_SCANS = "scans"  # SOGMP's convention: future observed scans are the labels


@dataclass
class WorldTrack:
    """The simulated world over an episode (absent for real recordings)."""

    width: float
    height: float
    obstacles: list[np.ndarray]  # convex CCW polygons (K, 2) float64, static
    human_position: np.ndarray  # (T, M, 2) float32
    human_radius: np.ndarray  # (M,) float32
    human_legs: np.ndarray  # (T, M, 2, 3) float32 leg circles x, y, r


@dataclass
class EpisodeData:
    """One episode of N robots over T steps."""

    scans: np.ndarray  # (T, N, B) float32 ranges in metres, max_range = no return
    poses: np.ndarray  # (T, N, 3) float64 world x, y, theta at which each scan was taken
    velocities: np.ndarray  # (T, N, 2) float32 world-frame velocity
    active: np.ndarray  # (T, N) bool: the robot is in the world at step t
    timestamps: np.ndarray  # (T,) float64 seconds since the episode's start
    robot_radius: float = 0.2
    goals: np.ndarray | None = None  # (N, 2) float64 (None for real recordings)
    events: list[str | None] = field(default_factory=list)  # per robot terminal event
    world: WorldTrack | None = None
    meta: dict = field(default_factory=dict)  # layout, scenario, episode seed, source, ...

    @property
    def num_steps(self) -> int:
        return int(self.scans.shape[0])

    @property
    def num_robots(self) -> int:
        return int(self.scans.shape[1])

    def robot_disks(self, t: int) -> np.ndarray:
        """(A, 3) disks of the robots active at step t (for ground truth)."""
        idx = np.flatnonzero(self.active[t])
        return np.column_stack([self.poses[t, idx, :2], np.full(len(idx), self.robot_radius)])


@dataclass(frozen=True)
class BeamLayout:
    """The LiDAR every scan of a dataset is expressed in."""

    angles: np.ndarray  # (B,) robot-frame beam angles, radians
    max_range: float

    @property
    def num_beams(self) -> int:
        return int(self.angles.shape[0])
