"""Running `coopuq-dataset import` in-process and reading what it wrote, for the import tests."""

from __future__ import annotations

import warnings
from pathlib import Path

from coopuq.data.cli import main
from coopuq.data.schema import EpisodeData
from coopuq.data.shards import ShardReader


def run_import(capsys, recording: Path, out: Path, *args: str) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of `coopuq-dataset import RECORDING --out OUT ARGS`.

    Every warning is shown (not only the first from each line), as the CLI shows them.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        rc = main(["import", str(recording), "--out", str(out), *args])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def assert_one_line_error(rc: int, err: str, *fragments: str) -> None:
    """A user error: status 2, one `error:` line, no traceback, naming every fragment."""
    assert rc == 2, err
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1, err
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


def episodes(root: Path, split: str = "test") -> list[EpisodeData]:
    reader = ShardReader(Path(root) / f"{split}-00000.h5")
    try:
        return [reader.episode(key) for key in reader.episode_keys()]
    finally:
        reader.close()


def listing(directory: Path) -> list[str]:
    """Every path under `directory` (hidden ones included), relative, sorted."""
    return sorted(str(p.relative_to(directory)) for p in Path(directory).rglob("*"))
