"""The frame's legend: what each mark means, flowed in rows below the arena.

Each swatch is drawn by the item function that draws the mark in the frame
(`coopuq.sim.render_draw`), so the two look alike; the text is drawn at the output size.
`fit_frame` lays the frame out with room for as many rows as its width needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw

from coopuq.sim.render_draw import (
    TEXT_COLOR,
    FrameLayout,
    cross,
    font_size,
    frame_layout,
    goal_line,
    human_body,
    lidar_color,
    lidar_dots,
    obstacle_polygon,
    robot_color,
    robot_disk,
    text_font,
)

#: Frames from this size up get a legend by default: their text is at least MIN_LABEL_PX high
#: (smaller frames would give the legend's rows a fifth of the frame, in smaller type).
LEGEND_MIN_PX = 480


@dataclass(frozen=True)
class LegendEntry:
    mark: str  # which swatch `draw_swatch` draws
    text: str


LEGEND: tuple[LegendEntry, ...] = (
    LegendEntry("robot", "robot, heading"),
    LegendEntry("done", "robot done"),
    LegendEntry("pedestrian", "pedestrian"),
    LegendEntry("goal", "goal"),
    LegendEntry("goal_line", "straight line to goal, not the path"),
    LegendEntry("lidar", "LiDAR returns"),
    LegendEntry("obstacle", "obstacle"),
)


@dataclass(frozen=True)
class Placed:
    entry: LegendEntry
    x: float  # output x of the swatch's left edge
    y: float  # output y of the row's centre line


def _swatch_px(font_px: int) -> int:
    return round(1.6 * font_px)


def _row_px(font_px: int) -> int:
    return round(1.5 * font_px)


def _footer(rows: int, font_px: int, margin: int) -> int:
    """Output pixels below the bottom margin for ``rows`` legend rows and a bottom pad."""
    return rows * _row_px(font_px) + margin // 2


def _place(lay: FrameLayout) -> tuple[list[Placed], int]:
    """Entries flowed left to right in rows of the frame's width: placements, row count."""
    font = text_font(lay.font_px)
    gap, spacing = round(0.4 * lay.font_px), lay.font_px
    right = lay.width - lay.margin
    x, row, placed = float(lay.margin), 0, []
    for entry in LEGEND:
        width = _swatch_px(lay.font_px) + gap + font.getlength(entry.text)
        if x + width > right and x > lay.margin:
            x, row = float(lay.margin), row + 1
        y = lay.legend_top + (row + 0.5) * _row_px(lay.font_px)
        placed.append(Placed(entry, x, y))
        x += width + spacing
    return placed, row + 1


@lru_cache(maxsize=32)
def fit_frame(
    width_m: float, height_m: float, size_px: int, legend: bool
) -> tuple[FrameLayout, tuple[Placed, ...]]:
    """The frame's layout with room for as many legend rows as its width needs (cached: every
    frame of an episode has the same)."""
    if not legend:
        return frame_layout(width_m, height_m, size_px), ()
    font_px, rows = font_size(size_px), 1
    margin = frame_layout(width_m, height_m, size_px).margin
    while True:  # more rows shrink the arena and the width, so at most len(LEGEND) rounds
        lay = frame_layout(width_m, height_m, size_px, _footer(rows, font_px, margin))
        placed, needed = _place(lay)
        if needed <= rows:
            return lay, tuple(placed)
        rows = needed


def wants_legend(legend: bool | None, size_px: int) -> bool:
    return size_px >= LEGEND_MIN_PX if legend is None else bool(legend)


def draw_swatch(draw: ImageDraw.ImageDraw, lay: FrameLayout, p: Placed) -> None:
    """The entry's mark, drawn by the same item function as in the frame (canvas pixels)."""
    s = lay.font_px * lay.ss
    half = _swatch_px(lay.font_px) * lay.ss / 2
    c = np.array([p.x * lay.ss + half, p.y * lay.ss])
    red = robot_color(0)
    mark = p.entry.mark
    if mark in ("robot", "done"):
        robot_disk(draw, lay, c, 0.4 * s, 0.0, red, active=mark == "robot")
    elif mark == "pedestrian":
        legs = [(c[0] + dx * s, c[1], 0.1 * s) for dx in (-0.17, 0.17)]
        human_body(draw, lay, c, 0.48 * s, legs)
    elif mark == "goal":
        cross(draw, c, 0.35 * s, fill=red, width=lay.px(2.5))
    elif mark == "goal_line":
        goal_line(draw, lay, c - [half, 0], c + [half, 0], red)
    elif mark == "lidar":
        angles = np.linspace(-0.9, 0.9, 5)
        arc = c + 0.6 * s * np.stack([np.sin(angles), np.cos(angles) - 0.7], axis=-1)
        lidar_dots(draw, lay, arc, lidar_color(0))
    elif mark == "obstacle":
        box = c + 0.4 * s * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
        obstacle_polygon(draw, lay, [tuple(q) for q in box])
    else:
        raise ValueError(f"no swatch for legend mark {mark!r}")


def draw_legend_text(img: Image.Image, lay: FrameLayout, placed: list[Placed]) -> None:
    draw = ImageDraw.Draw(img)
    font = text_font(lay.font_px)
    offset = _swatch_px(lay.font_px) + round(0.4 * lay.font_px)
    for p in placed:
        draw.text((p.x + offset, p.y), p.entry.text, fill=TEXT_COLOR, font=font, anchor="lm")
