"""Artifacts cached under a key derived from the config that defines them.

A sweep over fusion modes reuses one dataset, and one predictor per distinct training config;
two jobs never build the same artifact at once: the first takes a file lock and builds, the
others wait for the lock and find the artifact done.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from filelock import FileLock

DONE = "DONE.json"


def artifact_key(kind: str, config: dict) -> str:
    """`<kind>-<16 hex>`: a stable hash of the JSON config (sorted keys)."""
    digest = hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()
    return f"{kind}-{digest[:16]}"


@dataclass(frozen=True)
class ArtifactStore:
    """A directory of artifacts, one sub-directory per key."""

    root: Path

    def path(self, key: str) -> Path:
        return Path(self.root) / key

    def is_done(self, key: str) -> bool:
        return (self.path(key) / DONE).is_file()

    def get_or_build(self, key: str, config: dict, build: Callable[[Path], None]) -> Path:
        """Return the artifact's directory, building it under a lock if it is not done.

        `build(directory)` writes the artifact into `directory`; the artifact counts as done
        only when it returns (DONE.json is written last), so an interrupted build is redone.
        A build may resume from what an interrupted one left (datasets do).
        """
        path = self.path(key)
        Path(self.root).mkdir(parents=True, exist_ok=True)
        with FileLock(str(path) + ".lock"):
            if self.is_done(key):
                return path
            path.mkdir(parents=True, exist_ok=True)
            build(path)
            tmp = path / (DONE + ".tmp")
            tmp.write_text(
                json.dumps({"key": key, "config": config}, indent=2, sort_keys=True, default=str)
            )
            tmp.replace(path / DONE)
        return path

    def discard(self, key: str) -> None:
        with FileLock(str(self.path(key)) + ".lock"):
            shutil.rmtree(self.path(key), ignore_errors=True)
