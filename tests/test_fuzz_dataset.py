"""Fuzzing `info`, `verify` and `export` with mutated index.json files and damaged shards.

Every run must end in success or a clean refusal through the CLI (exit 1 from verify with its
problems, or exit 2 with one `coopuq-dataset: error:` line), never a traceback or a hang; a
changed shard is never reported sound unless its checksum was recomputed to match."""

from __future__ import annotations

import contextlib
import copy
import json
import shutil
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from coopuq.io import file_sha256
from tests.dataset_fixtures import error_line, run_main, shared_tiny

VERBS = ("info", "verify", "export")
HANG_S = 60
FUZZ = settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return shared_tiny(tmp_path_factory)


class Hang(BaseException):
    """Raised by the alarm: not an exception the CLI could swallow."""


@contextlib.contextmanager
def _no_hang(seconds: int = HANG_S) -> Iterator[None]:
    def on_alarm(signum, frame):
        raise Hang(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _run_clean(verb: str, ds: Path) -> int:
    """Run `verb` on `ds` and check it ended cleanly; returns the exit status."""
    mcap = ds.parent / "episode.mcap"
    args = ["--episode", "0", "--out", mcap] if verb == "export" else []
    with _no_hang():
        rc, _, err = run_main(verb, ds, *args)
    assert "Traceback" not in err, err
    if rc == 2:
        error_line(err)
    elif rc == 1:
        assert verb == "verify" and "error:" not in err, err
        assert all(line.strip() for line in err.strip().splitlines()), err
    else:
        assert rc == 0, (rc, err)
    if verb == "export":
        assert mcap.exists() == (rc == 0)
    event(f"{verb} exit {rc}")
    return rc


@contextlib.contextmanager
def _copy_of(tiny: Path) -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as tmp:
        yield Path(shutil.copytree(tiny, Path(tmp) / "ds"))


JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-3, 2**40)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=6,
)
# Optional keys first: the choices hypothesis favours then include harmless edits as well.
TOP_KEYS = ["seed", "coopuq_version", "labels", "config", "splits", "shards", "schema_version"]
ENTRY_KEYS = ["samples", "steps", "bytes", "episodes", "split", "file", "sha256"]
NAMES = st.sampled_from(
    ["test-00000.h5", "train-00001.h5", "../tiny/test-00000.h5", "/etc/hostname", "", "a/b.h5"]
)
PLAUSIBLE = st.integers(0, 400) | NAMES | st.sampled_from(["world", "scans", "train", "test"])
VALUE = PLAUSIBLE | JSON
MUTATION = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(TOP_KEYS), VALUE),
    st.tuples(st.just("set_entry"), st.integers(0, 2), st.sampled_from(ENTRY_KEYS), VALUE),
    st.tuples(st.just("drop"), st.sampled_from(TOP_KEYS)),
    st.tuples(st.just("drop_entry"), st.integers(0, 2), st.sampled_from(ENTRY_KEYS)),
    st.tuples(st.just("set_split"), st.sampled_from(["train", "test", "holdout"]), VALUE),
    st.tuples(st.just("whole"), JSON),
)


def _mutate(index, mutation):
    kind, *args = mutation
    if kind == "whole":
        return args[0]
    if not isinstance(index, dict):
        return index
    if kind == "drop":
        index.pop(args[0], None)
    elif kind == "set":
        index[args[0]] = args[1]
    elif kind == "set_split" and isinstance(index.get("splits"), dict):
        index["splits"][args[0]] = args[1]
    elif kind in ("drop_entry", "set_entry") and isinstance(index.get("shards"), list):
        entries = [e for e in index["shards"] if isinstance(e, dict)]
        if entries:
            entry = entries[args[0] % len(entries)]
            if kind == "drop_entry":
                entry.pop(args[1], None)
            else:
                entry[args[1]] = args[2]
    return index


@FUZZ
@given(mutations=st.lists(MUTATION, min_size=1, max_size=3))
def test_a_mutated_index_is_read_or_refused_cleanly(tiny, mutations):
    original = json.loads((tiny / "index.json").read_text())
    index = copy.deepcopy(original)
    for mutation in mutations:
        index = _mutate(index, mutation)
    with _copy_of(tiny) as ds:
        (ds / "index.json").write_text(json.dumps(index))
        for verb in VERBS:
            _run_clean(verb, ds)


@FUZZ
@given(garbage=st.binary(max_size=64))
def test_an_index_that_is_not_json_is_refused_cleanly(tiny, garbage):
    with _copy_of(tiny) as ds:
        (ds / "index.json").write_bytes(garbage)
        for verb in VERBS:
            assert _run_clean(verb, ds) in (1, 2)


@settings(FUZZ, max_examples=20)
@given(
    shard=st.sampled_from(["train-00000.h5", "train-00001.h5", "test-00000.h5"]),
    flips=st.lists(
        st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 7)), min_size=1, max_size=4
    ),
    truncate=st.none() | st.floats(0, 1, exclude_max=True),
    reblessed=st.booleans(),
)
def test_a_damaged_shard_is_read_or_refused_cleanly(tiny, shard, flips, truncate, reblessed):
    """`reblessed`: the index's checksum recomputed for the damaged bytes, so the HDF5 reader
    itself meets the damage."""
    with _copy_of(tiny) as ds:
        data = bytearray((ds / shard).read_bytes())
        for where, bit in flips:
            data[int(where * len(data))] ^= 1 << bit
        if truncate is not None:
            data = data[: int(truncate * len(data))]
        (ds / shard).write_bytes(bytes(data))
        changed = file_sha256(ds / shard) != file_sha256(tiny / shard)
        if reblessed:
            index = json.loads((ds / "index.json").read_text())
            for entry in index["shards"]:
                entry["sha256"] = file_sha256(ds / entry["file"])
            (ds / "index.json").write_text(json.dumps(index))
        for verb in VERBS:
            rc = _run_clean(verb, ds)
            if verb == "verify" and changed and not reblessed:
                assert rc == 1  # a changed shard is never reported sound
