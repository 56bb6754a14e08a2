"""What a window's forecast is scored on: its h future grids, in the ego frame at t.

Label modes (`WindowConfig.labels`, `extra_labels`; docs/conventions.md, "Labels"):

* `fused_scans` (default; the paper's labels): at each future step u = t + 1 … t + h, the
  scans of the ego and of every other robot active at u, whatever the distance (the label is
  what the team observed, not what reached the ego), placed with true poses and no delay,
  points of the others' scans on the ego's own body dropped as in the inputs.
* `own_scans`: the ego's own future scans (SOGMP's convention; a single robot's view).
* `oracle`: the true occupancy of the recorded world (`coopuq.ground_truth`): obstacle
  interiors and occluded cells included. Simulated data only.

Labels need the future, so only recorded episodes have them; they draw no random numbers.
"""

from __future__ import annotations

import numpy as np

from coopuq.ground_truth import GroundTruthRasterizer, ground_truth_for_episode
from coopuq.perception.config import FUSED_SCANS, ORACLE, OWN_SCANS, WindowConfig
from coopuq.perception.grids import Lidar, Track, scan_grids

__all__ = ["fused_scan_labels", "oracle_labels", "own_scan_labels", "window_labels"]


def _future(cfg: WindowConfig, t: int) -> range:
    return range(t + 1, t + cfg.future + 1)


def own_scan_labels(
    track: Track, lidar: Lidar, cfg: WindowConfig, robot: int, t: int
) -> np.ndarray:
    """(h, S, S) float32: the robot's own scans of t + 1 … t + h in its frame at t."""
    return scan_grids(track, lidar, cfg, robot, t, _future(cfg, t), [(robot, 0)], None)


def fused_scan_labels(
    track: Track, lidar: Lidar, cfg: WindowConfig, robot: int, t: int
) -> np.ndarray:
    """(h, S, S) float32: every active robot's scans of t + 1 … t + h in robot's frame at t."""
    others = [j for j in range(track.active.shape[1]) if j != robot]
    sources = [(robot, 0)] + [(j, 0) for j in others]
    return scan_grids(track, lidar, cfg, robot, t, _future(cfg, t), sources, None)


def oracle_labels(
    episode, rasterizer: GroundTruthRasterizer, cfg: WindowConfig, robot: int, t: int
) -> np.ndarray:
    """(h, S, S) float32: true occupancy at t + 1 … t + h in robot's frame at t; episode is an
    `EpisodeData` with its world state, rasterizer a `GroundTruthRasterizer` of its world."""
    steps = np.asarray(_future(cfg, t))
    ref = episode.poses[t, robot]
    return ground_truth_for_episode(episode, robot, steps, ref, rasterizer)


def window_labels(
    episode,
    lidar: Lidar,
    cfg: WindowConfig,
    robot: int,
    t: int,
    mode: str,
    rasterizer: GroundTruthRasterizer | None = None,
) -> np.ndarray:
    """(h, S, S) float32 labels of robot's window at t in `mode` (`LABEL_MODES`); `oracle`
    needs the episode's world and its rasterizer."""
    if mode == FUSED_SCANS:
        return fused_scan_labels(episode, lidar, cfg, robot, t)
    if mode == OWN_SCANS:
        return own_scan_labels(episode, lidar, cfg, robot, t)
    if mode == ORACLE:
        if rasterizer is None or getattr(episode, "world", None) is None:
            raise ValueError("labels=oracle needs the recorded world state (simulated data)")
        return oracle_labels(episode, rasterizer, cfg, robot, t)
    raise ValueError(f"unknown label mode {mode!r}")
