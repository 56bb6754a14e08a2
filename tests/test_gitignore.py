"""`.gitignore` hides what the project creates and nothing it tracks."""

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module", autouse=True)
def _checkout():
    if shutil.which("git") is None or git("rev-parse", "--is-inside-work-tree").returncode:
        pytest.skip("not a git checkout (an sdist or a wheel)")


def ignored(path: str) -> bool:
    return git("check-ignore", "--no-index", "-q", path).returncode == 0


def test_no_tracked_file_is_ignored():
    r = git("ls-files", "--cached", "--ignored", "--exclude-standard")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == []


@pytest.mark.parametrize(
    "path", [".venv/bin/python", "runs/cache/x", "build/lib/x.py", "dist/x.whl", "a/__pycache__/x"]
)
def test_outputs_and_caches_are_ignored(path):
    assert ignored(path)


@pytest.mark.parametrize(
    "path", ["coopuq/data/build/__init__.py", "tests/fixtures/runs/a.json", "docs/dist/x.md"]
)
def test_same_names_below_the_top_are_not(path):
    assert not ignored(path)
