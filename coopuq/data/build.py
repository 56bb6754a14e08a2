"""`coopuq-dataset build`: simulate episodes into HDF5 shards, in parallel, resumably.

Every episode's seed derives from (dataset seed, split, episode index) alone and every shard
holds a fixed range of episodes, so the contents do not depend on the number of workers or on
interruptions. One build at a time holds the output directory's lock. A rerun of an
interrupted build (even one killed with SIGKILL) keeps the shards whose bytes match the
checksum recorded in `build.json` when they were built, removes its own stale temporary files
and builds the rest (see `coopuq.data.manifest`). Each episode passes `verify`'s rules before
its shard is written, and `index.json` is written last, so its presence means the dataset is
complete.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coopuq import __version__, limits
from coopuq.checks import describe
from coopuq.data.collect import CollectConfig, collect_episode
from coopuq.data.index import INDEX, shard_entry, window_samples
from coopuq.data.inspect import check_episode, check_shard
from coopuq.data.manifest import (
    MANIFEST,
    OWNER,
    BuildError,
    BuildRecord,
    check_output,
    output_directory,
)
from coopuq.data.schema import LABELS_WORLD, SCHEMA_VERSION, BeamLayout
from coopuq.data.shards import config_hash, write_shard
from coopuq.data.workers import run_in_workers
from coopuq.io import DirectoryLock, file_sha256, stale_temporaries
from coopuq.io import write_json_atomic as _write_json_atomic
from coopuq.sim.lidar import beam_angles
from coopuq.sim.scenarios import EnvConfig

__all__ = [
    "INDEX",
    "MANIFEST",
    "SPLITS",
    "BuildError",
    "DatasetConfig",
    "DatasetConfigError",
    "build_dataset",
    "episode_seed",
    "plan",
    "shard_entry",
    "window_samples",
]

# The number is part of every episode seed: adding `val` left train and test episodes as they were.
SPLITS = {"train": 0, "test": 1, "val": 2}


class DatasetConfigError(BuildError):
    """A DatasetConfig field with a bad value; `key` is the field (`episodes.train`, `seed`)."""

    def __init__(self, key: str, problem: str):
        super().__init__(f"{key} {problem}")
        self.key, self.problem = key, problem


def _check_integer(key: str, value, minimum: int, why: str = "", maximum: int | None = None):
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise DatasetConfigError(key, f"must be an integer ≥ {minimum}{why}, got {describe(value)}")
    if maximum is not None and value > maximum:
        raise DatasetConfigError(
            key, f"must be at most {maximum:,} (coopuq.limits), got {describe(value)}"
        )


@dataclass(frozen=True)
class DatasetConfig:
    env: EnvConfig
    collect: CollectConfig = field(default_factory=CollectConfig)
    episodes: dict = field(default_factory=lambda: {"train": 4, "val": 1, "test": 1})
    steps: int = 400
    episodes_per_shard: int = 4
    past: int = 5  # τ, for the sample counts in the index
    future: int = 5  # h
    seed: int = 0

    def __post_init__(self):
        if not isinstance(self.env, EnvConfig):
            raise DatasetConfigError("env", f"must be an EnvConfig, got {type(self.env).__name__}")
        if not isinstance(self.collect, CollectConfig):
            raise DatasetConfigError(
                "collect", f"must be a CollectConfig, got {type(self.collect).__name__}"
            )
        if not isinstance(self.episodes, dict):
            raise DatasetConfigError(
                "episodes", f"must map splits to episode counts, got {self.episodes!r}"
            )
        for split, n in self.episodes.items():
            if split not in SPLITS:
                raise DatasetConfigError(
                    f"episodes.{split}", f"is not a split; splits are {sorted(SPLITS)}"
                )
            _check_integer(f"episodes.{split}", n, 0, maximum=limits.EPISODES)
        if sum(self.episodes.values()) == 0:
            raise DatasetConfigError("episodes", f"has no episodes to build: {self.episodes}")
        _check_integer("past", self.past, 1, maximum=limits.FRAMES)
        _check_integer("future", self.future, 1, maximum=limits.FRAMES)
        window = f" (one window: {self.past} past + {self.future} future)"
        _check_integer("steps", self.steps, self.past + self.future, window, limits.EPISODE_STEPS)
        _check_integer("episodes_per_shard", self.episodes_per_shard, 1, maximum=1000)
        _check_integer("seed", self.seed, 0, maximum=limits.SEED)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))


@dataclass(frozen=True)
class ShardTask:
    split: str
    shard: int
    episodes: tuple[int, ...]

    @property
    def name(self) -> str:
        return f"{self.split}-{self.shard:05d}.h5"


def episode_seed(seed: int, split: str, episode: int) -> int:
    """The seed of one episode: a function of (dataset seed, split, index) only."""
    return int(np.random.SeedSequence([seed, SPLITS[split], episode]).generate_state(1)[0])


def plan(cfg: DatasetConfig) -> list[ShardTask]:
    tasks = []
    per = cfg.episodes_per_shard
    for split, n in cfg.episodes.items():
        for shard, start in enumerate(range(0, n, per)):
            tasks.append(ShardTask(split, shard, tuple(range(start, min(start + per, n)))))
    return tasks


def build_shard(task: ShardTask, cfg: DatasetConfig, out: Path) -> str:
    """Simulate and write one shard; returns the SHA-256 of its bytes."""
    layout = BeamLayout(beam_angles(cfg.env.num_beams), cfg.env.max_range)
    episodes = []
    for k, e in enumerate(task.episodes):
        ep = collect_episode(cfg.env, cfg.collect, episode_seed(cfg.seed, task.split, e), cfg.steps)
        ep.meta["episode"] = e
        problems = check_episode(task.name, f"{k:05d}", ep, layout.num_beams, layout.max_range)
        if problems:
            raise BuildError(
                f"internal error: {problems[0]} (the simulated episode breaks the dataset's "
                "rules; nothing written for this shard)"
            )
        episodes.append(ep)
    attrs = {
        "split": task.split,
        "shard": task.shard,
        "source": "sim",
        "labels": LABELS_WORLD,
        "scenario": cfg.env.scenario,
        "dt": cfg.env.dt,
        "robot_radius": cfg.env.robot.radius,
        "seed": cfg.seed,
        "config": cfg.to_dict(),
        "config_hash": config_hash(cfg.to_dict()),
    }
    path = write_shard(out / task.name, episodes, layout, attrs, owner=OWNER)
    return file_sha256(path)


def _keeps(record: BuildRecord, path: Path, cfg: DatasetConfig) -> bool:
    """Whether a rerun keeps the shard at `path`: its bytes match their record and its
    episodes pass verify's checks (a record re-made to match a damaged shard blesses nothing);
    a shard that fails them is removed, to be rebuilt, with a warning."""
    if not record.is_complete(path.name):
        return False
    problems = check_shard(path, cfg.past, cfg.future)
    if not problems:
        return True
    warnings.warn(f"{path}: fails verify ({problems[0]}); rebuilding it", stacklevel=2)
    path.unlink()
    return False


def _check_workers(workers) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise BuildError(f"workers must be an integer ≥ 1, got {workers!r}")
    return workers


def _index(cfg: DatasetConfig, chash: str, entries: list[dict]) -> dict:
    return {
        "schema_version": SCHEMA_VERSION,
        "coopuq_version": __version__,
        "config": cfg.to_dict(),
        "config_hash": chash,
        "seed": cfg.seed,
        "labels": LABELS_WORLD,
        "shards": entries,
        "splits": {
            s: {
                "episodes": sum(e["episodes"] for e in entries if e["split"] == s),
                "samples": sum(e["samples"] for e in entries if e["split"] == s),
            }
            for s in cfg.episodes
        },
    }


def build_dataset(cfg: DatasetConfig, out: Path, workers: int = 1, progress: bool = True) -> dict:
    """Build (or finish) the dataset in `out`; returns the index.

    Refuses, before writing anything, an `out` that is a file, is not empty and not a build of
    the same config, or is being built by another process (its lock)."""
    out = output_directory(out)
    workers = _check_workers(workers)
    chash = config_hash(cfg.to_dict())
    check_output(out, chash)
    with DirectoryLock(out, what="dataset build"):
        record = BuildRecord(out, cfg.to_dict(), chash)
        for stale in stale_temporaries(out, OWNER):
            stale.unlink(missing_ok=True)
        tasks = plan(cfg)
        todo = [t for t in tasks if not _keeps(record, out / t.name, cfg)]
        if todo:
            (out / INDEX).unlink(missing_ok=True)  # it would claim a dataset that is not whole
        total = sum(len(t.episodes) for t in tasks)
        bar = tqdm(
            total=total,
            initial=total - sum(len(t.episodes) for t in todo),
            unit="ep",
            desc=f"building {out.name}",
            disable=not progress,
        )

        def done(task: ShardTask, digest: str) -> None:
            record.record(task.name, digest)
            bar.update(len(task.episodes))

        try:
            if todo and workers > 1:
                run_in_workers(_ShardJob(cfg, out), todo, min(workers, len(todo)), done)
            else:
                for t in todo:
                    done(t, build_shard(t, cfg, out))
        finally:
            bar.close()
        entries = [shard_entry(out / t.name, cfg.past, cfg.future) for t in tasks]
        for entry in entries:
            if entry["sha256"] != record.recorded(entry["file"]):
                raise BuildError(
                    f"{out / entry['file']}: changed while the build ran; rerun to rebuild it"
                )
        index = _index(cfg, chash, entries)
        _write_json_atomic(out / INDEX, index, owner=OWNER)
    return index


@dataclass(frozen=True)
class _ShardJob:
    """`build_shard` with the build's config bound, picklable for spawned workers."""

    cfg: DatasetConfig
    out: Path

    def __call__(self, task: ShardTask) -> str:
        return build_shard(task, self.cfg, self.out)
