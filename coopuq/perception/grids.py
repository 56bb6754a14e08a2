"""Scans and poses → the grids of one robot's frame: the step both windows and labels share.

A `Track` is what perception reads of an episode, recorded (`coopuq.data.schema.EpisodeData`
has these fields) or live (`coopuq.perception.online.OnlineWindows` keeps the last steps of
each environment as one): per step t and robot j the scan j took at t, the pose it took it at
and whether j was in the world. `scan_grids` moves the scans a robot receives into its frame
at a reference step (Γ of eq. 4 with the sender's pose of the time the scan was taken) and
rasterises them with `coopuq.ogm.rasterize_scans`, one grid per frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopuq.geometry import relative_pose
from coopuq.ogm import beam_directions, rasterize_scans
from coopuq.perception.config import WindowConfig

__all__ = ["Lidar", "Track", "noisy_pose", "scan_grids"]


@dataclass(frozen=True)
class Track:
    """Steps 0 … T − 1 of N robots: scans (T, N, B) float32 ranges, poses (T, N, 3) float64
    world poses at which they were taken, active (T, N) bool, robot_radius (m)."""

    scans: np.ndarray
    poses: np.ndarray
    active: np.ndarray
    robot_radius: float


@dataclass(frozen=True)
class Lidar:
    """The beam layout every scan of a track is expressed in: (B, 2) beam unit vectors in the
    sensor frame (`ogm.beam_directions`) and the max range (no return at or beyond it)."""

    directions: np.ndarray
    max_range: float

    @classmethod
    def from_angles(cls, angles: np.ndarray, max_range: float) -> Lidar:
        return cls(beam_directions(angles), float(max_range))


def noisy_pose(pose: np.ndarray, cfg: WindowConfig, rng: np.random.Generator) -> np.ndarray:
    """A shared pose (3,) as its receiver gets it: plus localisation noise N(0, σ²) with
    σ = (pose_noise, pose_noise, heading_noise), three draws from rng; no draw without noise."""
    if cfg.pose_noise == 0 and cfg.heading_noise == 0:
        return pose
    return pose + rng.normal(0.0, 1.0, 3) * (cfg.pose_noise, cfg.pose_noise, cfg.heading_noise)


def scan_grids(
    track: Track,
    lidar: Lidar,
    cfg: WindowConfig,
    ego: int,
    t_ref: int,
    steps: Sequence[int],
    sources: Sequence[tuple[int, int]],
    rng: np.random.Generator | None,
) -> np.ndarray:
    """(F, S, S) float32: grid f holds the scans robot `ego` has of step steps[f] (F,), in its
    frame at step t_ref.

    sources: (robot j, lag) pairs; frame f gets robot j's scan of step steps[f] − lag when
    that step exists (>= 0) and j was active then. The ego's own scans (j == ego, lag 0) are
    placed with its true pose. Every other scan is placed with the pose its sender had when it
    took it, plus localisation noise when rng is given (`noisy_pose`, drawn frame by frame in
    source order; rng None means true poses), and its points within robot_radius + resolution
    of the ego's true position at that step are dropped: they hit the ego's own body.
    """
    frames, robots, taken, sent = [], [], [], []
    for f, step in enumerate(steps):
        for robot, lag in sources:
            ts = step - lag
            if ts < 0 or not track.active[ts, robot]:
                continue
            pose = track.poses[ts, robot]
            if rng is not None and (lag or robot != ego):
                pose = noisy_pose(pose, cfg, rng)
            frames.append(f)
            robots.append(robot)
            taken.append(ts)
            sent.append(pose)
    if not frames:
        return np.zeros((len(steps), cfg.size, cfg.size), np.float32)
    # the scans' poses as sent, then the ego's true poses when they were taken, in one call:
    # relative_pose costs ~30 µs a call, whatever its size
    rel = relative_pose(np.concatenate([sent, track.poses[taken, ego]]), track.poses[t_ref, ego])
    moves, body = rel[: len(sent)], rel[len(sent) :, :2]
    robots = np.array(robots)
    radius = np.where(robots != ego, track.robot_radius + cfg.resolution, 0.0)
    return rasterize_scans(
        track.scans[taken, robots],
        lidar.directions,
        lidar.max_range,
        moves,
        np.array(frames),
        len(steps),
        body,
        radius,
        cfg.size,
        cfg.resolution,
    )
