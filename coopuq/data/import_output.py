"""Where `coopuq-dataset import` writes: one new dataset directory, all at once or not at all.

The dataset is built in a temporary sibling of `--out` carrying the import's marker
(`coopuq.io.temporary_sibling(out, owner="import")`) and renamed to `--out` when complete,
so a failed or interrupted import leaves no output directory behind. A temporary left by an
import that was killed (SIGKILL, power loss) is removed by the next import to the same
`--out`: only temporaries with the import marker and that name whose process is gone, never
anything else. Every failure to write is a one-line DatasetImportError naming the path.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
from pathlib import Path

from coopuq import __version__
from coopuq.data.build import INDEX, shard_entry
from coopuq.data.schema import LABELS_SCANS, SCHEMA_VERSION, BeamLayout, EpisodeData
from coopuq.data.shards import config_hash, write_shard
from coopuq.io import atomic_write, orphaned_temporaries, write_json_atomic

__all__ = ["OWNER", "DatasetImportError", "check_output", "stale_imports", "write_dataset"]

OWNER = "import"
# The pid in a temporary's name (coopuq.io has no public accessor for it).


class DatasetImportError(ValueError):
    """An import that cannot write its output (the message names the path and the reason)."""


def _oserror(path: Path, err: OSError) -> DatasetImportError:
    # the file is one of the temporary directory's, renamed away by now: its name is enough
    where = (
        f" (writing {Path(err.filename).name})"
        if err.filename and str(err.filename) != str(path)
        else ""
    )
    return DatasetImportError(f"{path}: cannot write the dataset: {err.strerror or err}{where}")


def check_output(out: Path) -> Path:
    """`out` as an absolute path, if a new dataset can go there; DatasetImportError if not.

    It must not exist, or be an empty directory; its nearest existing ancestor must be a
    directory.
    """
    out = Path(os.path.abspath(out))
    if not out.name:
        raise DatasetImportError(f"{out}: --out must name a new directory")
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise DatasetImportError(f"{out}: exists and is not a directory; choose a new --out")
    if out.is_dir():
        try:
            empty = not any(out.iterdir())
        except OSError as err:
            raise _oserror(out, err) from None
        if not empty:
            raise DatasetImportError(f"{out}: already exists and is not empty")
        return out
    ancestor = out.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise DatasetImportError(f"{out}: {ancestor} is a file, not a directory")
    return out


def stale_imports(out: Path) -> list[Path]:
    """Temporaries of imports to `out` whose process is gone (left by a kill)."""
    return orphaned_temporaries(out, OWNER)


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def _make_parents(directory: Path) -> list[Path]:
    """Create `directory` and its missing ancestors; returns those created, deepest last."""
    missing = []
    while not directory.exists():
        missing.append(directory)
        directory = directory.parent
    for d in reversed(missing):
        d.mkdir()
    return list(reversed(missing))


def write_dataset(
    out: Path,
    name: str,
    episodes: list[EpisodeData],
    layout: BeamLayout,
    cfg: dict,
    attrs: dict,
) -> dict:
    """Write `episodes` as shard `name` plus index.json into the new directory `out`.

    `attrs` are the shard's own attributes (split, dt, ...); labels, config and its hash are
    added here. Returns the index.
    """
    split = attrs["split"]
    for tmp in stale_imports(out):
        _remove(tmp)
    created: list[Path] = []
    try:
        created = _make_parents(out.parent)
        with atomic_write(out, owner=OWNER) as tmp:
            tmp.mkdir()
            shard_attrs = {
                **attrs,
                "labels": LABELS_SCANS,
                "config": cfg,
                "config_hash": config_hash(cfg),
            }
            write_shard(tmp / name, episodes, layout, shard_attrs)
            entry = shard_entry(tmp / name, cfg["past"], cfg["future"])
            index = {
                "schema_version": SCHEMA_VERSION,
                "coopuq_version": __version__,
                "config": cfg,
                "config_hash": config_hash(cfg),
                "seed": 0,
                "labels": LABELS_SCANS,
                "source": "real",
                "shards": [entry],
                "splits": {split: {"episodes": len(episodes), "samples": entry["samples"]}},
            }
            write_json_atomic(tmp / INDEX, index, owner=OWNER)
    except BaseException as err:
        for d in reversed(created):
            with contextlib.suppress(OSError):
                d.rmdir()
        if isinstance(err, OSError) and err.errno in (errno.ENOTEMPTY, errno.EEXIST):
            raise DatasetImportError(
                f"{out}: already exists and is not empty (another import finished first?)"
            ) from None
        if isinstance(err, OSError):
            raise _oserror(out, err) from None
        raise
    return index
