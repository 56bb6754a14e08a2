"""`index.json`, the table of contents of a finished dataset, and the one place that reads it.

```
{"schema_version": 1, "coopuq_version": "...", "config": {...}, "config_hash": "...",
 "seed": 0, "labels": "world" | "scans", "source": "sim" | "real",
 "shards": [{"file": "train-00000.h5", "split": "train", "episodes": 4, "steps": 1600,
             "samples": 4692, "bytes": 123456, "sha256": "<64 hex>"}, ...],
 "splits": {"train": {"episodes": 4, "samples": 4692}, ...}}
```

`load_index` checks this structure before anything uses it, so `info`, `verify`, `export` and
the training loaders refuse a damaged or hand-edited index with one line naming the field.
Shard file names are plain `*.h5` names: an index cannot point outside its dataset directory.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from coopuq.data.schema import LABELS_SCANS, LABELS_WORLD, SCHEMA_VERSION
from coopuq.data.shards import ShardReader
from coopuq.io import UnsafeFileError, file_sha256, read_bytes

INDEX = "index.json"
SHARD_COUNTS = ("episodes", "steps", "samples", "bytes")
_SHA256 = re.compile(r"[0-9a-f]{64}")


class DatasetIndexError(ValueError):
    """index.json is missing, unreadable or does not follow the schema (names file and field)."""


def _is_count(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _type(value) -> str:
    return "null" if value is None else type(value).__name__


def is_plain_shard_name(name) -> bool:
    """A file name inside the dataset directory: no directories, no `..`, ends in `.h5`."""
    return (
        isinstance(name, str)
        and name.endswith(".h5")
        and name == Path(name).name
        and not name.startswith(".")
        and not any(c in name for c in "/\\\0")
    )


def validate_index(index, where: Path) -> dict:
    """`index` if it follows the schema above, else DatasetIndexError naming the field."""

    def bad(message: str):
        raise DatasetIndexError(f"{where}: {message}")

    if not isinstance(index, dict):
        bad(f"expected a JSON object, got {_type(index)}")
    for key in ("schema_version", "shards", "splits"):
        if key not in index:
            bad(f"no {key!r} (not a coopuq dataset index, or a damaged one)")
    version = index["schema_version"]
    if not isinstance(version, int) or isinstance(version, bool):
        bad(f"schema_version must be an integer, got {version!r}")
    if version != SCHEMA_VERSION:
        bad(f"schema version {version}; this coopuq reads version {SCHEMA_VERSION}")
    for key, kind in (("config", dict), ("coopuq_version", str), ("source", str)):
        if key in index and not isinstance(index[key], kind):
            bad(f"{key} must be a {kind.__name__}, got {_type(index[key])}")
    if index.get("labels", LABELS_WORLD) not in (LABELS_WORLD, LABELS_SCANS):
        bad(f"labels must be {LABELS_WORLD!r} or {LABELS_SCANS!r}, got {index['labels']!r}")
    for key in ("past", "future"):
        value = index.get("config", {}).get(key, 5)
        if not _is_count(value) or value == 0:
            bad(f"config.{key} must be a positive integer, got {value!r}")
    splits = index["splits"]
    if not isinstance(splits, dict) or not splits:
        bad(f"splits must be a non-empty object of split → counts, got {splits!r:.60}")
    for split, counts in splits.items():
        if not isinstance(counts, dict) or not all(
            _is_count(counts.get(k)) for k in ("episodes", "samples")
        ):
            bad(f"splits.{split} must hold non-negative integer episodes and samples")
    shards = index["shards"]
    if not isinstance(shards, list):
        bad(f"shards must be a list, got {_type(shards)}")
    if not shards:
        bad("lists no shards (an empty dataset)")
    seen = set()
    for k, entry in enumerate(shards):
        if not isinstance(entry, dict):
            bad(f"shards[{k}] must be an object, got {_type(entry)}")
        name = entry.get("file")
        if not is_plain_shard_name(name):
            bad(f"shards[{k}].file must be a plain *.h5 name inside the dataset, got {name!r}")
        if name in seen:
            bad(f"shards[{k}].file {name!r} is listed twice")
        seen.add(name)
        if entry.get("split") not in splits:
            bad(f"shards[{k}] ({name}): split {entry.get('split')!r} is not one of {list(splits)}")
        for key in SHARD_COUNTS:
            if not _is_count(entry.get(key)):
                bad(f"shards[{k}] ({name}): {key} must be a non-negative integer")
        digest = entry.get("sha256")
        if not isinstance(digest, str) or not _SHA256.fullmatch(digest):
            bad(f"shards[{k}] ({name}): sha256 must be 64 lower-case hex digits, got {digest!r}")
    return index


def load_index(root: Path) -> dict:
    """The validated index of the dataset directory `root`."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such dataset directory")
    path = root / INDEX
    if not path.is_file():
        raise DatasetIndexError(f"{root}: no {INDEX} (an unfinished build? rerun it to finish)")
    try:
        index = json.loads(read_bytes(path, what=INDEX))
    except UnsafeFileError as err:
        raise DatasetIndexError(str(err)) from None
    except json.JSONDecodeError as err:
        raise DatasetIndexError(f"{path}: not valid JSON ({err.msg}, line {err.lineno})") from err
    except (ValueError, RecursionError) as err:  # bad encoding, absurd nesting
        raise DatasetIndexError(f"{path}: not a JSON dataset index ({type(err).__name__})") from err
    return validate_index(index, path)


def open_shard(root: Path, entry: dict) -> ShardReader:
    """A reader of a validated index entry's shard, after its bytes match the recorded checksum.

    Reading unchecked bytes can fail anywhere in HDF5; a mismatch is refused up front."""
    path = Path(root) / entry["file"]
    if not path.is_file():
        raise DatasetIndexError(f"{path}: missing (listed in {INDEX}); run coopuq-dataset verify")
    digest = file_sha256(path)
    if digest != entry["sha256"]:
        raise DatasetIndexError(
            f"{path}: checksum mismatch (index {entry['sha256'][:12]}…, file {digest[:12]}…): "
            "the file changed or is corrupt; run coopuq-dataset verify"
        )
    return ShardReader(path)


def window_samples(active: np.ndarray, past: int, future: int) -> int:
    """Number of (robot, t) windows whose robot is active at all τ past and h future frames."""
    t_len = active.shape[0]
    if t_len < past + future:
        return 0
    run = np.ones((t_len - past - future + 1, active.shape[1]), bool)
    for k in range(past + future):
        run &= active[k : k + t_len - past - future + 1]
    return int(run.sum())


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
