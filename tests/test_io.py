"""The shared file mechanisms: atomic writes, owner-marked temporaries, checksums, locks."""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os

import pytest

from coopuq.io import (
    DirectoryLock,
    LockedError,
    atomic_write,
    file_sha256,
    orphaned_temporaries,
    stale_temporaries,
    temporary_owner,
    temporary_sibling,
    write_json_atomic,
)


def test_atomic_write_replaces_only_on_success(tmp_path):
    target = tmp_path / "a.json"
    target.write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(target) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    write_json_atomic(target, {"b": 1, "a": float("1.5")})
    assert json.loads(target.read_text()) == {"a": 1.5, "b": 1}
    assert target.read_text().index('"a"') < target.read_text().index('"b"')


def test_json_refuses_nan(tmp_path):
    with pytest.raises(ValueError):
        write_json_atomic(tmp_path / "x.json", {"a": float("nan")})
    assert list(tmp_path.iterdir()) == []


def test_temporaries_carry_their_owner(tmp_path):
    tmp = temporary_sibling(tmp_path / "train-00000.h5", owner="build")
    assert tmp.suffix == ".h5" and tmp.name.startswith(".train-00000.h5")
    assert temporary_owner(tmp) == "build"
    tmp.write_bytes(b"x")
    (tmp_path / ".user-hidden.tmp-123").write_text("mine")  # the old pattern: not ours
    (tmp_path / ".notes").write_text("mine")
    other = temporary_sibling(tmp_path / "x.mcap", owner="export")
    other.write_bytes(b"y")
    assert stale_temporaries(tmp_path, "build") == [tmp]
    assert stale_temporaries(tmp_path, "export") == [other]
    with pytest.raises(ValueError):
        temporary_sibling(tmp_path / "x", owner="../evil")


def test_sha256_matches_hashlib(tmp_path):
    data = os.urandom(3 << 20)
    (tmp_path / "f").write_bytes(data)
    assert file_sha256(tmp_path / "f") == hashlib.sha256(data).hexdigest()


def _hold(directory, ready, release):
    with DirectoryLock(directory, what="build"):
        ready.set()
        release.wait(10)


def test_lock_is_exclusive_across_processes_and_names_the_holder(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    ready, release = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_hold, args=(tmp_path, ready, release))
    proc.start()
    try:
        assert ready.wait(30)
        with pytest.raises(LockedError, match=rf"process {proc.pid}\)"):
            DirectoryLock(tmp_path, what="build").acquire()
    finally:
        release.set()
        proc.join(10)
    with DirectoryLock(tmp_path):  # free again once the holder has gone
        pass


def test_lock_is_released_when_the_holder_is_killed(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    ready, release = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_hold, args=(tmp_path, ready, release))
    proc.start()
    assert ready.wait(30)
    proc.kill()
    proc.join(10)
    with DirectoryLock(tmp_path):
        pass


def test_orphaned_temporaries_are_those_of_dead_writers_of_that_file(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    dead = ctx.Process(target=os.getpid)
    dead.start()
    dead.join()
    target = tmp_path / "episode.mcap"
    mine = temporary_sibling(target, owner="export")  # this process: alive
    orphan = tmp_path / f".episode.mcap.coopuq-tmp-export-{dead.pid}-0abc.mcap"
    other_file = tmp_path / f".other.mcap.coopuq-tmp-export-{dead.pid}-0abc.mcap"
    other_owner = tmp_path / f".episode.mcap.coopuq-tmp-import-{dead.pid}-0abc.mcap"
    for p in (mine, orphan, other_file, other_owner):
        p.write_bytes(b"x")
    assert orphaned_temporaries(target, "export") == [orphan]
