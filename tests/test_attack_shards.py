"""Issue 19 §5, the dataset cases: a shard that reads outside itself, declares absurd sizes or
holds values of the wrong kind is refused by `verify` and by every reader, with the checksums
re-made to match (as an attacker who can write the files would); a resumed build never
blesses what `verify` rejects."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from coopuq.data.inspect import check_episode, verify
from coopuq.data.shards import ShardError, ShardReader
from coopuq.io import file_sha256
from tests.dataset_fixtures import TINY, build_tiny, copy_dataset, run_main, shared_tiny

SHARD = "train-00000.h5"
EPISODE = "episodes/00000"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return shared_tiny(tmp_path_factory)


def _rebless(root: Path) -> None:
    """index.json (and build.json) checksums re-made to match the shards as they are now."""
    for name in ("index.json", "build.json"):
        data = json.loads((root / name).read_text())
        if name == "index.json":
            for entry in data["shards"]:
                entry["sha256"] = file_sha256(root / entry["file"])
        else:
            data["shards"] = {k: file_sha256(root / k) for k in data["shards"]}
        (root / name).write_text(json.dumps(data))


def _replace(group: h5py.Group, name: str, make) -> None:
    data = group[name][()]
    del group[name]
    make(group, name, data)


def _external_storage(root: Path, f: h5py.File) -> None:
    def make(g, name, data):
        raw = root.parent / "outside.bin"
        raw.write_bytes(data.astype(np.float32).tobytes())
        g.create_dataset(name, data.shape, np.float32, external=[(str(raw), 0, raw.stat().st_size)])

    _replace(f[EPISODE], "scans", make)


def _virtual(root: Path, f: h5py.File) -> None:
    def make(g, name, data):
        other = root.parent / "other.h5"
        with h5py.File(other, "w") as o:
            o["poses"] = data
        layout = h5py.VirtualLayout(data.shape, data.dtype)
        layout[...] = h5py.VirtualSource(str(other), "poses", data.shape)
        g.create_virtual_dataset(name, layout)

    _replace(f[EPISODE], "poses", make)


def _soft_link(root: Path, f: h5py.File) -> None:
    del f[EPISODE]["poses"]
    f[EPISODE]["poses"] = h5py.SoftLink("/episodes/00001/poses")


def _external_link(root: Path, f: h5py.File) -> None:
    del f[EPISODE]["poses"]
    f[EPISODE]["poses"] = h5py.ExternalLink(str(root.parent / "other.h5"), "/poses")


def _huge_scans(root: Path, f: h5py.File) -> None:
    del f[EPISODE]["scans"]  # declared, never written: the file stays small
    f[EPISODE].create_dataset("scans", (2_000_000, 3, 720), np.float32, chunks=(16, 3, 720))


def _retyped(name: str, dtype):
    def mutate(root: Path, f: h5py.File) -> None:
        _replace(f[EPISODE], name, lambda g, n, data: g.create_dataset(n, data=data.astype(dtype)))

    return mutate


def _value(path: str, index, value):
    def mutate(root: Path, f: h5py.File) -> None:
        f[path][index] = value

    return mutate


def _attr(path: str, name: str, value):
    def mutate(root: Path, f: h5py.File) -> None:
        f[path].attrs[name] = value

    return mutate


def _offsets_past_the_data(root: Path, f: h5py.File) -> None:
    world = f[EPISODE]["world"]
    offsets = world["obstacle_offsets"][()]
    offsets[-1] += 50
    del world["obstacle_offsets"]
    world["obstacle_offsets"] = offsets


CASES = {
    "external_storage": (_external_storage, "/episodes/00000/scans is stored in external files"),
    "virtual_dataset": (_virtual, "/episodes/00000/poses is a virtual dataset"),
    "soft_link": (_soft_link, "/episodes/00000/poses is a soft link to /episodes/00001/poses"),
    "external_link": (_external_link, "/episodes/00000/poses is an external link"),
    "huge_scans": (_huge_scans, "declares shape (2000000, 3, 720)"),
    "int8_poses": (_retyped("poses", np.int8), "poses has dtype int8; the schema stores floats"),
    "float_active": (_retyped("active", np.float32), "active has dtype float32; the schema"),
    "inf_velocities": (_value(f"{EPISODE}/velocities", (0, 0, 0), np.inf), "velocities contain"),
    "nan_max_range": (_attr("/", "max_range", np.nan), "max_range must be a finite number > 0"),
    "nan_width": (_attr(f"{EPISODE}/world", "width", np.nan), "world width must be a finite"),
    "offsets_past_data": (_offsets_past_the_data, "obstacle_offsets must rise from 0 to the"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_verify_and_the_reader_refuse_a_shard_that_breaks_the_schema(tiny, tmp_path, case):
    mutate, needle = CASES[case]
    root = copy_dataset(tiny, tmp_path / "data")
    with h5py.File(root / SHARD, "r+") as f:
        mutate(root, f)
    _rebless(root)
    problems = verify(root)
    assert problems and all("\n" not in p for p in problems), problems
    assert any(needle in p for p in problems), problems
    assert problems[0].startswith(SHARD)
    rc, _, err = run_main("verify", root)
    assert rc == 1 and "Traceback" not in err
    reader = ShardReader(root / SHARD)
    try:
        with pytest.raises((ShardError, ValueError)):
            ep = reader.episode("00000")  # a reader refuses too (or verify's rules do)
            if problems := check_episode(SHARD, "00000", ep, 720, reader.layout.max_range):
                raise ValueError(problems[0])
    finally:
        reader.close()


def test_a_resumed_build_rebuilds_a_reblessed_broken_shard(tmp_path):
    """A NaN pose with build.json and index.json re-made to match: the rerun runs verify's
    checks on what it keeps, rebuilds that shard, and the dataset verifies clean."""
    out = build_tiny(tmp_path / "data")
    before = file_sha256(out / SHARD)
    with h5py.File(out / SHARD, "r+") as f:
        f[f"{EPISODE}/poses"][3, 0, 0] = np.nan
    _rebless(out)
    assert verify(out)
    rc, _, err = run_main("build", *TINY, f"out={out}")
    assert rc == 0, err
    assert f"coopuq-dataset: warning: {out / SHARD}: fails verify" in err
    assert "poses contain NaN or inf); rebuilding it" in err
    assert verify(out) == []
    assert file_sha256(out / SHARD) == before  # the same config and seed: the same bytes
