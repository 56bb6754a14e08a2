"""Reading the simulator's YAML files (scenes, scenarios): safe loading, one-line errors.

Every failure is a ValueError whose one-line message starts with the file's path: unreadable or
not a regular file, not UTF-8 text, not YAML, or nested too deeply to parse quickly. Only
`yaml.safe_load` is used, so a file cannot construct Python objects or run code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml


def yaml_problem(err: yaml.YAMLError) -> str:
    """PyYAML's multi-line message as one line: the problem and where it is."""
    problem = getattr(err, "problem", None)
    mark = getattr(err, "problem_mark", None)
    if problem and mark is not None:
        return f"{problem} (line {mark.line + 1}, column {mark.column + 1})"
    return " ".join(str(err).split())


# PyYAML's scanner slows down with every open bracket (seconds for a few thousand) before
# its parser runs out of stack; the simulator's files need four levels.
MAX_FLOW_DEPTH = 32


def _flow_depth(raw: bytes) -> int:
    """The deepest nesting of [ and { (counted in quoted text too: an upper bound)."""
    codes = np.frombuffer(raw, dtype=np.uint8)
    steps = np.isin(codes, OPENING).astype(np.int64) - np.isin(codes, CLOSING)
    return int(np.cumsum(steps).max(initial=0))


OPENING, CLOSING = np.frombuffer(b"[{", np.uint8), np.frombuffer(b"]}", np.uint8)


def shown_path(path: str | Path) -> str:
    """A path as messages print it: quoted if it holds newlines or other controls, cut if long."""
    text = str(path)
    text = text if text.isprintable() else repr(text)
    return text if len(text) <= 300 else text[:297] + "..."


def read_yaml(path: str | Path, what: str):
    """The data in a YAML file; `what` names the kind of file in errors ("scene file")."""
    path, shown = Path(path), shown_path(path)
    try:
        regular = path.is_file() or not path.exists()  # missing: read_bytes names the error
        raw = path.read_bytes() if regular else None
    except OSError as err:
        raise ValueError(f"{shown}: cannot read {what} ({err.strerror or err})") from None
    except ValueError as err:  # a NUL in the name
        raise ValueError(f"{shown}: cannot read {what} ({err})") from None
    if raw is None:  # a directory, a device or a FIFO (reading one could block forever)
        raise ValueError(f"{shown}: not a {what} (not a regular file)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(
            f"{shown}: not a {what}: byte {err.start} ({raw[err.start]:#04x}) is not UTF-8 text"
        ) from None
    if _flow_depth(raw) > MAX_FLOW_DEPTH:
        raise ValueError(
            f"{shown}: not a {what}: brackets nested more than {MAX_FLOW_DEPTH} levels deep"
        )
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"{shown}: not valid YAML: {yaml_problem(err)}") from None
    except RecursionError:
        raise ValueError(f"{shown}: not a {what}: nested too deeply to read") from None
