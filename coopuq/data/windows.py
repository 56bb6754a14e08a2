"""Prediction windows for learning: τ past grids, h future labels, neighbours' data.

For robot i and time t every frame of the window, past and future, is expressed in the ego
frame at t (docs/conventions.md). Per fusion mode:

* `none`: the robot's own scans at t−τ+1 … t.
* `early` (eq. 3–4): neighbours within `comm_radius` send their scans; each scan taken at
  s−d (d = delay steps) is moved through Γ with the sender's pose of that time (plus
  localisation noise) into the ego frame at t, points that hit the ego robot's own body are
  dropped, and all scans of a frame are rasterised together.
* `late`: additionally each neighbour's own window, in its own frame at t−d (it forecasts from
  its own scans and sends the forecast, which the ego warps), with that frame's noisy pose
  relative to the ego frame.

Labels: ground truth rasterised from the recorded world (simulated data) or the robot's own
future scans (real recordings). Shards open lazily inside each DataLoader worker.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from numba import njit

from coopuq.data.index import load_index
from coopuq.data.schema import LABELS_SCANS, LABELS_WORLD, EpisodeData
from coopuq.data.shards import ShardReader
from coopuq.geometry import relative_pose
from coopuq.ground_truth import GroundTruthRasterizer

FUSION_MODES = ("none", "early", "late", "middle")


@dataclass(frozen=True)
class WindowConfig:
    fusion: str = "none"
    past: int = 5  # τ
    future: int = 5  # h
    delay: int = 0  # steps of neighbour staleness (2 = 200 ms)
    max_delay: int | None = None  # > delay: a delay drawn per window in [delay, max_delay]
    neighbor_windows: bool | None = None  # neighbours' own windows (default: late, middle)
    pose_noise: float = 0.0  # m, std of the noise on shared positions
    heading_noise: float = 0.0  # rad, std of the noise on shared headings
    comm_radius: float = 7.0
    max_neighbors: int = 2
    size: int = 64
    resolution: float = 0.1
    labels: str = "auto"  # world, scans, or auto (world when the data has it)
    cache_episodes: int = field(default=64, metadata={"artifact": False})  # per worker

    def __post_init__(self):
        if self.fusion not in FUSION_MODES:
            raise ValueError(f"fusion must be one of {FUSION_MODES}, got {self.fusion!r}")
        if self.past < 1 or self.future < 1 or self.delay < 0:
            raise ValueError("past and future must be >= 1 and delay >= 0")
        if self.max_delay is not None and self.max_delay < self.delay:
            raise ValueError(f"max_delay {self.max_delay} < delay {self.delay}")

    @property
    def with_neighbor_windows(self) -> bool:
        if self.neighbor_windows is None:
            return self.fusion in ("late", "middle")
        return self.neighbor_windows and self.fusion != "none"


@njit(cache=True)
def _splat(grid, frame, ranges, cos_a, sin_a, max_range, phi, ox, oy, mx, my, mr2, res, size):
    """Rasterise one scan into grid[frame] after a rigid move (phi, ox, oy); drop points within
    sqrt(mr2) of (mx, my) (the ego body) — all in the ego frame."""
    c, s = np.cos(phi), np.sin(phi)
    half = size // 2
    for b in range(ranges.shape[0]):
        r = ranges[b]
        if not (r > 0.0 and r < max_range):
            continue
        x = r * (cos_a[b] * c - sin_a[b] * s) + ox
        y = r * (sin_a[b] * c + cos_a[b] * s) + oy
        if (x - mx) ** 2 + (y - my) ** 2 < mr2:
            continue
        col = int(np.floor(x / res)) + half
        row = int(np.floor(y / res)) + half
        if 0 <= row < size and 0 <= col < size:
            grid[frame, row, col] = 1.0


class WindowDataset(torch.utils.data.Dataset):
    """Windows of one split of a dataset directory (see the module docstring)."""

    def __init__(
        self, root: str | Path, split: str, cfg: WindowConfig = WindowConfig(), seed: int = 0
    ):
        self.root, self.split, self.cfg, self.seed = Path(root), split, cfg, seed
        index = load_index(self.root)
        if split not in index["splits"]:
            raise ValueError(f"{root}: no split {split!r}; splits: {list(index['splits'])}")
        self.labels = index.get("labels", LABELS_WORLD) if cfg.labels == "auto" else cfg.labels
        if self.labels == LABELS_WORLD and index.get("labels") == LABELS_SCANS:
            raise ValueError(f"{root}: a real recording has no world state; use labels=scans")
        self.readers = [
            ShardReader(self.root / s["file"]) for s in index["shards"] if s["split"] == split
        ]
        self.items = self._index()
        self._cache: OrderedDict = OrderedDict()

    def _index(self) -> np.ndarray:
        """(W, 4) int64 rows (shard, episode, robot, t) of every window whose robot is active
        over all its τ + h frames."""
        past, future = self.cfg.past, self.cfg.future
        rows = []
        for s, reader in enumerate(self.readers):
            for e, key in enumerate(reader.episode_keys()):
                active = reader.active(key)
                t_len = active.shape[0]
                if t_len < past + future:
                    continue
                ok = np.ones((t_len - past - future + 1, active.shape[1]), bool)
                for k in range(past + future):
                    ok &= active[k : k + len(ok)]
                ts, robots = np.nonzero(ok)
                rows.append(
                    np.column_stack(
                        [np.full(len(ts), s), np.full(len(ts), e), robots, ts + past - 1]
                    )
                )
            reader.close()  # reopened lazily in the worker that reads
        return np.concatenate(rows).astype(np.int64) if rows else np.zeros((0, 4), np.int64)

    def __len__(self) -> int:
        return len(self.items)

    def _episode(self, s: int, e: int) -> tuple[EpisodeData, object, np.ndarray, np.ndarray]:
        key = (s, e)
        hit = self._cache.get(key)
        if hit is None:
            reader = self.readers[s]
            ep = reader.episode(reader.episode_keys()[e])
            angles = reader.layout.angles
            gt = None
            if ep.world is not None:
                gt = GroundTruthRasterizer(
                    ep.world.width,
                    ep.world.height,
                    ep.world.obstacles,
                    self.cfg.size,
                    self.cfg.resolution,
                )
            hit = (ep, gt, np.cos(angles), np.sin(angles), reader.layout.max_range)
            self._cache[key] = hit
            if len(self._cache) > self.cfg.cache_episodes:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return hit

    def neighbours(self, ep: EpisodeData, i: int, t_sent: int) -> list[int]:
        """Robots (nearest first, up to K) active at t_sent within comm_radius of robot i."""
        if t_sent < 0:
            return []
        p = ep.poses[t_sent, :, :2]
        d = np.hypot(*(p - p[i]).T)
        ok = ep.active[t_sent] & (d <= self.cfg.comm_radius)
        ok[i] = False
        order = [j for j in np.argsort(d, kind="stable") if ok[j]]
        return order[: self.cfg.max_neighbors]

    def _noisy(self, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        c = self.cfg
        if c.pose_noise == 0 and c.heading_noise == 0:
            return pose
        return pose + rng.normal(0.0, 1.0, 3) * (c.pose_noise, c.pose_noise, c.heading_noise)

    def _grids(self, ep, cos_a, sin_a, max_range, sources, ref, rng, mask_robot=None):
        """(τ, S, S): for each past frame, the scans of `sources` [(robot, step offset)]."""
        c = self.cfg
        grid = np.zeros((c.past, c.size, c.size), np.float32)
        t_ref = int(ref[0])
        ref_pose = ep.poses[t_ref, ref[1]]
        mr2 = (ep.robot_radius + c.resolution) ** 2 if mask_robot is not None else -1.0
        scans = []  # (frame, robot, step, pose as sent) of each scan, in the order noise is drawn
        for f in range(c.past):
            s = t_ref - c.past + 1 + f
            for robot, lag in sources:
                ts = s - lag
                if ts < 0 or not ep.active[ts, robot]:
                    continue
                pose = ep.poses[ts, robot]
                if lag or robot != ref[1]:
                    pose = self._noisy(pose, rng)
                scans.append((f, robot, ts, pose))
        if not scans:
            return grid
        # one batched call per window: relative_pose costs ~30 µs a call, whatever its size
        rel = relative_pose(np.array([pose for *_, pose in scans]), ref_pose)
        if mask_robot is not None:
            masked = relative_pose(ep.poses[[ts for _, _, ts, _ in scans], mask_robot], ref_pose)
        for k, (f, robot, ts, _) in enumerate(scans):
            ox, oy, phi = rel[k]
            mx = my = 0.0
            if mask_robot is not None and robot != mask_robot:
                mx, my = masked[k, 0], masked[k, 1]
            _splat(
                grid,
                f,
                ep.scans[ts, robot],
                cos_a,
                sin_a,
                max_range,
                phi,
                ox,
                oy,
                mx,
                my,
                mr2 if robot != mask_robot else -1.0,
                c.resolution,
                c.size,
            )
        return grid

    def _labels(self, ep, gt, cos_a, sin_a, max_range, i: int, t: int) -> np.ndarray:
        c = self.cfg
        frames = np.arange(t + 1, t + c.future + 1)
        if self.labels == LABELS_WORLD:
            circles = []
            for u in frames:
                others = [j for j in np.flatnonzero(ep.active[u]) if j != i]
                robots = np.column_stack(
                    [ep.poses[u, others, :2], np.full(len(others), ep.robot_radius)]
                )
                circles.append(np.concatenate([ep.world.human_legs[u].reshape(-1, 3), robots]))
            poses = np.repeat(ep.poses[t, i][None], c.future, axis=0)
            return gt(poses, circles).astype(np.float32)
        out = np.zeros((c.future, c.size, c.size), np.float32)
        rel = relative_pose(ep.poses[frames, i], ep.poses[t, i])
        for f, u in enumerate(frames):
            ox, oy, phi = rel[f]
            _splat(
                out,
                f,
                ep.scans[u, i],
                cos_a,
                sin_a,
                max_range,
                phi,
                ox,
                oy,
                0.0,
                0.0,
                -1.0,
                c.resolution,
                c.size,
            )
        return out

    def _input(self, ep, cache, i: int, t: int, delay: int, rng) -> np.ndarray:
        """(τ, S, S) robot i's input window at t: own scans, plus neighbours' for early."""
        _, _, cos_a, sin_a, max_range = cache
        sources = [(i, 0)]
        if self.cfg.fusion == "early":
            sources += [(j, delay) for j in self.neighbours(ep, i, t - delay)]
        return self._grids(ep, cos_a, sin_a, max_range, sources, (t, i), rng, mask_robot=i)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        c = self.cfg
        s, e, i, t = (int(v) for v in self.items[index])
        cache = self._episode(s, e)
        ep, gt, cos_a, sin_a, max_range = cache
        rng = np.random.default_rng([self.seed, index])
        delay = c.delay
        if c.max_delay is not None and c.max_delay > c.delay:
            delay = int(rng.integers(c.delay, c.max_delay + 1))
        t_sent = t - delay
        nbrs = self.neighbours(ep, i, t_sent) if c.fusion != "none" else []
        ref = ep.poses[t, i]
        rel_past = relative_pose(ep.poses[t - c.past + 1 : t + 1, i], ref)
        item = {
            "past": self._input(ep, cache, i, t, delay, rng),
            "future": self._labels(ep, gt, cos_a, sin_a, max_range, i, t),
            "poses": rel_past.astype(np.float32),
            "index": np.array([s, e, i, t], np.int64),
            "delay": np.array(delay, np.int64),
        }
        k = c.max_neighbors
        n_pose = np.zeros((k, 3), np.float32)
        n_mask = np.zeros(k, np.float32)
        if c.with_neighbor_windows:
            n_past = np.zeros((k, c.past, c.size, c.size), np.float32)
            for slot, j in enumerate(nbrs):
                # what neighbour j itself would have fed its predictor at the time it sent
                n_past[slot] = self._input(ep, cache, j, t_sent, delay, rng)
            item["neighbor_past"] = n_past
        for slot, j in enumerate(nbrs):
            n_pose[slot] = relative_pose(self._noisy(ep.poses[t_sent, j], rng), ref)
            n_mask[slot] = 1.0
        item["neighbor_pose"], item["neighbor_mask"] = n_pose, n_mask
        return {key: torch.from_numpy(v) for key, v in item.items()}
