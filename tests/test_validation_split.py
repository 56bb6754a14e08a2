"""Validation reads the `val` split, never the `test` split that Table I reports."""

from __future__ import annotations

import json

import pytest

from coopuq.data.build import SPLITS, episode_seed
from coopuq.data.windows import WindowConfig
from coopuq.lit.datamodule import WindowDataModule
from tests.dataset_fixtures import copy_dataset, shared_tiny


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return shared_tiny(tmp_path_factory)


def test_validation_windows_come_from_the_val_split(tiny):
    data = WindowDataModule(tiny, WindowConfig(fusion="none"), val_windows=4)
    data.setup()
    assert data.train_set.split == "train"
    assert data.val_set.dataset.split == "val"
    index = json.loads((tiny / "index.json").read_text())
    val_files = {s["file"] for s in index["shards"] if s["split"] == "val"}
    assert val_files and all(r.path.name in val_files for r in data.val_set.dataset.readers)


def test_a_dataset_without_val_is_refused_in_one_line(tiny, tmp_path):
    ds = copy_dataset(tiny, tmp_path / "ds")
    index = json.loads((ds / "index.json").read_text())
    index["shards"] = [s for s in index["shards"] if s["split"] != "val"]
    index["splits"].pop("val")
    (ds / "index.json").write_text(json.dumps(index))
    with pytest.raises(ValueError, match=r"no 'val' split to validate on.*episodes.val >= 1"):
        WindowDataModule(ds, WindowConfig(fusion="none")).setup()


def test_adding_val_left_train_and_test_episode_seeds_alone():
    # The seeds of datasets built before the val split existed (splits train 0, test 1).
    assert SPLITS["train"] == 0 and SPLITS["test"] == 1
    assert len({episode_seed(3, split, 0) for split in SPLITS}) == len(SPLITS)
