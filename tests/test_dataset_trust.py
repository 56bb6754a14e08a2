"""`coopuq-dataset build`: what it refuses, what it never deletes, what it never blesses."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from coopuq.data import build as build_module
from coopuq.data.build import BuildError, DatasetConfig, DatasetConfigError, build_dataset
from coopuq.data.cli import _compose_build
from coopuq.data.inspect import verify
from coopuq.io import DirectoryLock, file_sha256, temporary_sibling
from coopuq.sim.scenarios import load_scenario
from tests.dataset_fixtures import (
    TINY,
    build_tiny,
    copy_dataset,
    error_line,
    listing,
    run_main,
    shared_tiny,
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return shared_tiny(tmp_path_factory)


def _index(root: Path) -> dict:
    return json.loads((root / "index.json").read_text())


def _change_a_value(shard: Path) -> None:
    with h5py.File(shard, "r+") as f:
        f["episodes/00000/scans"][0, 0, 0] = 1.234


# -- a shard is only accepted against its recorded checksum (must fix 2) ------------------


def test_rebuild_replaces_a_changed_shard_instead_of_blessing_it(tiny, tmp_path):
    ds = copy_dataset(tiny, tmp_path / "ds")
    good = (ds / "train-00001.h5").read_bytes()
    _change_a_value(ds / "train-00001.h5")
    assert any("train-00001.h5: checksum mismatch" in p for p in verify(ds))
    untouched = (ds / "train-00000.h5").stat().st_mtime_ns
    rc, _, err = run_main("build", *TINY, f"out={ds}")
    assert rc == 0, err
    assert "warning:" in err and "train-00001.h5: bytes differ from the checksum" in err
    assert (ds / "train-00001.h5").read_bytes() == good  # rebuilt, not rehashed
    assert _index(ds)["shards"] == _index(tiny)["shards"]
    assert (ds / "train-00000.h5").stat().st_mtime_ns == untouched
    assert verify(ds) == []


def test_a_shard_renamed_but_never_recorded_is_rebuilt(tiny, tmp_path):
    """Killed between the shard's rename and its record: the file is not trusted unseen."""
    ds = copy_dataset(tiny, tmp_path / "ds")
    manifest = json.loads((ds / "build.json").read_text())
    del manifest["shards"]["test-00000.h5"]
    (ds / "build.json").write_text(json.dumps(manifest))
    (ds / "index.json").unlink()
    good = (ds / "test-00000.h5").read_bytes()
    _change_a_value(ds / "test-00000.h5")
    build_tiny(ds)
    assert (ds / "test-00000.h5").read_bytes() == good
    assert json.loads((ds / "build.json").read_text())["shards"]["test-00000.h5"] == (
        file_sha256(ds / "test-00000.h5")
    )
    assert verify(ds) == []


def test_an_older_build_without_records_is_checked_against_its_index(tiny, tmp_path):
    ds = copy_dataset(tiny, tmp_path / "ds")
    manifest = json.loads((ds / "build.json").read_text())
    del manifest["shards"]
    (ds / "build.json").write_text(json.dumps(manifest))
    good = (ds / "train-00000.h5").read_bytes()
    _change_a_value(ds / "train-00000.h5")
    with pytest.warns(UserWarning, match="train-00000.h5: bytes differ"):
        build_dataset(_tiny_config(), ds, progress=False)
    assert (ds / "train-00000.h5").read_bytes() == good and verify(ds) == []


def _tiny_config(**kw) -> DatasetConfig:
    cfg = _compose_build(TINY).dataset
    return DatasetConfig(**{**cfg.__dict__, **kw})


# -- only its own temporaries, never a foreign directory (must fix 3) ----------------------


def test_a_rerun_removes_only_temporaries_with_the_build_marker(tiny, tmp_path):
    ds = copy_dataset(tiny, tmp_path / "ds")
    stale = temporary_sibling(ds / "train-00000.h5", owner="build")
    stale.write_bytes(b"half a shard")
    users = [ds / ".foo.tmp-123", ds / ".train-00000.h5.tmp-77", ds / "notes.txt"]
    for p in users:
        p.write_text("mine")
    build_tiny(ds)
    assert not stale.exists()
    assert all(p.read_text() == "mine" for p in users)


def test_a_directory_that_is_not_a_dataset_is_refused_untouched(tmp_path):
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / ".foo.tmp-123").write_text("hidden")
    (foreign / "thesis.tex").write_text("text")
    before = listing(foreign)
    rc, _, err = run_main("build", *TINY, f"out={foreign}")
    assert rc == 2
    assert "not empty and not a coopuq dataset build" in error_line(err)
    assert listing(foreign) == before  # no lock file, no build.json


@pytest.mark.parametrize(
    "out, needle",
    [
        ("", "out= must name the dataset directory, got ''"),
        ("null", "out= must name the dataset directory, got None"),
        ("{file}", "exists and is not a directory"),
        ("{file}/x", "is a file, not a directory"),
    ],
)
def test_bad_out_is_refused_and_nothing_is_written(tmp_path, monkeypatch, out, needle):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("a file")
    before = listing(tmp_path)
    rc, _, err = run_main("build", *TINY, f"out={out.format(file=tmp_path / 'file')}")
    assert rc == 2 and needle in error_line(err)
    assert listing(tmp_path) == before and sorted(os.listdir(tmp_path)) == ["file"]


@pytest.mark.parametrize("content", ["[1, 2]", "not json", '{"config": {}}'])
def test_a_build_json_that_is_not_a_build_record_is_refused(tmp_path, content):
    ds = tmp_path / "ds"
    ds.mkdir()
    (ds / "build.json").write_text(content)
    rc, _, err = run_main("build", *TINY, f"out={ds}")
    assert rc == 2 and "build.json: not a coopuq build record" in error_line(err)
    assert listing(ds) == {"build.json": content.encode()}


def test_a_read_only_filesystem_is_one_line_naming_the_path(tmp_path, monkeypatch):
    def read_only(self, *args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))

    monkeypatch.setattr(Path, "mkdir", read_only)
    out = tmp_path / "ro" / "ds"
    rc, _, err = run_main("build", *TINY, f"out={out}")
    assert rc == 2
    assert error_line(err) == f"coopuq-dataset: error: {out}: Read-only file system"


# -- one build per directory (must fix 6) ----------------------------------------------------


def test_a_second_build_stops_at_the_lock_touching_nothing(tiny, tmp_path):
    ds = copy_dataset(tiny, tmp_path / "ds")
    (ds / "index.json").unlink()  # as if the first build were still running
    theirs = temporary_sibling(ds / "train-00001.h5", owner="build")
    theirs.write_bytes(b"the first build is writing this")
    before = listing(ds)
    with DirectoryLock(ds, what="dataset build"):
        rc, _, err = run_main("build", *TINY, f"out={ds}")
        after = listing(ds)
    assert rc == 2
    assert f"in use by another dataset build (process {os.getpid()})" in error_line(err)
    after.pop(".coopuq.lock"), before.pop(".coopuq.lock", None)  # holds the holder's pid
    assert after == before


# -- inputs checked before anything is written (must fix 8, should fix) --------------------


@pytest.mark.parametrize(
    "override, needle",
    [
        ("dataset.steps=0", "dataset.steps must be an integer ≥ 10 (one window"),
        ("dataset.steps=12.5", "dataset.steps must be an integer, got '12.5'"),
        ("dataset.steps=abc", "dataset.steps must be an integer, got 'abc'"),
        ("dataset.episodes.train=-3", "dataset.episodes.train must be an integer ≥ 0"),
        ("+dataset.episodes.holdout=2", "dataset.episodes.holdout is not a split"),
        ("dataset.episodes_per_shard=0", "dataset.episodes_per_shard must be an"),
        ("dataset.past=0", "dataset.past must be an integer ≥ 1, got 0"),
        ("dataset.future=x", "dataset.future must be an integer, got 'x'"),
        ("seed=-1", ": error: seed must be an integer ≥ 0, got -1"),
        ("workers=0", "workers must be a positive integer, got 0"),
        ("workers=-2", "workers must be a positive integer, got -2"),
        ("dataset.episodes.train=0", "dataset.episodes has no episodes to build"),
        ("dataset.bogus=1", "unknown option dataset.bogus; dataset takes: collect, env,"),
    ],
)
def test_bad_dataset_values_name_the_key_and_write_nothing(tmp_path, override, needle):
    empty = ["dataset.episodes.test=0", "dataset.episodes.val=0"]
    extra = empty if "train=0" in override else []
    out = tmp_path / "ds"
    rc, _, err = run_main("build", *TINY, *extra, override, f"out={out}")
    assert rc == 2 and needle in error_line(err)
    assert not out.exists()  # no build.json, no lock, no directory


def test_dataset_config_checks_itself():
    env = load_scenario("train", max_steps=10**9)
    with pytest.raises(DatasetConfigError, match="steps must be an integer ≥ 10") as err:
        DatasetConfig(env=env, steps=0)
    assert err.value.key == "steps"
    with pytest.raises(DatasetConfigError, match=r"episodes.test must be an integer ≥ 0"):
        DatasetConfig(env=env, episodes={"train": 1, "test": True})
    with pytest.raises(DatasetConfigError, match="env must be an EnvConfig"):
        DatasetConfig(env={"scenario": "train"})


def test_build_takes_the_options_of_coopuq():
    cfg = _compose_build(["workers=3", "scale=smoke", "seed=4", "scenario@dataset.env=test"])
    assert cfg.workers == 3 and cfg.out_dir == "runs/datasets/smoke-seed4"
    assert cfg.dataset.seed == 4 and cfg.dataset.steps == 60
    assert cfg.dataset.env.scenario == "test" and cfg.dataset.env.num_pedestrians == (10, 15)
    assert _compose_build(["out=/tmp/elsewhere"]).out_dir == "/tmp/elsewhere"


def test_an_episode_that_breaks_the_rules_is_never_written(tmp_path, monkeypatch):
    real = build_module.collect_episode

    def nan_scans(*args, **kwargs):
        ep = real(*args, **kwargs)
        ep.scans[3, 1, 7] = np.nan
        return ep

    monkeypatch.setattr(build_module, "collect_episode", nan_scans)
    out = tmp_path / "ds"
    with pytest.raises(BuildError, match=r"internal error: train-00000.h5: episode 00000: scans"):
        build_dataset(_tiny_config(), out, progress=False)
    assert not list(out.glob("*.h5")) and not list(out.glob(".*tmp*"))
    assert not (out / "index.json").exists()
