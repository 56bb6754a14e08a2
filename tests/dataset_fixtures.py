"""Helpers shared by the dataset trust, signal and fuzz tests: a tiny build and the CLI."""

from __future__ import annotations

import contextlib
import io
import shutil
from pathlib import Path

from coopuq.data.cli import main

# Three shards of 12 steps (one window is 5 + 5): about a second to build.
TINY = [
    "scale=smoke",
    "dataset.steps=12",
    "dataset.episodes.train=2",
    "dataset.episodes.test=1",
    "seed=5",
    "workers=1",
]


def run_main(*argv: str) -> tuple[int, str, str]:
    """`coopuq-dataset ARGV` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def error_line(stderr: str) -> str:
    """The single line of a refused command (asserts there is exactly one, and no traceback)."""
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1, stderr
    assert lines[0].startswith("coopuq-dataset: error: "), stderr
    return lines[0]


def build_tiny(out: Path, *extra: str) -> Path:
    rc, _, err = run_main("build", *TINY, *extra, f"out={out}")
    assert rc == 0, err
    return out


_BUILT: dict[str, Path] = {}


def shared_tiny(tmp_path_factory) -> Path:
    """One tiny dataset for the whole session (tests copy it before changing anything)."""
    if "tiny" not in _BUILT:
        _BUILT["tiny"] = build_tiny(tmp_path_factory.mktemp("shared") / "tiny")
    return _BUILT["tiny"]


def copy_dataset(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def listing(directory: Path) -> dict[str, bytes]:
    """Every file under `directory` with its bytes (to assert nothing changed)."""
    return {
        str(p.relative_to(directory)): p.read_bytes()
        for p in sorted(Path(directory).rglob("*"))
        if p.is_file()
    }
