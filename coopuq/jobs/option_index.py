"""Every option `coopuq` takes, as plain data, cached so the command line is checked in a second.

The options are the fields of the typed schema (coopuq.jobs.config.RunConfig), and importing
that schema imports torch, Lightning and the simulator: seconds before a mistyped key could be
refused. The index is the schema's tree of keys with each leaf's type and the registered job
names, written to the user's cache directory (`$XDG_CACHE_HOME/coopuq/options.json`) by the
first run and read by the next ones (coopuq.jobs.precheck). It carries a fingerprint of the
package's source and of the libraries that shape it, so an edited schema or an upgraded
OmegaConf makes it stale: it is then rebuilt from the schema itself, never trusted. A cache
that cannot be written or read is skipped; the command is then only as fast as before.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from importlib import metadata
from pathlib import Path

FORMAT = 1
PACKAGE = Path(__file__).resolve().parents[1]  # the coopuq package directory
ANY = "any"  # a node whose keys are free (a dict field, a list): nothing below it is checked


def cache_path() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "coopuq" / "options.json"


def fingerprint() -> str:
    """A digest of what the index is derived from: every source file of the package (the
    schema's dataclasses live across it) and the versions of Python, OmegaConf and Hydra."""
    digest = hashlib.sha256()
    for name in ("omegaconf", "hydra-core"):
        try:
            digest.update(f"{name}={metadata.version(name)};".encode())
        except metadata.PackageNotFoundError:
            digest.update(f"{name}=?;".encode())
    digest.update(f"python={sys.version_info[:2]};".encode())
    for path in sorted(PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(PACKAGE)).encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def _leaf(node) -> dict:
    from omegaconf import nodes

    kinds = {
        nodes.IntegerNode: "int",
        nodes.FloatNode: "float",
        nodes.BooleanNode: "bool",
        nodes.StringNode: "str",
    }
    kind = next((name for cls, name in kinds.items() if type(node) is cls), ANY)
    return {"kind": kind, "optional": bool(node._metadata.optional)}


def tree_of(cfg) -> dict:
    """The keys under the structured config `cfg`: {"kind": "node", "fields": {name: ...}},
    leaves {"kind": "int" | "float" | "bool" | "str" | "any", "optional": bool}."""
    from omegaconf import DictConfig, OmegaConf

    fields = {}
    for key in cfg.keys():
        child = cfg._get_node(key)
        if isinstance(child, DictConfig):
            typed = OmegaConf.get_type(child) not in (dict, None) and not child._is_none()
            fields[str(key)] = tree_of(child) if typed else {"kind": ANY, "optional": True}
        elif child.__class__.__name__ == "ListConfig":
            fields[str(key)] = {"kind": ANY, "optional": True}
        else:
            fields[str(key)] = _leaf(child)
    return {"kind": "node", "fields": fields}


def build() -> dict:
    """The index, from the schema itself (imports torch and the rest: seconds)."""
    from omegaconf import OmegaConf

    from coopuq.jobs.config import RunConfig
    from coopuq.jobs.registry import JOBS

    return {"options": tree_of(OmegaConf.structured(RunConfig)), "jobs": list(JOBS)}


def _valid(index) -> bool:
    return (
        isinstance(index, dict)
        and isinstance(index.get("options"), dict)
        and index["options"].get("kind") == "node"
        and isinstance(index.get("jobs"), list)
        and all(isinstance(job, str) for job in index["jobs"])
    )


def cached(path: Path | None = None, stamp: str | None = None) -> dict | None:
    """The stored index if it was built from this very source, else None."""
    path = path or cache_path()
    try:
        if not path.is_file() or path.stat().st_size > 4_000_000:
            return None
        stored = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(stored, dict) or stored.get("format") != FORMAT:
        return None
    if stored.get("fingerprint") != (stamp or fingerprint()) or not _valid(stored.get("index")):
        return None
    return stored["index"]


def store(index: dict, path: Path | None = None, stamp: str | None = None) -> None:
    """Write the index atomically; a cache directory that cannot be written is skipped."""
    from coopuq.io import write_json_atomic

    path = path or cache_path()
    record = {"format": FORMAT, "fingerprint": stamp or fingerprint(), "index": index}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, record, owner="options")
    except OSError:
        pass


def load() -> dict:
    """The index: from the cache when it is fresh, else built (and stored for next time)."""
    stamp = fingerprint()
    index = cached(stamp=stamp)
    if index is None:
        index = build()
        store(index, stamp=stamp)
    return index
