"""Prediction windows of a dataset's recorded episodes, for learning.

`WindowDataset` lists every window of one split (robot i at step t, active over all τ + h
frames) and builds each with `coopuq.perception`: the inputs with
`coopuq.perception.windows.window_inputs` (fusion modes, delay, noise: see there), the labels
with `coopuq.perception.labels` (`WindowConfig.labels`, default `fused_scans`, and any
`extra_labels` as `future_<mode>`). The live counterpart over environment steps is
`coopuq.perception.online.OnlineWindows`. Shards open lazily inside each DataLoader worker.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch

from coopuq.data.index import load_index
from coopuq.data.schema import LABELS_SCANS, EpisodeData
from coopuq.data.shards import ShardReader
from coopuq.ground_truth import GroundTruthRasterizer
from coopuq.perception.config import FUSION_MODES, LABEL_MODES, ORACLE, WindowConfig
from coopuq.perception.grids import Lidar
from coopuq.perception.labels import window_labels
from coopuq.perception.windows import complete_windows, window_inputs, window_neighbours

__all__ = ["FUSION_MODES", "LABEL_MODES", "WindowConfig", "WindowDataset"]


class WindowDataset(torch.utils.data.Dataset):
    """Windows of one split of a dataset directory (see the module docstring).

    Item: past (τ, S, S), future (h, S, S) in `cfg.labels`, future_<mode> (h, S, S) for each
    extra label mode, poses (τ, 3), index (shard, episode, robot, t), delay, neighbor_past
    (K, τ, S, S) with neighbour windows, neighbor_pose (K, 3), neighbor_mask (K,): torch
    tensors. The random draws of item k come from `np.random.default_rng([seed, k])`.
    """

    def __init__(
        self, root: str | Path, split: str, cfg: WindowConfig | None = None, seed: int = 0
    ):
        cfg = WindowConfig() if cfg is None else cfg
        self.root, self.split, self.cfg, self.seed = Path(root), split, cfg, seed
        index = load_index(self.root)
        if split not in index["splits"]:
            raise ValueError(f"{root}: no split {split!r}; splits: {list(index['splits'])}")
        if ORACLE in cfg.label_modes and index.get("labels") == LABELS_SCANS:
            raise ValueError(
                f"{root}: a real recording has no world state for labels=oracle; "
                f"use fused_scans or own_scans"
            )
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
                ts, robots = np.nonzero(complete_windows(reader.active(key), past + future))
                rows.append(
                    np.column_stack(
                        [np.full(len(ts), s), np.full(len(ts), e), robots, ts + past - 1]
                    )
                )
            reader.close()  # reopened lazily in the worker that reads
        return np.concatenate(rows).astype(np.int64) if rows else np.zeros((0, 4), np.int64)

    def __len__(self) -> int:
        return len(self.items)

    def _episode(self, s: int, e: int) -> tuple[EpisodeData, GroundTruthRasterizer | None, Lidar]:
        """Episode e of shard s (cached), its world's rasterizer (oracle labels only) and its
        beam layout."""
        key = (s, e)
        hit = self._cache.get(key)
        if hit is None:
            reader = self.readers[s]
            ep = reader.episode(reader.episode_keys()[e])
            layout = reader.layout
            gt = None
            if ep.world is not None and ORACLE in self.cfg.label_modes:
                w = ep.world
                gt = GroundTruthRasterizer(
                    w.width, w.height, w.obstacles, self.cfg.size, self.cfg.resolution
                )
            hit = (ep, gt, Lidar.from_angles(layout.angles, layout.max_range))
            self._cache[key] = hit
            if len(self._cache) > self.cfg.cache_episodes:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return hit

    def neighbours(self, ep: EpisodeData, i: int, t_sent: int) -> list[int]:
        """Robots (nearest first, up to K) active at t_sent within comm_radius of robot i."""
        return window_neighbours(ep, self.cfg, i, t_sent)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        c = self.cfg
        s, e, i, t = (int(v) for v in self.items[index])
        ep, gt, lidar = self._episode(s, e)
        rng = np.random.default_rng([self.seed, index])
        inputs = window_inputs(ep, lidar, c, i, t, rng)
        labels = {mode: window_labels(ep, lidar, c, i, t, mode, gt) for mode in c.label_modes}
        item = {"past": inputs.pop("past"), "future": labels[c.labels]}
        for mode in c.extra_labels:
            item[f"future_{mode}"] = labels[mode].copy()
        item["poses"] = inputs.pop("poses")
        item["index"] = np.array([s, e, i, t], np.int64)
        item.update(inputs)  # delay, neighbor_past (with neighbour windows), pose, mask
        return {key: torch.from_numpy(v) for key, v in item.items()}
