"""What scene, scenario and action validation share: which values count as numbers, and how a
bad value is quoted in a one-line error message."""

from __future__ import annotations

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
