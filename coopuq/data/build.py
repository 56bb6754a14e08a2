"""`coopuq-dataset build`: simulate episodes into HDF5 shards, in parallel, resumably.

Every episode's seed derives from (dataset seed, split, episode index) alone and every shard
holds a fixed range of episodes, so the contents do not depend on the number of workers or on
interruptions. A rerun of an interrupted build (even one killed with SIGKILL) keeps the shards
that are complete under their final names, removes stale temporary files and builds the rest;
`index.json` is written last, so its presence means the dataset is complete.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coopuq import __version__
from coopuq.data.collect import CollectConfig, collect_episode
from coopuq.data.schema import LABELS_WORLD, SCHEMA_VERSION, BeamLayout
from coopuq.data.shards import ShardReader, config_hash, file_sha256, write_shard
from coopuq.sim.lidar import beam_angles
from coopuq.sim.scenarios import EnvConfig

SPLITS = {"train": 0, "test": 1}
INDEX = "index.json"
MANIFEST = "build.json"


class BuildError(ValueError):
    """A build that cannot go ahead (message names the directory and the reason)."""


@dataclass(frozen=True)
class DatasetConfig:
    env: EnvConfig
    collect: CollectConfig = field(default_factory=CollectConfig)
    episodes: dict = field(default_factory=lambda: {"train": 4, "test": 1})
    steps: int = 400
    episodes_per_shard: int = 4
    past: int = 5  # τ, for the sample counts in the index
    future: int = 5  # h
    seed: int = 0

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
    for split, n in cfg.episodes.items():
        if split not in SPLITS:
            raise BuildError(f"unknown split {split!r}; splits are {sorted(SPLITS)}")
        per = cfg.episodes_per_shard
        for shard, start in enumerate(range(0, int(n), per)):
            tasks.append(ShardTask(split, shard, tuple(range(start, min(start + per, int(n))))))
    return tasks


def window_samples(active: np.ndarray, past: int, future: int) -> int:
    """Number of (robot, t) windows whose robot is active at all τ past and h future frames."""
    t_len = active.shape[0]
    if t_len < past + future:
        return 0
    run = np.ones((t_len - past - future + 1, active.shape[1]), bool)
    for k in range(past + future):
        run &= active[k : k + t_len - past - future + 1]
    return int(run.sum())


def build_shard(task: ShardTask, cfg: DatasetConfig, out: Path) -> Path:
    """Simulate and write one shard."""
    layout = BeamLayout(beam_angles(cfg.env.num_beams), cfg.env.max_range)
    episodes = []
    for e in task.episodes:
        ep = collect_episode(cfg.env, cfg.collect, episode_seed(cfg.seed, task.split, e), cfg.steps)
        ep.meta["episode"] = e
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
    return write_shard(out / task.name, episodes, layout, attrs)


def shard_entry(path: Path, past: int, future: int) -> dict:
    """index.json entry of a complete shard (reads its active masks, hashes its bytes)."""
    reader = ShardReader(path)
    try:
        attrs = reader.attrs
        keys = reader.episode_keys()
        steps = samples = 0
        for key in keys:
            active = reader.active(key)
            steps += active.shape[0]
            samples += window_samples(active, past, future)
    finally:
        reader.close()
    return {
        "file": path.name,
        "split": attrs["split"],
        "episodes": len(keys),
        "steps": steps,
        "samples": samples,
        "bytes": path.stat().st_size,
        "sha256": file_sha256(path),
    }


def _shard_is_complete(path: Path, chash: str) -> bool:
    if not path.is_file():
        return False
    reader = ShardReader(path)
    try:
        return reader.attrs.get("config_hash") == chash
    except (OSError, ValueError):
        return False
    finally:
        reader.close()


def write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True))
    os.replace(tmp, path)


def _prepare(out: Path, cfg: DatasetConfig) -> str:
    """Create or check the output directory; returns the config hash."""
    chash = config_hash(cfg.to_dict())
    out.mkdir(parents=True, exist_ok=True)
    manifest = out / MANIFEST
    if manifest.is_file():
        previous = json.loads(manifest.read_text()).get("config_hash")
        if previous != chash:
            raise BuildError(
                f"{out}: holds a dataset built with another config "
                f"(hash {previous}, now {chash}); choose another out= or delete it"
            )
    else:
        write_json_atomic(
            manifest,
            {
                "config": cfg.to_dict(),
                "config_hash": chash,
                "schema_version": SCHEMA_VERSION,
                "coopuq_version": __version__,
            },
        )
    for stale in out.glob(".*.tmp-*"):
        stale.unlink()
    return chash


def build_dataset(cfg: DatasetConfig, out: Path, workers: int = 1, progress: bool = True) -> dict:
    """Build (or finish) the dataset in `out`; returns the index."""
    out = Path(out)
    chash = _prepare(out, cfg)
    tasks = plan(cfg)
    todo = [t for t in tasks if not _shard_is_complete(out / t.name, chash)]
    total = sum(len(t.episodes) for t in tasks)
    bar = tqdm(
        total=total,
        initial=total - sum(len(t.episodes) for t in todo),
        unit="ep",
        desc=f"building {out.name}",
        disable=not progress,
    )
    if todo and workers > 1:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = {pool.submit(build_shard, t, cfg, out): t for t in todo}
            for fut in as_completed(futures):
                fut.result()
                bar.update(len(futures[fut].episodes))
    else:
        for t in todo:
            build_shard(t, cfg, out)
            bar.update(len(t.episodes))
    bar.close()
    entries = [shard_entry(out / t.name, cfg.past, cfg.future) for t in tasks]
    index = {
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
    write_json_atomic(out / INDEX, index)
    return index
