"""Value checks every config, scene and action validation shares, and plain values out.

- `real_number`, `is_count`, `describe`: which values count as numbers (bools and text do not),
  and how a bad value is quoted in a one-line message (scenes, scenarios, actions).
- `integer`, `number`, `choice`, `flag`: the checks the job config dataclasses run in
  `__post_init__`; each raises a one-line ValueError naming the option as the user writes it
  (e.g. `train.max_steps`).
- `plain_name`: a config value that becomes a file or directory name (a method, a scenario)
  must be letters, digits, `_` and `-`: no `/`, `..`, absolute path or empty name.
- `tuples_from_lists`: a frozen config's list fields as tuples (what OmegaConf builds them as).
- `json_ready`: metrics made safe for strict JSON (NaN and infinities become null).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterable

import numpy as np


def real_number(value) -> float | None:
    """The value as a float if it is a real number, else None.

    Bools (YAML's yes/no) and text are not numbers here, and neither is an integer beyond the
    float range; inf and NaN are returned as they are, for the caller to judge.
    """
    if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(
        value, (bool, np.bool_)
    ):
        return None
    try:
        return float(value)
    except OverflowError:
        return None


def is_count(value) -> bool:
    """An integer (not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def describe(value, limit: int = 60) -> str:
    """A short one-line rendering of a bad value (arrays by shape and dtype)."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} and dtype {value.dtype}"
    try:
        text = " ".join(repr(value).split())
    except Exception:  # noqa: BLE001 - a broken __repr__ must not hide the real error
        text = f"a {type(value).__name__}"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value) -> bool:
    """An int or float (not a bool) that a float can hold (10**400 cannot)."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return False
    try:
        float(value)
    except OverflowError:
        return False
    return True


def integer(name: str, value, minimum: int | None = None, maximum: int | None = None) -> int:
    """`value` if it is an integer >= `minimum` and <= `maximum` (when given), else a
    ValueError naming `name` (the upper bounds are documented in coopuq.limits)."""
    if not _is_int(value) or (minimum is not None and value < minimum):
        what = {0: "a non-negative integer", 1: "a positive integer"}.get(
            minimum, "an integer" if minimum is None else f"an integer >= {minimum}"
        )
        raise ValueError(f"{name} must be {what}, got {describe(value)}")
    if maximum is not None and value > maximum:
        raise ValueError(
            f"{name} must be at most {maximum:,} (coopuq.limits), got {describe(value)}"
        )
    return value


PLAIN_NAME = re.compile(r"[A-Za-z0-9_-]+")


def plain_name(name: str, value) -> str:
    """`value` if it is a plain name (letters, digits, `_`, `-`; at most 64 characters), else a
    ValueError naming `name`: such values become parts of file paths."""
    if not isinstance(value, str) or len(value) > 64 or not PLAIN_NAME.fullmatch(value):
        raise ValueError(
            f"{name} must be a plain name (letters, digits, _ and -, at most 64 characters; "
            f"no '/', '..' or empty name), got {describe(value)}"
        )
    return value


def number(
    name: str, value, minimum: float = 0.0, strict: bool = False, maximum: float | None = None
) -> float:
    """`value` if it is a finite number >= `minimum` (> when `strict`) and <= `maximum` (when
    given), else a ValueError."""
    if (
        not _is_number(value)
        or not math.isfinite(value)
        or value < minimum
        or (strict and value == minimum)
    ):
        bound = f"> {minimum:g}" if strict else f">= {minimum:g}"
        raise ValueError(f"{name} must be a finite number {bound}, got {describe(value)}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be at most {maximum:g} (coopuq.limits), got {value!r}")
    return value


def choice(name: str, value, options: Iterable[str]) -> str:
    options = [str(o) for o in options]
    if not isinstance(value, str) or value not in options:
        listed = ", ".join(options[:-1]) + " or " + options[-1] if len(options) > 1 else options[0]
        raise ValueError(f"{name} must be {listed}, got {value!r}")
    return value


def flag(name: str, value) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return value


def _tuple(value):
    return tuple(_tuple(v) for v in value) if isinstance(value, list) else value


def tuples_from_lists(config) -> None:
    """Replace, in place, every list-valued field of the frozen dataclass `config` by a tuple
    (nested lists too). Call it first in `__post_init__` of a config with `tuple` fields:
    `OmegaConf.to_object` builds those as lists, and a frozen config holds tuples, so that it
    hashes and compares equal to the same config written in code."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if isinstance(value, list):
            object.__setattr__(config, f.name, _tuple(value))


def json_ready(value):
    """A copy of `value` that strict JSON can hold: non-finite floats become None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value
