"""`info`, `verify`, `export` and the training loader on damaged or hostile datasets."""

from __future__ import annotations

import errno
import json
import os
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader

from coopuq.data.index import DatasetIndexError, load_index
from coopuq.data.inspect import check_checksums, verify
from coopuq.data.windows import WindowDataset
from coopuq.io import temporary_sibling
from tests.dataset_fixtures import copy_dataset, error_line, listing, run_main, shared_tiny


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return shared_tiny(tmp_path_factory)


def _with_index(tiny: Path, dst: Path, edit) -> Path:
    ds = copy_dataset(tiny, dst)
    index = json.loads((ds / "index.json").read_text())
    index = edit(index)
    (ds / "index.json").write_text(json.dumps(index))
    return ds


def _drop(key):
    return lambda index: {k: v for k, v in index.items() if k != key}


def _shard0(**changes):
    def edit(index):
        index["shards"][0].update(changes)
        return index

    return edit


def _no_sha(index):
    del index["shards"][1]["sha256"]
    return index


BAD_INDEXES = [
    (_drop("shards"), "index.json: no 'shards'"),
    (_drop("splits"), "index.json: no 'splits'"),
    (_drop("schema_version"), "index.json: no 'schema_version'"),
    (_no_sha, "shards[1] (train-00001.h5): sha256 must be 64 lower-case hex digits, got None"),
    (lambda index: index["shards"], "index.json: expected a JSON object, got list"),
    (_shard0(file=None), "shards[0].file must be a plain *.h5 name inside the dataset, got None"),
    (lambda index: {**index, "shards": []}, "index.json: lists no shards"),
    (_shard0(file="../outside.h5"), "got '../outside.h5'"),
    (_shard0(file="/etc/outside.h5"), "got '/etc/outside.h5'"),
    (lambda index: {**index, "schema_version": 7}, "schema version 7; this coopuq reads version 1"),
    (_shard0(samples="many"), "shards[0] (train-00000.h5): samples must be a non-negative"),
    (_shard0(split="holdout"), "split 'holdout' is not one of ['test', 'train', 'val']"),
]


@pytest.mark.parametrize("edit, needle", BAD_INDEXES)
@pytest.mark.parametrize("verb", ["info", "verify", "export"])
def test_a_damaged_index_is_one_line(tiny, tmp_path, edit, needle, verb):
    (tmp_path / "outside.h5").write_bytes((tiny / "train-00000.h5").read_bytes())
    ds = _with_index(tiny, tmp_path / "ds", edit)
    args = {"export": ["--episode", "0", "--out", tmp_path / "ep.mcap"]}.get(verb, [])
    rc, out, err = run_main(verb, ds, *args)
    expected = 1 if verb == "verify" else 2  # verify reports it as the problem found
    assert rc == expected and out == ""
    line = error_line(err) if verb != "verify" else err.strip()
    assert needle in line and "\n" not in line and "Traceback" not in err
    assert not (tmp_path / "ep.mcap").exists()


def test_the_training_loader_reads_the_index_the_same_way(tiny, tmp_path):
    ds = _with_index(tiny, tmp_path / "ds", _shard0(file="../outside.h5"))
    with pytest.raises(DatasetIndexError, match="must be a plain"):
        WindowDataset(ds, "train")
    with pytest.raises(DatasetIndexError, match="no 'shards'"):
        WindowDataset(_with_index(tiny, tmp_path / "ds2", _drop("shards")), "train")
    assert len(WindowDataset(tiny, "train")) == load_index(tiny)["splits"]["train"]["samples"]


def test_a_bit_flipped_shard_is_refused_by_export_and_info(tiny, tmp_path):
    ds = copy_dataset(tiny, tmp_path / "ds")
    for name in ("test-00000.h5", "train-00000.h5"):
        data = bytearray((ds / name).read_bytes())
        data[len(data) // 2] ^= 0x10
        (ds / name).write_bytes(bytes(data))
    rc, _, err = run_main("export", ds, "--episode", "0", "--out", tmp_path / "ep.mcap")
    assert rc == 2 and "test-00000.h5: checksum mismatch" in error_line(err)
    rc, _, err = run_main("info", ds)
    assert rc == 2 and "train-00000.h5: checksum mismatch" in error_line(err)
    assert not (tmp_path / "ep.mcap").exists()
    assert check_checksums(ds) == [p for p in verify(ds) if "checksum" in p]
    assert len(check_checksums(ds)) == 2 and check_checksums(tiny) == []


def test_export_to_a_directory_is_refused_and_a_file_is_replaced_whole(tiny, tmp_path):
    target = tmp_path / "ep.mcap"
    target.mkdir()
    rc, _, err = run_main("export", tiny, "--episode", "0", "--out", target)
    assert rc == 2 and "ep.mcap: is a directory" in error_line(err)
    assert target.is_dir() and not list(target.iterdir())
    target.rmdir()
    target.write_bytes(b"an older export")
    rc, out, err = run_main("export", tiny, "--episode", "0", "--out", target)
    assert rc == 0, err
    with open(target, "rb") as f:
        assert "/robot_0/scan" in {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert [p.name for p in tmp_path.iterdir()] == ["ep.mcap"]


def test_export_removes_what_a_killed_export_left_and_nothing_else(tiny, tmp_path):
    target = tmp_path / "ep.mcap"
    finished = subprocess.Popen(["true"])  # a process id that no longer runs
    finished.wait()
    dead = temporary_sibling(target, owner="export")
    dead = dead.with_name(dead.name.replace(f"-{os.getpid()}-", f"-{finished.pid}-"))
    alive = temporary_sibling(target, owner="export")  # another export, still running
    alive = alive.with_name(alive.name.replace(f"-{os.getpid()}-", f"-{os.getppid()}-"))
    other = temporary_sibling(tmp_path / "other.mcap", owner="export")
    users = [tmp_path / ".ep.mcap.tmp-1", tmp_path / ".notes"]
    for p in (dead, alive, other, *users):
        p.write_bytes(b"x")
    rc, _, err = run_main("export", tiny, "--episode", "0", "--out", target)
    assert rc == 0, err
    assert not dead.exists()
    assert set(listing(tmp_path)) == {p.name for p in (target, alive, other, *users)}


def test_export_names_an_unknown_episode_and_an_empty_split(tiny, tmp_path):
    rc, _, err = run_main("export", tiny, "--episode", "9", "--out", tmp_path / "e.mcap")
    assert rc == 2 and "split 'test' has episodes 0..0, not 9" in error_line(err)
    rc, _, err = run_main("export", tiny, "--episode", "0", "--split", "x", "--out", "e.mcap")
    assert rc == 2 and "no split 'x'" in error_line(err)


def test_export_onto_a_read_only_filesystem_is_one_line_naming_the_path(
    tiny, tmp_path, monkeypatch
):
    def read_only(self, *args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))

    monkeypatch.setattr(Path, "mkdir", read_only)
    target = tmp_path / "mnt" / "ep.mcap"
    rc, _, err = run_main("export", tiny, "--episode", "0", "--out", target)
    assert rc == 2
    assert error_line(err) == f"coopuq-dataset: error: {target.parent}: Read-only file system"
    assert not target.parent.exists()
