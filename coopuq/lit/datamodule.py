"""The LightningDataModule over prediction windows, with delay augmentation for training."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import lightning as L
import numpy as np
import torch

from coopuq.data.index import load_index
from coopuq.data.windows import WindowConfig, WindowDataset

VALIDATION_SPLIT = "val"


class WindowDataModule(L.LightningDataModule):
    """Train on the `train` split with neighbour data 0–`max_delay` steps stale; validate on a
    fixed subset of the `val` split without delay. The test split is never read here: it is
    what Table I reports."""

    def __init__(
        self,
        root: Path,
        window: WindowConfig,
        batch_size: int = 32,
        num_workers: int = 0,
        max_delay: int = 2,
        val_windows: int = 512,
        seed: int = 0,
    ):
        super().__init__()
        self.root, self.window, self.batch_size = Path(root), window, batch_size
        self.num_workers, self.max_delay, self.val_windows, self.seed = (
            num_workers,
            max_delay,
            val_windows,
            seed,
        )

    def setup(self, stage: str | None = None) -> None:
        splits = list(load_index(self.root)["splits"])
        if VALIDATION_SPLIT not in splits:
            raise ValueError(
                f"{self.root}: no {VALIDATION_SPLIT!r} split to validate on (splits: {splits}); "
                "build the dataset with dataset.episodes.val >= 1"
            )
        train_cfg = dataclasses.replace(self.window, delay=0, max_delay=self.max_delay)
        self.train_set = WindowDataset(self.root, "train", train_cfg, seed=self.seed)
        val = WindowDataset(
            self.root, VALIDATION_SPLIT, dataclasses.replace(self.window, delay=0), seed=self.seed
        )
        pick = np.random.default_rng(self.seed).permutation(len(val))[: self.val_windows]
        self.val_set = torch.utils.data.Subset(val, sorted(pick.tolist()))

    def _loader(self, data, shuffle: bool) -> torch.utils.data.DataLoader:
        gen = torch.Generator().manual_seed(self.seed)
        return torch.utils.data.DataLoader(
            data,
            batch_size=self.batch_size,
            shuffle=shuffle,
            generator=gen,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self):
        return self._loader(self.train_set, shuffle=True)

    def val_dataloader(self):
        return self._loader(self.val_set, shuffle=False)
