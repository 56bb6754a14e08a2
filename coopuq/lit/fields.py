"""Plain values in and out of the typed job configs.

The checks the config dataclasses run in `__post_init__` (each raises a one-line ValueError
naming the option as the user writes it, e.g. `train.max_steps`), and `json_ready`, which
makes metrics safe for strict JSON (NaN and infinities become null).
"""

from __future__ import annotations

import math
from collections.abc import Iterable


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def integer(name: str, value, minimum: int | None = None) -> int:
    """`value` if it is an integer >= `minimum` (when given), else a ValueError naming `name`."""
    if not _is_int(value) or (minimum is not None and value < minimum):
        what = {0: "a non-negative integer", 1: "a positive integer"}.get(
            minimum, "an integer" if minimum is None else f"an integer >= {minimum}"
        )
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return value


def number(name: str, value, minimum: float = 0.0, strict: bool = False) -> float:
    """`value` if it is a finite number >= `minimum` (> when `strict`), else a ValueError."""
    if (
        not _is_number(value)
        or not math.isfinite(value)
        or value < minimum
        or (strict and value == minimum)
    ):
        bound = f"> {minimum:g}" if strict else f">= {minimum:g}"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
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


def json_ready(value):
    """A copy of `value` that strict JSON can hold: non-finite floats become None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value
