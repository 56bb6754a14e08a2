"""`info`, `verify` and `export` of a built dataset directory."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coopuq.data.index import INDEX, load_index, open_shard, window_samples
from coopuq.data.schema import SCHEMA_VERSION, EpisodeData
from coopuq.data.shards import ShardError, ShardReader, file_sha256

__all__ = [
    "check_checksums",
    "check_shard",
    "check_episode",
    "export_episode",
    "find_episode",
    "info",
    "load_index",
    "verify",
]


def _human_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.1f} GiB"


def info(root: Path) -> str:
    """A human-readable summary: schema, scenario, counts and sizes per split."""
    index = load_index(root)
    cfg = index.get("config", {})
    env = cfg.get("env") if isinstance(cfg.get("env"), dict) else {}
    reader = open_shard(root, index["shards"][0])
    try:
        layout = reader.layout
    finally:
        reader.close()
    options = cfg.get("options") if isinstance(cfg.get("options"), dict) else {}
    lines = [
        f"dataset        {root}",
        f"schema         v{index['schema_version']} (coopuq {index.get('coopuq_version')})",
        f"labels         {index.get('labels')}",
        f"source         {index.get('source', 'sim')}",
        (
            f"scenario       {env.get('scenario')}, pedestrians {env.get('num_pedestrians')}, "
            f"robots {env.get('num_robots')}"
            if env
            else f"recording      {cfg.get('recording')}, poses from "
            f"{options.get('pose_source', 'scan matching')}"
        ),
        f"lidar          {layout.num_beams} beams, {layout.max_range:g} m",
        f"window         τ={cfg.get('past')} past, h={cfg.get('future')} future",
        f"seed           {index.get('seed')}",
    ]
    for split in index["splits"]:
        shards = [s for s in index["shards"] if s["split"] == split]
        size = sum(s["bytes"] for s in shards)
        samples = sum(s["samples"] for s in shards)
        lines.append(
            f"{split:14s} {len(shards)} shards, {sum(s['episodes'] for s in shards)} "
            f"episodes, {sum(s['steps'] for s in shards)} steps, {samples} samples, "
            f"{_human_bytes(size)} ({size / max(samples, 1):.0f} B per window)"
        )
    return "\n".join(lines)


_KINDS = {"scans": "f", "poses": "f", "velocities": "f", "active": "b", "timestamps": "f"}


def _world_problems(where: str, world) -> list[str]:
    """The arena and obstacles of a simulated episode: finite, and the arena's sides > 0."""
    problems = []
    for side in ("width", "height"):
        value = getattr(world, side)
        if not (np.isfinite(value) and value > 0):
            problems.append(f"{where}: world {side} must be a finite number > 0, got {value!r}")
    for k, polygon in enumerate(world.obstacles):
        if polygon.ndim != 2 or polygon.shape[1:] != (2,) or not np.all(np.isfinite(polygon)):
            problems.append(f"{where}: obstacle {k} is not a finite (K, 2) polygon")
            break
    for field in ("human_position", "human_radius", "human_legs"):
        if not np.all(np.isfinite(getattr(world, field))):
            problems.append(f"{where}: world {field} contain NaN or inf")
    return problems


def check_episode(name: str, key: str, ep: EpisodeData, beams: int, max_range: float) -> list:
    """The problems `verify` finds in one episode (empty when sound); `build` and `import`
    run the same rules on what they are about to write."""
    problems = []
    t, n = ep.scans.shape[:2]
    expect = {
        "scans": (t, n, beams),
        "poses": (t, n, 3),
        "velocities": (t, n, 2),
        "active": (t, n),
        "timestamps": (t,),
    }
    for field, shape in expect.items():
        if getattr(ep, field).shape != shape:
            problems.append(
                f"{name}: episode {key}: {field} has shape "
                f"{getattr(ep, field).shape}, expected {shape}"
            )
    for field, kind in _KINDS.items():
        if getattr(ep, field).dtype.kind != kind:
            problems.append(
                f"{name}: episode {key}: {field} has dtype {getattr(ep, field).dtype}, "
                f"expected {'booleans' if kind == 'b' else 'floats'}"
            )
    if problems:
        return problems
    if not (np.isfinite(max_range) and max_range > 0):
        return [f"{name}: max_range must be a finite number > 0, got {max_range!r}"]
    if not np.all(np.isfinite(ep.scans)) or ep.scans.min() < 0 or ep.scans.max() > max_range:
        problems.append(f"{name}: episode {key}: scans outside [0, {max_range}] or not finite")
    for field in ("poses", "velocities", "timestamps"):
        if not np.all(np.isfinite(getattr(ep, field))):
            problems.append(f"{name}: episode {key}: {field} contain NaN or inf")
    if np.any(np.diff(ep.timestamps) <= 0):
        problems.append(f"{name}: episode {key}: timestamps are not increasing")
    if ep.world is not None:
        problems += _world_problems(f"{name}: episode {key}", ep.world)
    if ep.world is not None and not problems:
        m = ep.world.human_radius.shape[0]
        if ep.world.human_legs.shape != (t, m, 2, 3) or ep.world.human_position.shape != (t, m, 2):
            problems.append(
                f"{name}: episode {key}: world arrays do not match {t} steps, {m} pedestrians"
            )
        elif m and (ep.world.human_legs[..., 2].min() <= 0 or ep.world.human_radius.min() <= 0):
            problems.append(f"{name}: episode {key}: non-positive pedestrian or leg radius")
    return problems


def _index_or_problem(root: Path) -> tuple[dict | None, list[str]]:
    if not Path(root).is_dir():
        raise FileNotFoundError(f"{root}: no such dataset directory")
    try:
        return load_index(root), []
    except ValueError as err:
        return None, [str(err)]


def _checksum_problems(root: Path, index: dict) -> tuple[list[str], set[str]]:
    """(problems, names of the listed shards that are missing or changed)."""
    problems, bad = [], set()
    listed = {s["file"] for s in index["shards"]}
    for extra in sorted(p.name for p in root.glob("*.h5") if p.name not in listed):
        problems.append(f"{extra}: shard not listed in {INDEX}")
    for entry in index["shards"]:
        name, path = entry["file"], root / entry["file"]
        if not path.is_file():
            problems.append(f"{name}: missing")
            bad.add(name)
            continue
        digest = file_sha256(path)
        if digest != entry["sha256"]:
            problems.append(
                f"{name}: checksum mismatch (index {entry['sha256'][:12]}…, "
                f"file {digest[:12]}…): the file changed or is corrupt"
            )
            bad.add(name)
    for split, counts in index["splits"].items():
        for key in ("episodes", "samples"):
            total = sum(e[key] for e in index["shards"] if e["split"] == split)
            if total != counts[key]:
                problems.append(
                    f"{INDEX}: split {split} lists {counts[key]} {key}, its shards {total}"
                )
    return problems, bad


def check_checksums(root: Path) -> list[str]:
    """The fast part of `verify` (index structure, missing, extra and changed shards): what a
    cached dataset must pass to be reused. Empty when every shard matches its checksum."""
    root = Path(root)
    index, problems = _index_or_problem(root)
    return problems if index is None else _checksum_problems(root, index)[0]


def _scan_shard(path: Path, past: int, future: int) -> tuple[list[str], dict | None]:
    """(problems, counts of episodes, steps and samples) of one shard file, by verify's rules
    (counts None when the shard cannot be read or has another schema)."""
    name = path.name
    reader = ShardReader(path)
    try:
        attrs = reader.attrs
        if attrs.get("schema_version") != SCHEMA_VERSION:
            found = attrs.get("schema_version")
            return [f"{name}: schema version {found}, expected {SCHEMA_VERSION}"], None
        layout = reader.layout
        problems, counts = [], {"episodes": 0, "steps": 0, "samples": 0}
        for key in reader.episode_keys():
            ep = reader.episode(key)
            problems += check_episode(name, key, ep, layout.num_beams, layout.max_range)
            counts["episodes"] += 1
            counts["steps"] += ep.active.shape[0]
            counts["samples"] += window_samples(ep.active, past, future)
        return problems, counts
    except ShardError as err:
        return [f"{name}: unreadable ({err})"], None
    finally:
        reader.close()


def check_shard(path: Path, past: int, future: int) -> list[str]:
    """verify's checks of one shard's episodes, without an index: what a resumed build runs
    on each shard it keeps (a checksum that matches says nothing about what it blesses)."""
    return _scan_shard(Path(path), past, future)[0]


def _check_shard(root: Path, entry: dict, past: int, future: int) -> list[str]:
    problems, counts = _scan_shard(root / entry["file"], past, future)
    for what, found in (counts or {}).items():
        if found != entry[what]:
            problems.append(f"{entry['file']}: {found} {what}, index says {entry[what]}")
    return problems


def verify(root: Path) -> list[str]:
    """Every problem found (empty when the dataset is sound): index structure, checksums,
    schema, shapes, value ranges and counts. Raises only when `root` is not a directory."""
    root = Path(root)
    index, problems = _index_or_problem(root)
    if index is None:
        return problems
    problems, bad = _checksum_problems(root, index)
    cfg = index.get("config", {})
    past, future = cfg.get("past", 5), cfg.get("future", 5)
    for entry in index["shards"]:
        if entry["file"] not in bad:
            problems += _check_shard(root, entry, past, future)
    return problems


def find_episode(root: Path, episode: int, split: str | None = None) -> tuple[EpisodeData, object]:
    """The episode with index `episode` in `split` (default: test if present, else train)."""
    index = load_index(root)
    splits = list(index["splits"])
    split = split or ("test" if "test" in splits else splits[0])
    if split not in splits:
        raise ValueError(f"{root}: no split {split!r}; splits: {splits}")
    for entry in index["shards"]:
        if entry["split"] != split:
            continue
        reader = open_shard(root, entry)
        try:
            for key in reader.episode_keys():
                if reader.episode_number(key) == episode:
                    return reader.episode(key), reader.layout
        finally:
            reader.close()
    n = index["splits"][split]["episodes"]
    if n == 0:
        raise ValueError(f"{root}: split {split!r} has no episodes")
    raise ValueError(f"{root}: split {split!r} has episodes 0..{n - 1}, not {episode}")


def export_episode(root: Path, episode: int, out: Path, split: str | None = None) -> Path:
    """One episode as MCAP with Foxglove schemas (ground-truth grids for simulated data).

    An existing file at `out` is replaced atomically (the old one stays whole until the new one
    is complete); an existing directory is refused."""
    from coopuq.data.export_mcap import export_episode_mcap

    out = Path(out)
    if out.suffix != ".mcap":
        raise ValueError(f"--out must end in .mcap, got {out.name}")
    if out.is_dir():
        raise ValueError(f"--out {out}: is a directory; name the .mcap file to write")
    ep, layout = find_episode(root, episode, split)
    ground_truth = None
    if ep.world is not None:
        from coopuq.ground_truth import GroundTruthRasterizer, ground_truth_for_episode

        raster = GroundTruthRasterizer(ep.world.width, ep.world.height, ep.world.obstacles)

        def ground_truth(robot: int, t: int) -> np.ndarray:
            return ground_truth_for_episode(ep, robot, [t], rasterizer=raster)[0]

    out.parent.mkdir(parents=True, exist_ok=True)
    return export_episode_mcap(ep, layout, out, ground_truth=ground_truth)
