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
that exists under its final name is whole.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path

import h5py
import numpy as np

from coopuq import __version__
from coopuq.data.schema import SCHEMA_VERSION, BeamLayout, EpisodeData, WorldTrack

CHUNK_STEPS = 16
_COMPRESS = {"compression": "gzip", "compression_opts": 4, "shuffle": True}


class ShardError(ValueError):
    """A shard that cannot be read or does not follow the schema (message names the file)."""


def config_hash(config: dict) -> str:
    """Stable short hash of a JSON-able config."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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
) -> Path:
    """Write episodes to `path` atomically (temporary name, fsync, rename). Returns `path`.

    `attrs` holds the shard's root attributes (split, shard, source, labels, dt, config, seed,
    robot_radius); the schema and package versions are added here.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(tmp, "w", libver=("earliest", "v110"), track_order=True) as f:
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["coopuq_version"] = __version__
            f.attrs["max_range"] = float(layout.max_range)
            for key, value in attrs.items():
                f.attrs[key] = (
                    json.dumps(value, sort_keys=True) if isinstance(value, dict) else value
                )
            _dataset(f, "beam_angles", layout.angles.astype(np.float64))
            eg = f.create_group("episodes", track_order=True)
            for k, ep in enumerate(episodes):
                _write_episode(eg.create_group(f"{k:05d}", track_order=True), ep)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _read_episode(group: h5py.Group) -> EpisodeData:
    world = None
    if "world" in group:
        wg = group["world"]
        verts, offsets = wg["obstacle_vertices"][()], wg["obstacle_offsets"][()]
        world = WorldTrack(
            width=float(wg.attrs["width"]),
            height=float(wg.attrs["height"]),
            obstacles=[verts[a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)],
            human_position=wg["human_position"][()],
            human_radius=wg["human_radius"][()],
            human_legs=wg["human_legs"][()],
        )
    meta = {k: (v.item() if hasattr(v, "item") else v) for k, v in group.attrs.items()}
    events = json.loads(meta.pop("events", "[]"))
    return EpisodeData(
        scans=group["scans"][()],
        poses=group["poses"][()],
        velocities=group["velocities"][()],
        active=group["active"][()],
        timestamps=group["timestamps"][()],
        goals=group["goals"][()] if "goals" in group else None,
        events=events,
        world=world,
        meta=meta,
    )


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

    @property
    def file(self) -> h5py.File:
        if self._file is None:
            try:
                self._file = h5py.File(self.path, "r")
            except OSError as err:
                raise ShardError(f"{self.path}: not a readable HDF5 shard ({err})") from err
        return self._file

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    @property
    def attrs(self) -> dict:
        out = {}
        for k, v in self.file.attrs.items():
            out[k] = v.item() if hasattr(v, "item") else v
        return out

    @property
    def layout(self) -> BeamLayout:
        return BeamLayout(self.file["beam_angles"][()], float(self.file.attrs["max_range"]))

    def episode_keys(self) -> list[str]:
        return list(self.file["episodes"].keys())

    def episode(self, key: str | int) -> EpisodeData:
        key = f"{key:05d}" if isinstance(key, int) else key
        try:
            group = self.file["episodes"][key]
        except KeyError as err:
            raise ShardError(f"{self.path}: no episode {key}") from err
        ep = _read_episode(group)
        ep.robot_radius = float(self.file.attrs.get("robot_radius", 0.2))
        return ep

    def steps_and_robots(self, key: str) -> tuple[int, int]:
        shape = self.file["episodes"][key]["scans"].shape
        return int(shape[0]), int(shape[1])

    def active(self, key: str) -> np.ndarray:
        return self.file["episodes"][key]["active"][()]
