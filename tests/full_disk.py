"""Running a command with a directory on a full (tiny) filesystem, for the full-disk tests.

The command runs in a child process inside its own mount namespace (`unshare -rm`), where a
tmpfs of a few kilobytes is mounted over `mount`: nothing outside the child sees it, and it
vanishes with the child. Where user namespaces or tmpfs mounts are not allowed (some CI
containers), `available()` is False and the tests skip.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
_SCRIPT = """
mount -t tmpfs -o size="$1" tmpfs "$2" || exit 97
shift 2
"$@"
rc=$?
(cd "$MOUNT" && find . -mindepth 1 | sort) > "$LISTING"
exit $rc
"""


@dataclass
class Outcome:
    returncode: int
    stdout: str
    stderr: str
    left: list[str]  # what the command left on the full filesystem, relative paths


@functools.lru_cache(maxsize=1)
def available() -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(
        ["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=4k tmpfs /mnt 2>/dev/null"],
        capture_output=True,
        timeout=30,
    )
    return probe.returncode == 0


def run_full(mount: Path, size: str, argv: list[str], timeout: float = 300) -> Outcome:
    """`python ARGV` (from the repository root) with a `size` tmpfs mounted on `mount`."""
    mount.mkdir(parents=True, exist_ok=True)
    listing = mount.parent / f"{mount.name}.left"
    env = {**os.environ, "MOUNT": str(mount), "LISTING": str(listing), "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        ["unshare", "-rm", "sh", "-c", _SCRIPT, "sh", size, str(mount), sys.executable, *argv],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode != 97, f"mounting the tmpfs failed: {done.stderr}"
    left = listing.read_text().split() if listing.exists() else []
    return Outcome(done.returncode, done.stdout, done.stderr, [p.removeprefix("./") for p in left])
