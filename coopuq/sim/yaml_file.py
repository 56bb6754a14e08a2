"""Reading the simulator's YAML files (scenes, scenarios): safe loading, one-line errors.

Every failure is a ValueError whose one-line message starts with the file's path: unreadable or
not a regular file, not UTF-8 text, not YAML, or nested too deeply to parse. Only
`yaml.safe_load` is used, so a file cannot construct Python objects or run code.
"""

from __future__ import annotations

from pathlib import Path

import yaml


def yaml_problem(err: yaml.YAMLError) -> str:
    """PyYAML's multi-line message as one line: the problem and where it is."""
    problem = getattr(err, "problem", None)
    mark = getattr(err, "problem_mark", None)
    if problem and mark is not None:
        return f"{problem} (line {mark.line + 1}, column {mark.column + 1})"
    return " ".join(str(err).split())


def read_yaml(path: str | Path, what: str):
    """The data in a YAML file; `what` names the kind of file in errors ("scene file")."""
    path = Path(path)
    if path.exists() and not path.is_file():
        raise ValueError(f"{path}: not a {what} (not a regular file)")
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ValueError(f"{path}: cannot read {what} ({err.strerror or err})") from err
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(
            f"{path}: not a {what}: byte {err.start} ({raw[err.start]:#04x}) is not UTF-8 text"
        ) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"{path}: not valid YAML: {yaml_problem(err)}") from None
    except RecursionError:
        raise ValueError(f"{path}: not a {what}: nested too deeply to read") from None
