"""Reading the simulator's YAML files (scenes, scenarios): safe loading, one-line errors.

Every failure is a ValueError whose one-line message starts with the file's path: unreadable or
not a regular file (checked before it is read), larger than `MAX_BYTES`, not UTF-8 text, not
YAML, nested too deeply to parse quickly, or using aliases (`*name`: a few lines of nested
aliases expand to gigabytes). Only PyYAML's safe loader is used, so a file cannot construct
Python objects or run code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from coopuq.io import UnsafeFileError, read_bytes

MAX_BYTES = 1 << 20  # the simulator's files are a few kB; a 50 MB file took minutes to parse


class _NoAliasLoader(yaml.SafeLoader):
    """yaml.safe_load's loader refusing aliases, which expand without bound (billion laughs)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.composer.ComposerError(None, None, "aliases (*name) are not allowed", mark)
        return super().compose_node(parent, index)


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


def _safe_data(text: str):
    """What yaml.safe_load returns, with aliases refused (the safe loader's subclass)."""
    loader = _NoAliasLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def shown_path(path: str | Path) -> str:
    """A path as messages print it: quoted if it holds newlines or other controls, cut if long."""
    text = str(path)
    text = text if text.isprintable() else repr(text)
    return text if len(text) <= 300 else text[:297] + "..."


def read_yaml(path: str | Path, what: str):
    """The data in a YAML file; `what` names the kind of file in errors ("scene file")."""
    path, shown = Path(path), shown_path(path)
    try:  # a directory, a device or a FIFO is refused before it is read (it could block)
        raw = read_bytes(path, MAX_BYTES, what=what)
    except OSError as err:
        raise ValueError(f"{shown}: cannot read {what} ({err.strerror or err})") from None
    except UnsafeFileError as err:
        regular = "regular file" not in str(err)
        reason = f"larger than {MAX_BYTES:,} bytes" if regular else "not a regular file"
        raise ValueError(f"{shown}: not a {what} ({reason})") from None
    except ValueError as err:  # a NUL in the name
        raise ValueError(f"{shown}: cannot read {what} ({err})") from None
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
        return _safe_data(text)
    except yaml.YAMLError as err:
        raise ValueError(f"{shown}: not valid YAML: {yaml_problem(err)}") from None
    except RecursionError:
        raise ValueError(f"{shown}: not a {what}: nested too deeply to read") from None
