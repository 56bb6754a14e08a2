"""The world-state snapshot as the renderer reads it (docs/world_state.md): checked arrays.

A missing key raises KeyError naming its dotted path (``robots.pose``); a badly shaped array
raises ValueError naming it and the expected shape.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


def _dotted(where: str, key: str) -> str:
    """The key path as written in docs/world_state.md, e.g. ``robots.pose``."""
    return f"{where}.{key}" if where else key


def _require(mapping: Mapping[str, Any], key: str, where: str) -> Any:
    """``mapping[key]``, or a KeyError naming the dotted key path."""
    if not isinstance(mapping, Mapping):
        raise ValueError(f"world state: {where or 'state'!r} must be a mapping")
    if key not in mapping:
        raise KeyError(f"world state is missing {_dotted(where, key)!r}")
    return mapping[key]


def _array(
    mapping: Mapping[str, Any], key: str, where: str, shape: tuple[int | None, ...]
) -> np.ndarray:
    """Fetch a float array and check its shape (``None`` = any length; empty input is fine)."""
    value = np.asarray(_require(mapping, key, where), dtype=np.float64)
    empty = tuple(0 if s is None else s for s in shape)
    if value.size == 0 and 0 in empty:
        return value.reshape(empty)
    ok = value.ndim == len(shape) and all(
        s is None or s == v for s, v in zip(shape, value.shape, strict=True)
    )
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(
            f"world state {_dotted(where, key)!r} has shape {value.shape}, expected {want}"
        )
    return value


@dataclass(frozen=True)
class Scene:
    """The parts of a snapshot the renderer uses, as checked numpy arrays."""

    time: float
    step: int
    width: float
    height: float
    obstacles: list[np.ndarray]
    pose: np.ndarray  # (N, 3)
    radius: np.ndarray  # (N,)
    goal: np.ndarray  # (N, 2)
    active: np.ndarray  # (N,) bool
    event: list[str | None]
    human_pos: np.ndarray  # (M, 2)
    human_radius: np.ndarray  # (M,)
    legs: np.ndarray  # (M, 2, 3)
    lidar: tuple[np.ndarray, np.ndarray, float] | None  # angles (B,), ranges (N, B), max_range


def parse_arena(state: Mapping[str, Any]) -> tuple[float, float]:
    """Arena width and height, both positive."""
    arena = _require(state, "arena", "")
    width = float(_require(arena, "width", "arena"))
    height = float(_require(arena, "height", "arena"))
    if not (width > 0 and height > 0):
        raise ValueError(f"world state arena must have positive size, got {width} x {height}")
    return width, height


def _parse_lidar(state: Mapping[str, Any], n: int) -> tuple[np.ndarray, np.ndarray, float]:
    """LiDAR beam angles, per-robot ranges and the max range."""
    lidar = _require(state, "lidar", "")
    angles = _array(lidar, "angles", "lidar", (None,))
    ranges = _array(lidar, "ranges", "lidar", (n, angles.shape[0]))
    return angles, ranges, float(_require(lidar, "max_range", "lidar"))


def parse_scene(state: Mapping[str, Any], need_lidar: bool) -> Scene:
    """Check the keys and shapes the renderer needs and gather them into a ``Scene``."""
    width, height = parse_arena(state)
    robots = _require(state, "robots", "")
    pose = _array(robots, "pose", "robots", (None, 3))
    n = pose.shape[0]
    humans = _require(state, "humans", "")
    human_pos = _array(humans, "position", "humans", (None, 2))
    m = human_pos.shape[0]
    obstacles = [
        np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in _require(state, "obstacles", "")
    ]
    return Scene(
        time=float(_require(state, "time", "")),
        step=int(_require(state, "step", "")),
        width=width,
        height=height,
        obstacles=obstacles,
        pose=pose,
        radius=_array(robots, "radius", "robots", (n,)),
        goal=_array(robots, "goal", "robots", (n, 2)),
        active=np.asarray(_require(robots, "active", "robots"), dtype=bool).reshape(n),
        event=list(_require(robots, "event", "robots")),
        human_pos=human_pos,
        human_radius=_array(humans, "radius", "humans", (m,)),
        legs=_array(humans, "legs", "humans", (m, 2, 3)),
        lidar=_parse_lidar(state, n) if need_lidar else None,
    )
