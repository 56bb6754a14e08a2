"""Issue 19 §5, the file cases: a link planted where coopuq writes or deletes never costs a
user's data, and a FIFO, a device or a huge file where coopuq reads is refused in one line,
before a byte is read (no hang, bounded memory)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from coopuq.data.manifest import BuildError, read_manifest
from coopuq.io import DirectoryLock, UnsafeFileError, read_bytes, read_json
from coopuq.pipeline.artifacts import DONE, ArtifactStore
from coopuq.report.callback import scan_jobs
from coopuq.sim.scene import load_scene
from tests.time_limit import time_limit

PRECIOUS = b"a user's thesis\n"


@pytest.fixture
def user_file(tmp_path) -> Path:
    path = tmp_path / "user" / "thesis.txt"
    path.parent.mkdir()
    path.write_bytes(PRECIOUS)
    return path


def test_a_lock_file_that_is_a_symlink_is_refused_and_its_target_kept(tmp_path, user_file):
    out = tmp_path / "out"
    out.mkdir()
    (out / ".coopuq.lock").symlink_to(user_file)
    with pytest.raises(UnsafeFileError, match=r"\.coopuq\.lock: the lock file is a symbolic link"):
        DirectoryLock(out, what="dataset build").acquire()
    assert user_file.read_bytes() == PRECIOUS


def test_a_cache_lock_that_is_a_symlink_is_refused_and_its_target_kept(tmp_path, user_file):
    store = ArtifactStore(tmp_path / "cache")
    store.root.mkdir()
    Path(str(store.path("dataset-x")) + ".lock").symlink_to(user_file)
    with pytest.raises(UnsafeFileError, match="the cache entry's lock is a symbolic link"):
        store.get_or_build("dataset-x", {}, lambda d: (d / "a").write_text("a"))
    assert user_file.read_bytes() == PRECIOUS


def _planted_entry(store: ArtifactStore, user_dir: Path) -> Path:
    """A done entry whose DONE.json names `sub/thesis.txt`, with `sub` a link to `user_dir`."""
    entry = store.path("dataset-x")
    entry.mkdir(parents=True)
    (entry / "sub").symlink_to(user_dir, target_is_directory=True)
    digest = hashlib.sha256(b"something else").hexdigest()  # "changed": the entry is damaged
    record = {"key": "dataset-x", "config": {}, "files": {"sub/thesis.txt": digest}}
    (entry / DONE).write_text(json.dumps(record))
    return entry


@pytest.mark.parametrize("resumable", [True, False])
def test_rebuilding_a_damaged_entry_deletes_nothing_behind_a_link(
    tmp_path, user_file, capsys, resumable
):
    store = ArtifactStore(tmp_path / "cache")
    _planted_entry(store, user_file.parent)
    built = store.get_or_build(
        "dataset-x", {}, lambda d: (d / "a.txt").write_text("a"), resumable=resumable
    )
    assert user_file.read_bytes() == PRECIOUS
    assert "is damaged (sub/thesis.txt is a symbolic link or lies behind one)" in (
        capsys.readouterr().err
    )
    assert (built / "a.txt").is_file()


@pytest.fixture
def fifo(tmp_path) -> Path:
    path = tmp_path / "fifo"
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("follow", [True, False])
def test_a_fifo_or_a_device_is_refused_before_it_is_read(fifo, follow):
    with time_limit(5):
        with pytest.raises(UnsafeFileError, match="fifo: the file is a FIFO, not a regular file"):
            read_bytes(fifo, follow=follow)
        with pytest.raises(UnsafeFileError, match="is a character device"):
            read_bytes(Path("/dev/zero"))


def test_a_file_past_its_size_cap_is_refused(tmp_path):
    big = tmp_path / "metrics.json"
    big.write_bytes(b" " * 2048)
    with pytest.raises(UnsafeFileError, match="holds 2,048 bytes, more than the 1,024"):
        read_json(big, limit=1024)


def test_a_build_json_that_is_a_fifo_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "build.json")
    with time_limit(5), pytest.raises(BuildError, match="build.json: build.json is a FIFO"):
        read_manifest(out)


def test_a_metrics_json_linked_to_dev_zero_or_a_fifo_is_left_out_of_the_report(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "metrics.json").symlink_to("/dev/zero")
    (tmp_path / "b").mkdir()
    os.mkfifo(tmp_path / "b" / "metrics.json")
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "metrics.json").write_text("[" * 100_000 + "]" * 100_000)
    with time_limit(10):
        names, bad = scan_jobs(tmp_path)
    reasons = [reason for _, reason in bad]
    assert names == []
    assert reasons == [
        "metrics.json is a character device, not a regular file",
        "metrics.json is a FIFO, not a regular file",
        "not valid JSON (ValueError)",
    ]


def test_a_scene_file_with_nested_aliases_is_refused_before_it_expands(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for k in range(1, 10):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]")
    bomb = tmp_path / "scene.yaml"
    bomb.write_text("\n".join(lines) + "\n")  # would expand to 10**10 strings
    with time_limit(5), pytest.raises(ValueError) as info:
        load_scene(bomb)
    assert "aliases (*name) are not allowed (line 2" in str(info.value)


def test_a_huge_scene_file_is_refused_without_parsing_it(tmp_path):
    big = tmp_path / "scene.yaml"
    with big.open("w") as f:
        f.write("robots: [" + "0, " * (1 << 20) + "0]\n")  # 3 MB (the attack: 50 MB)
    with time_limit(5), pytest.raises(ValueError, match=r"not a scene file \(larger than"):
        load_scene(big)
