"""One episode as Fig. 5 draws it (`EpisodeFrames`), checked on construction, and what its
header says about each robot."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopuq.checks import describe, integer, real_number
from coopuq.report.fig4_panel import OWN_UNCERTAINTY
from coopuq.sim.render_scene import parse_scene


def _maps(name: str, value, steps: int, upper: float | None) -> np.ndarray | None:
    """``value`` as a checked (steps, S, S) float array (S x S ego cells), or None."""
    if value is None:
        return None
    field = f"EpisodeFrames.{name}"
    maps = np.asarray(value)
    if maps.dtype.kind not in "fiu" or maps.ndim != 3:
        raise ValueError(f"{field} must be a (T+1, H, W) float array, got {describe(maps)}")
    if maps.shape[0] != steps:
        raise ValueError(
            f"{field} has {maps.shape[0]} frames but states has {steps}: one map per state"
        )
    if maps.shape[1] != maps.shape[2] or maps.shape[1] == 0:
        raise ValueError(f"{field} grids must be square and non-empty, got {maps.shape[1:]}")
    if not np.isfinite(maps).all():
        raise ValueError(f"{field} has non-finite values")
    low, high = float(maps.min()), float(maps.max())
    if low < 0 or (upper is not None and high > upper):
        bounds = "[0, 1]" if upper is not None else ">= 0"
        raise ValueError(f"{field} values must be {bounds}, got {low:g} .. {high:g}")
    return maps


@dataclass
class EpisodeFrames:
    """One episode as Fig. 5 draws it; checked on construction (one line naming the field)."""

    title: str  # e.g. "no cooperation (CMARL with uncertainty)"
    states: list[dict]  # env.world_state() per step (docs/world_state.md), T+1
    forecast: np.ndarray | None  # (T+1, H, W) in [0, 1]: the ego's forecast, last horizon step
    uncertainty: np.ndarray | None  # (T+1, H, W) >= 0: the ego's (fused) uncertainty map
    grid_extent_m: float  # the side of the ego-centred grid in metres
    ego: int = 0  # the robot whose maps are drawn
    # what `uncertainty` is, the label of its colour bar (fig4_panel.uncertainty_meaning)
    uncertainty_label: str = OWN_UNCERTAINTY

    def __post_init__(self) -> None:
        if not isinstance(self.title, str) or not self.title.strip():
            raise ValueError(f"EpisodeFrames.title must be a non-empty string, got {self.title!r}")
        if len(self.states) == 0:
            raise ValueError("EpisodeFrames.states is empty: give at least the reset state")
        robots = parse_scene(self.states[0], need_lidar=False).pose.shape[0]
        integer("EpisodeFrames.ego", self.ego, 0)
        if self.ego >= robots:
            raise ValueError(f"EpisodeFrames.ego is {self.ego} but the episode has {robots} robots")
        extent = real_number(self.grid_extent_m)
        if extent is None or not (math.isfinite(extent) and extent > 0):
            raise ValueError(
                f"EpisodeFrames.grid_extent_m must be a finite number > 0, got "
                f"{describe(self.grid_extent_m)}"
            )
        self.grid_extent_m = extent
        if not isinstance(self.uncertainty_label, str) or not self.uncertainty_label.strip():
            raise ValueError(
                "EpisodeFrames.uncertainty_label must be a non-empty string, got "
                f"{self.uncertainty_label!r}"
            )
        self.forecast = _maps("forecast", self.forecast, len(self.states), 1.0)
        self.uncertainty = _maps("uncertainty", self.uncertainty, len(self.states), None)

    @property
    def has_maps(self) -> bool:
        return self.forecast is not None or self.uncertainty is not None

    def robot_count(self) -> int:
        return len(self.states[0]["robots"]["pose"])


def outcome(state: dict, i: int) -> str:
    """Robot ``i``'s outcome so far: its terminal event, or that it is still running."""
    event = state["robots"]["event"][i]
    if event:
        return str(event)
    return "running" if bool(state["robots"]["active"][i]) else "done"


def robot_label(i: int, ego: int, outcome: str) -> str:
    return f"robot {i}{' (ego)' if i == ego else ''}: {outcome}"
