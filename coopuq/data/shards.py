"""HDF5 shards: writing episodes atomically and reading them back.

One shard is one HDF5 file of whole episodes:

```
/                      attrs: schema_version, coopuq_version, split, shard, source, labels,
                              dt, max_range, robot_radius, config (JSON), config_hash, seed
/beam_angles           (B,) float64 robot-frame beam angles
/episodes/<k:05d>/     attrs: episode (index within the split), seed, layout, events (JSON)
    scans              (T, N, B) float32  chunked (CHUNK_STEPS, N, B), shuffle + gzip
    poses              (T, N, 3) float64
    velocities         (T, N, 2) float32
    active             (T, N)    bool
    timestamps         (T,)      float64
    goals              (N, 2)    float64          (simulated data)
    world/             attrs: width, height       (simulated data)
        obstacle_vertices (V, 2) float64, obstacle_offsets (K+1,) int64
        human_position (T, M, 2) float32, human_radius (M,) float32, human_legs (T, M, 2, 3) float32
```
Chunks hold consecutive steps of all robots, so reading a window in time order touches one or
two chunks. Files are written under a temporary name and renamed when complete, so a shard
that exists under its final name is whole. A reader turns whatever a damaged file raises inside
HDF5 into a `ShardError` naming the file.

A shard must hold its own data: the reader refuses, before reading an array, a shard that is
not a regular file, any soft or external link, any dataset stored in external files or mapped
from others (a virtual dataset), an array declared larger than `MAX_ARRAY_BYTES`, and arrays of
another kind than the schema's (integer poses, a float `active` mask) or obstacle offsets that
point past the vertices.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

import h5py
import numpy as np

from coopuq import __version__
from coopuq.data.schema import SCHEMA_VERSION, BeamLayout, EpisodeData, WorldTrack
from coopuq.io import file_sha256, open_regular, write_bytes_atomic

__all__ = ["ShardError", "ShardReader", "config_hash", "file_sha256", "write_shard"]

CHUNK_STEPS = 16
MAX_ARRAY_BYTES = 2 << 30  # one episode's array; the paper's scans are 3.5 MB per episode
# numpy dtype kinds of each episode array: f float, b bool (what the writer stores, or wider)
_KINDS = {
    "scans": "f",
    "poses": "f",
    "velocities": "f",
    "active": "b",
    "timestamps": "f",
    "goals": "f",
    "obstacle_vertices": "f",
    "obstacle_offsets": "iu",
    "human_position": "f",
    "human_radius": "f",
    "human_legs": "f",
    "beam_angles": "f",
}
_COMPRESS = {"compression": "gzip", "compression_opts": 4, "shuffle": True}


class ShardError(ValueError):
    """A shard that cannot be read or does not follow the schema (message names the file)."""


class _SchemaError(ValueError):
    """An array that breaks the schema (the reader adds the file's name)."""


def config_hash(config: dict) -> str:
    """Stable short hash of a JSON-able config."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


def _dataset(group: h5py.Group, name: str, data: np.ndarray, chunk_steps: bool = False):
    data = np.ascontiguousarray(data)
    kw: dict = {}
    if chunk_steps and data.ndim >= 1 and data.shape[0] > 0:
        kw = {**_COMPRESS, "chunks": (min(CHUNK_STEPS, data.shape[0]), *data.shape[1:])}
    return group.create_dataset(name, data=data, track_times=False, **kw)


def _write_episode(group: h5py.Group, ep: EpisodeData) -> None:
    group.attrs["events"] = json.dumps(ep.events)
    for key in ("episode", "seed", "layout", "scenario", "source"):
        if key in ep.meta:
            group.attrs[key] = ep.meta[key]
    _dataset(group, "scans", ep.scans.astype(np.float32), chunk_steps=True)
    _dataset(group, "poses", ep.poses.astype(np.float64), chunk_steps=True)
    _dataset(group, "velocities", ep.velocities.astype(np.float32), chunk_steps=True)
    _dataset(group, "active", ep.active.astype(bool), chunk_steps=True)
    _dataset(group, "timestamps", ep.timestamps.astype(np.float64))
    if ep.goals is not None:
        _dataset(group, "goals", ep.goals.astype(np.float64))
    if ep.world is not None:
        w = ep.world
        wg = group.create_group("world", track_order=True)
        wg.attrs["width"], wg.attrs["height"] = float(w.width), float(w.height)
        verts = np.concatenate(w.obstacles) if w.obstacles else np.zeros((0, 2))
        offsets = np.cumsum([0] + [len(o) for o in w.obstacles]).astype(np.int64)
        _dataset(wg, "obstacle_vertices", verts.astype(np.float64))
        _dataset(wg, "obstacle_offsets", offsets)
        _dataset(wg, "human_position", w.human_position.astype(np.float32), chunk_steps=True)
        _dataset(wg, "human_radius", w.human_radius.astype(np.float32))
        _dataset(wg, "human_legs", w.human_legs.astype(np.float32), chunk_steps=True)


def write_shard(
    path: Path,
    episodes: Iterable[EpisodeData],
    layout: BeamLayout,
    attrs: dict,
    owner: str = "shard",
) -> Path:
    """Write episodes to `path` atomically (temporary name, fsync, rename). Returns `path`.

    `attrs` holds the shard's root attributes (split, shard, source, labels, dt, config, seed,
    robot_radius); the schema and package versions are added here. The temporary file carries
    `owner`'s marker, so only that tool cleans it up after a crash.
    """
    path = Path(path)
    # HDF5 builds the file in memory and Python writes its bytes: HDF5 2.0 crashes the process
    # (SIGSEGV) closing a file after a failed write, so a full disk must never reach it. The
    # bytes are those of the same file written in place (the episodes are in memory already).
    image = io.BytesIO()
    with h5py.File(image, "w", libver=("earliest", "v110"), track_order=True) as f:
        f.attrs["schema_version"] = SCHEMA_VERSION
        f.attrs["coopuq_version"] = __version__
        f.attrs["max_range"] = float(layout.max_range)
        for key, value in attrs.items():
            f.attrs[key] = json.dumps(value, sort_keys=True) if isinstance(value, dict) else value
        _dataset(f, "beam_angles", layout.angles.astype(np.float64))
        eg = f.create_group("episodes", track_order=True)
        for k, ep in enumerate(episodes):
            _write_episode(eg.create_group(f"{k:05d}", track_order=True), ep)
    return write_bytes_atomic(path, image.getbuffer(), owner)


def _foreign_data(f: h5py.File) -> str | None:
    """Why the open shard `f` does not hold its own data (a link or a dataset whose bytes live
    elsewhere, an array too large to read), or None."""
    problems: list[str] = []

    def visit(name: str, link) -> None:
        if problems:
            return
        if isinstance(link, h5py.SoftLink):
            problems.append(f"/{name} is a soft link to {link.path}")
        elif isinstance(link, h5py.ExternalLink):
            problems.append(f"/{name} is an external link to {link.filename}")
            return
        obj = f.get(name)
        if isinstance(obj, h5py.Dataset):
            if obj.is_virtual:
                problems.append(f"/{name} is a virtual dataset (its data lives in other files)")
            elif obj.external:
                problems.append(f"/{name} is stored in external files")
            elif obj.size * obj.dtype.itemsize > MAX_ARRAY_BYTES:
                problems.append(
                    f"/{name} declares shape {obj.shape} ({obj.size * obj.dtype.itemsize:,} "
                    f"bytes), more than the {MAX_ARRAY_BYTES:,} one array may hold"
                )

    f.visititems_links(visit)
    return problems[0] if problems else None


def _array(group: h5py.Group, name: str) -> np.ndarray:
    """`group[name]` read whole, refused unless its dtype is of the schema's kind."""
    ds = group[name]
    if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in _KINDS[name]:
        kind = ds.dtype if isinstance(ds, h5py.Dataset) else type(ds).__name__
        raise _SchemaError(f"{ds.name} has dtype {kind}; the schema stores {_KIND_NAMES[name]}")
    return ds[()]


_KIND_NAMES = {
    name: {"f": "floats", "b": "booleans", "iu": "integers"}[k] for name, k in _KINDS.items()
}


def _obstacles(verts: np.ndarray, offsets: np.ndarray, where: str) -> list[np.ndarray]:
    if (
        offsets.ndim != 1
        or offsets.size == 0
        or offsets[0] != 0
        or offsets[-1] != len(verts)
        or np.any(np.diff(offsets) < 0)
    ):
        raise _SchemaError(
            f"{where}/obstacle_offsets must rise from 0 to the {len(verts)} obstacle vertices, "
            f"got {offsets.tolist()[:8]}"
        )
    return [verts[a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)]


def _read_episode(group: h5py.Group) -> EpisodeData:
    world = None
    if "world" in group:
        wg = group["world"]
        verts, offsets = _array(wg, "obstacle_vertices"), _array(wg, "obstacle_offsets")
        world = WorldTrack(
            width=float(wg.attrs["width"]),
            height=float(wg.attrs["height"]),
            obstacles=_obstacles(verts, offsets, wg.name),
            human_position=_array(wg, "human_position"),
            human_radius=_array(wg, "human_radius"),
            human_legs=_array(wg, "human_legs"),
        )
    meta = {k: (v.item() if hasattr(v, "item") else v) for k, v in group.attrs.items()}
    events = json.loads(meta.pop("events", "[]"))
    return EpisodeData(
        scans=_array(group, "scans"),
        poses=_array(group, "poses"),
        velocities=_array(group, "velocities"),
        active=_array(group, "active"),
        timestamps=_array(group, "timestamps"),
        goals=_array(group, "goals") if "goals" in group else None,
        events=events,
        world=world,
        meta=meta,
    )


# What h5py and the decoding below raise on a damaged file; none of it means a bug here.
_READ_ERRORS = (OSError, KeyError, ValueError, TypeError, IndexError, RuntimeError, AttributeError)


class ShardReader:
    """Lazy reader of one shard. Open it in the process that uses it: h5py handles do not
    survive fork or pickling, so this object pickles as its path only."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._file: h5py.File | None = None

    def __getstate__(self):
        return {"path": self.path}

    def __setstate__(self, state):
        self.path, self._file = state["path"], None

    @contextlib.contextmanager
    def _reading(self, what: str) -> Iterator[None]:
        try:
            yield
        except ShardError:
            raise
        except _SchemaError as err:
            raise ShardError(f"{self.path}: {err}") from None
        except _READ_ERRORS as err:
            problem = f"{type(err).__name__}: {err}"
            raise ShardError(f"{self.path}: cannot read {what} ({problem})") from err

    @property
    def file(self) -> h5py.File:
        if self._file is None:
            try:
                os.close(open_regular(self.path, what="the shard"))  # a FIFO would block
                handle = h5py.File(self.path, "r")
            except _READ_ERRORS as err:
                raise ShardError(f"{self.path}: not a readable HDF5 shard ({err})") from err
            try:
                foreign = _foreign_data(handle)
            except _READ_ERRORS as err:
                foreign = f"its structure cannot be read ({type(err).__name__}: {err})"
            if foreign:
                handle.close()
                raise ShardError(f"{self.path}: a shard must hold its own data: {foreign}")
            self._file = handle
        return self._file

    def close(self) -> None:
        if self._file is not None:
            with contextlib.suppress(*_READ_ERRORS):
                self._file.close()
            self._file = None

    @property
    def attrs(self) -> dict:
        with self._reading("its attributes"):
            return {k: (v.item() if hasattr(v, "item") else v) for k, v in self.file.attrs.items()}

    @property
    def layout(self) -> BeamLayout:
        with self._reading("its beam layout"):
            angles = np.asarray(_array(self.file, "beam_angles"), dtype=np.float64)
            max_range = float(self.file.attrs["max_range"])
            if not (np.isfinite(max_range) and max_range > 0) or not np.all(np.isfinite(angles)):
                raise ShardError(
                    f"{self.path}: max_range must be a finite number > 0 and beam_angles "
                    f"finite, got max_range {max_range!r}"
                )
            return BeamLayout(angles, max_range)

    def episode_keys(self) -> list[str]:
        with self._reading("its episode list"):
            return list(self.file["episodes"].keys())

    def episode(self, key: str | int) -> EpisodeData:
        key = f"{key:05d}" if isinstance(key, int) else key
        with self._reading(f"episode {key}"):
            if key not in self.file["episodes"]:
                raise ShardError(f"{self.path}: no episode {key}")
            ep = _read_episode(self.file["episodes"][key])
            ep.robot_radius = float(self.file.attrs.get("robot_radius", 0.2))
            return ep

    def episode_number(self, key: str) -> int:
        """The episode's index within its split (-1 when not recorded)."""
        with self._reading(f"episode {key}"):
            return int(self.file["episodes"][key].attrs.get("episode", -1))

    def steps_and_robots(self, key: str) -> tuple[int, int]:
        with self._reading(f"episode {key}"):
            shape = self.file["episodes"][key]["scans"].shape
            return int(shape[0]), int(shape[1])

    def active(self, key: str) -> np.ndarray:
        with self._reading(f"episode {key}"):
            return self.file["episodes"][key]["active"][()]
