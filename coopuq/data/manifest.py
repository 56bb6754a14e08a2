"""The build directory: which directories a build may write into, and `build.json`, its record.

`build.json` is written before the first shard and names the config being built; it is what
marks a directory as a coopuq dataset build. Its `shards` map records the SHA-256 of every shard
at the moment the build finished it, rewritten atomically after each one. On a rerun a shard is
kept only if its bytes match that record:

- a shard whose bytes differ from its record was changed after it was built (corruption or an
  edit): it is rebuilt, with a warning. Its contents are a function of the config and seed
  alone, so rebuilding restores it without losing anything a user made, and refusing would
  only leave the user to delete it by hand;
- a shard under its final name with no record was renamed into place by a build killed before
  it could record it: it is rebuilt too (same bytes), never trusted unseen.

Directories written by an older coopuq have no `shards` map; their finished `index.json`
supplies the record. A directory that is not empty and has no `build.json` is not ours: the
build refuses it rather than writing into it.
"""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

from coopuq import __version__
from coopuq.data.index import INDEX, DatasetIndexError, load_index
from coopuq.data.schema import SCHEMA_VERSION
from coopuq.io import (
    LOCK_NAME,
    UnsafeFileError,
    file_sha256,
    read_bytes,
    temporary_owner,
    write_json_atomic,
)

MANIFEST = "build.json"
OWNER = "build"  # the marker on this build's temporary files
_SHA256 = re.compile(r"[0-9a-f]{64}")


class BuildError(ValueError):
    """A build that cannot go ahead (message names the directory and the reason)."""


def output_directory(out) -> Path:
    """`out` as a directory path a build may create or enter, checked without writing."""
    if out is None or (isinstance(out, str) and not out.strip()):
        raise BuildError(f"out= must name the dataset directory, got {out!r}")
    if not isinstance(out, str | Path):
        raise BuildError(f"out= must be a directory path, got {out!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BuildError(f"{out}: exists and is not a directory")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise BuildError(f"{out}: {parent} is a file, not a directory")
            break
    return out


def _ours(entry: Path) -> bool:
    """Files a build leaves in a directory before build.json exists: its lock, its temporaries."""
    return entry.name == LOCK_NAME or temporary_owner(entry) == OWNER


def read_manifest(out: Path) -> dict | None:
    """build.json of `out` (None if absent), refusing one that is not a build record."""
    path = Path(out) / MANIFEST
    if not path.exists() and not path.is_symlink():
        return None
    try:
        data = json.loads(read_bytes(path, what=MANIFEST))
    except UnsafeFileError as err:
        raise BuildError(str(err)) from None
    except (ValueError, RecursionError) as err:
        raise BuildError(f"{path}: not a coopuq build record ({type(err).__name__})") from err
    if not isinstance(data, dict) or not isinstance(data.get("config_hash"), str):
        raise BuildError(f"{path}: not a coopuq build record (expected an object with config_hash)")
    shards = data.get("shards", {})
    if not isinstance(shards, dict) or not all(
        isinstance(k, str) and isinstance(v, str) and _SHA256.fullmatch(v)
        for k, v in shards.items()
    ):
        raise BuildError(f"{path}: 'shards' must map shard file names to SHA-256 checksums")
    return data


def check_output(out: Path, chash: str) -> None:
    """Refuse `out` unless it is new, empty, or a build of the same config (reads only)."""
    manifest = read_manifest(out)
    if manifest is None:
        if out.is_dir() and any(not _ours(p) for p in out.iterdir()):
            raise BuildError(
                f"{out}: not empty and not a coopuq dataset build (no {MANIFEST}); "
                "choose a new or empty directory"
            )
        return
    if manifest["config_hash"] != chash:
        raise BuildError(
            f"{out}: holds a dataset built with another config "
            f"(hash {manifest['config_hash']}, now {chash}); choose another out= or delete it"
        )


class BuildRecord:
    """build.json of a build in progress (open it while holding the directory's lock)."""

    def __init__(self, out: Path, config: dict, chash: str):
        self.out, self.path = Path(out), Path(out) / MANIFEST
        check_output(self.out, chash)
        data = read_manifest(self.out) or {
            "config": config,
            "config_hash": chash,
            "schema_version": SCHEMA_VERSION,
            "coopuq_version": __version__,
        }
        if "shards" not in data:
            data["shards"] = self._finished_index_checksums(chash)
        self.data = data
        self._save()

    def _finished_index_checksums(self, chash: str) -> dict:
        if not (self.out / INDEX).is_file():
            return {}
        try:
            index = load_index(self.out)
        except DatasetIndexError:
            return {}
        if index.get("config_hash") != chash:
            return {}
        return {e["file"]: e["sha256"] for e in index["shards"]}

    def _save(self) -> None:
        write_json_atomic(self.path, self.data, owner=OWNER)

    def recorded(self, name: str) -> str | None:
        return self.data["shards"].get(name)

    def record(self, name: str, digest: str) -> None:
        self.data["shards"][name] = digest
        self._save()

    def is_complete(self, name: str) -> bool:
        """The shard exists and its bytes match the checksum recorded when it was built."""
        path = self.out / name
        if not path.is_file():
            return False
        expected = self.recorded(name)
        if expected is None:
            return False
        if file_sha256(path) == expected:
            return True
        warnings.warn(
            f"{path}: bytes differ from the checksum recorded when it was built "
            "(changed or corrupt); rebuilding it",
            stacklevel=2,
        )
        return False
