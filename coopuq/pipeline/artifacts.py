"""Artifacts cached under a key derived from the config that defines them.

A sweep over fusion modes reuses one dataset, and one predictor per distinct training config;
two jobs never build the same artifact at once: the first takes a file lock and builds, the
others wait for the lock and find the artifact done.

An artifact counts as done when its `DONE.json` exists; it records the sha256 of every file
the build wrote. An artifact is reused only after those checksums match again (and, where the
caller gives one, its own check passes: a dataset's `verify`). A damaged entry is rebuilt
with a one-line message on stderr, never reused and never fatal: a resumable build (a
dataset) gets back its directory without the damaged files and finishes it; any other build
starts from an empty directory.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from filelock import FileLock

from coopuq.io import UnsafeFileError, file_sha256, inside, read_text, write_json_atomic

DONE = "DONE.json"
OWNER = "cache"

Check = Callable[[Path], list[str]]


class ArtifactError(ValueError):
    """An artifact that its own check rejects right after it was built."""


def artifact_key(kind: str, config: dict) -> str:
    """`<kind>-<16 hex>`: a stable hash of the JSON config (sorted keys)."""
    digest = hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()
    return f"{kind}-{digest[:16]}"


def artifact_files(directory: Path) -> dict[str, str]:
    """{relative path: sha256} of the artifact's files: every regular file below `directory`
    except DONE.json and hidden names (temporaries, locks), which are not part of it."""
    directory = Path(directory)
    out = {}
    for path in sorted(directory.rglob("*")):
        rel = path.relative_to(directory)
        if rel.as_posix() == DONE or any(part.startswith(".") for part in rel.parts):
            continue
        if path.is_file() and not path.is_symlink():
            out[rel.as_posix()] = file_sha256(path)
    return out


def _summary(problems: list[str]) -> str:
    more = f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""
    return f"{problems[0]}{more}"


def _entry_lock(entry: Path) -> FileLock:
    """The lock beside a cache entry; a symbolic link planted as the lock or as the entry is
    refused in one line (the lock would truncate the link's target)."""
    lock = Path(str(entry) + ".lock")
    for path, what in ((lock, "the cache entry's lock"), (entry, "a cache entry")):
        if path.is_symlink():
            raise UnsafeFileError(f"{path}: {what} is a symbolic link; coopuq does not follow it")
    return FileLock(str(lock))


@dataclass(frozen=True)
class Damage:
    """Why an entry cannot be reused, and which of its files to delete before rebuilding
    (None: the whole entry)."""

    reason: str
    files: frozenset[str] | None = None


@dataclass(frozen=True)
class ArtifactStore:
    """A directory of artifacts, one sub-directory per key."""

    root: Path

    def path(self, key: str) -> Path:
        return Path(self.root) / key

    def is_done(self, key: str) -> bool:
        return (self.path(key) / DONE).is_file()

    def damage(self, key: str, check: Check | None = None) -> Damage | None:
        """None if the done entry `key` is sound, else what is wrong with it."""
        path = self.path(key)
        try:
            done = json.loads(read_text(path / DONE, follow=False, what=DONE))
        except (OSError, ValueError) as err:  # UnsafeFileError, JSON and UTF-8 errors too
            return Damage(f"{DONE} unreadable: {err}")
        recorded = done.get("files") if isinstance(done, dict) else None
        if not isinstance(recorded, dict) or not recorded:
            return Damage(f"{DONE} records no checksums (written by an older coopuq)")
        for rel in recorded:
            parts = PurePosixPath(str(rel)).parts
            if not parts or PurePosixPath(str(rel)).is_absolute() or ".." in parts:
                return Damage(f"{DONE} names a file outside the entry: {rel!r}")
        broken = {}
        for rel, digest in recorded.items():
            file = path / rel
            if file.is_symlink() or not inside(path, rel):
                broken[rel] = f"{rel} is a symbolic link or lies behind one"
            elif not file.is_file():
                broken[rel] = f"{rel} missing"
            elif file_sha256(file) != digest:
                broken[rel] = f"{rel} changed since it was built"
        if broken:
            return Damage(_summary(list(broken.values())), frozenset(broken))
        if check is None:
            return None
        try:
            problems = check(path)
        except (ValueError, OSError) as err:
            return Damage(str(err))
        if not problems:
            return None
        # a problem that names one of the entry's files ("shard_x.h5: ...") deletes that file
        named = {rel for rel in recorded for p in problems if p.startswith(f"{rel}:")}
        explained = all(any(p.startswith(f"{rel}:") for rel in named) for p in problems)
        return Damage(_summary(problems), frozenset(named) if explained else None)

    def _clear(self, key: str, damage: Damage, resumable: bool) -> None:
        """Delete the done marker, then the damaged files, or the whole entry."""
        path = self.path(key)
        (path / DONE).unlink(missing_ok=True)
        if damage.files is None or not resumable:
            shutil.rmtree(path)
            return
        for rel in damage.files:
            if inside(path, rel):  # never through a link to someone else's directory
                (path / rel).unlink(missing_ok=True)

    def get_or_build(
        self,
        key: str,
        config: dict,
        build: Callable[[Path], object],
        check: Check | None = None,
        resumable: bool = False,
        reuse_check: Check | None = None,
    ) -> Path:
        """Return the artifact's directory, building it under a lock if it is not done or
        is damaged.

        `build(directory)` writes the artifact into `directory`; the artifact counts as done
        only when it returns and `check` (if given) finds no problem: DONE.json, with the
        checksums of what was written, is written last, so an interrupted build is redone.
        A `resumable` build may resume from what an interrupted or damaged one left.
        Reuse checks the recorded checksums, then `reuse_check` (default: `check`): a cheaper
        one fits there, since the bytes that match passed `check` when they were built.
        """
        path = self.path(key)
        Path(self.root).mkdir(parents=True, exist_ok=True)
        with _entry_lock(path):
            if self.is_done(key):
                damage = self.damage(key, reuse_check or check)
                if damage is None:
                    return path
                print(f"cache: {key} is damaged ({damage.reason}); rebuilding", file=sys.stderr)
                self._clear(key, damage, resumable)
            elif path.is_dir() and not resumable:
                shutil.rmtree(path)  # what an interrupted build of this entry left
            path.mkdir(parents=True, exist_ok=True)
            build(path)
            problems = check(path) if check is not None else []
            if problems:
                raise ArtifactError(
                    f"cache: {key}: the artifact just built fails its check "
                    f"({_summary(problems)}); it is not marked done"
                )
            record = {"key": key, "config": config, "files": artifact_files(path)}
            write_json_atomic(path / DONE, json.loads(json.dumps(record, default=str)), owner=OWNER)
        return path

    def make(self, recipe) -> Path:
        """The directory of a `coopuq.pipeline.recipes.Recipe`'s artifact, built if missing."""
        return self.get_or_build(
            recipe.key,
            recipe.config,
            recipe.build,
            check=recipe.check,
            resumable=recipe.resumable,
            reuse_check=recipe.reuse_check,
        )

    def discard(self, key: str) -> None:
        with _entry_lock(self.path(key)):
            shutil.rmtree(self.path(key), ignore_errors=True)
