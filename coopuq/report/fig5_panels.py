"""Fig. 5's map panels, drawn with Pillow: one ego-frame grid with its title, metre axes and
colour bar.

A grid is drawn as `fig4_panel` draws it (docs/conventions.md): `grid[row, col]` with columns
along ego +x (forward) to the right and rows along ego +y (left) upwards, i.e. what
`imshow(grid, origin="lower")` shows; the ego robot is a triangle at the centre pointing
forward, in its colour from the world view. Everything that does not change between frames
(title, axes, colour bar) is drawn once into a background that each frame copies, so an
episode of a few hundred frames stays cheap; the cells are scaled up by nearest neighbour so
they stay sharp. Pillow, not matplotlib: the panels must sit pixel-exact beside the world
view of `coopuq.sim.render`, in the same font.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw

from coopuq.report.fig4_panel import OCCUPANCY_CMAP, UNCERTAINTY_CMAP
from coopuq.sim.render_draw import MARGIN_COLOR, TEXT_COLOR, Color, text_font

MISSING_FILL: Color = (236, 236, 236)
MISSING_TEXT: Color = (110, 110, 110)


@dataclass(frozen=True)
class MapStyle:
    """What one kind of panel shows: its colour map, value range and labels."""

    title: str
    cmap: str
    vmax: float  # the colour scale runs from 0 to vmax
    bar_label: str
    missing: str  # drawn instead of the grid when the policy has no such map


def occupancy_style(title: str) -> MapStyle:
    return MapStyle(title, OCCUPANCY_CMAP, 1.0, "P(occupied)", "no forecast")


def uncertainty_style(title: str, vmax: float, meaning: str) -> MapStyle:
    """``meaning``: what the map is (`coopuq.report.fig4_panel.uncertainty_meaning`)."""
    return MapStyle(title, UNCERTAINTY_CMAP, vmax, meaning, "no uncertainty map")


@lru_cache(maxsize=4)
def colour_table(cmap: str) -> np.ndarray:
    """The colour map as a (256, 3) uint8 lookup table."""
    import matplotlib

    rgba = matplotlib.colormaps[cmap](np.linspace(0.0, 1.0, 256))
    return np.round(rgba[:, :3] * 255).astype(np.uint8)


def colourise(grid: np.ndarray, cmap: str, vmax: float) -> np.ndarray:
    """(H, W) values in [0, vmax] -> (H, W, 3) uint8 through the colour map (clipped)."""
    index = np.clip(np.rint(np.asarray(grid, dtype=np.float64) / vmax * 255), 0, 255)
    return colour_table(cmap)[index.astype(np.intp)]


def ego_grid_image(grid: np.ndarray, side_px: int, cmap: str, vmax: float) -> np.ndarray:
    """The grid as a (side_px, side_px, 3) image, forward to the right and left up: row 0 of
    the grid (the ego's right-hand edge) at the bottom, each cell a nearest-neighbour block."""
    h, w = grid.shape
    rows = (np.arange(side_px) * h) // side_px
    cols = (np.arange(side_px) * w) // side_px
    return colourise(grid[::-1], cmap, vmax)[rows][:, cols]


def _tick_label(value: float) -> str:
    return f"{value:.1f}".replace("-0.0", "0.0")


def _rotated_text(img: Image.Image, centre: tuple[float, float], text: str, font_px: int) -> None:
    """``text`` reading bottom to top, centred at ``centre`` (output pixels)."""
    font = text_font(font_px)
    x0, y0, x1, y1 = font.getbbox(text)
    stamp = Image.new("L", (math.ceil(x1 - x0) + 2, math.ceil(y1 - y0) + 2), 0)
    ImageDraw.Draw(stamp).text((1 - x0, 1 - y0), text, fill=255, font=font)
    stamp = stamp.rotate(90, expand=True)
    corner = (round(centre[0] - stamp.width / 2), round(centre[1] - stamp.height / 2))
    img.paste(Image.new("RGB", stamp.size, TEXT_COLOR), corner, stamp)


@dataclass(frozen=True)
class PanelLayout:
    """Where the parts of a panel of ``width`` x ``height`` output pixels sit."""

    width: int
    height: int
    font_px: int
    grid_left: int
    grid_top: int
    grid_side: int
    bar_left: int
    bar_width: int

    @property
    def grid_box(self) -> tuple[int, int, int, int]:
        """(left, top, right, bottom) of the grid square, right and bottom exclusive."""
        g = self.grid_side
        return self.grid_left, self.grid_top, self.grid_left + g, self.grid_top + g


def panel_layout(height: int, font_px: int) -> PanelLayout:
    """Fit title, grid, axes and colour bar into a panel ``height`` output pixels high."""
    font = text_font(font_px)
    pad = max(2, font_px // 3)
    tick = max(2, font_px // 3)
    line = font_px + pad
    label_w = math.ceil(font.getlength(_tick_label(-88.8)))
    grid_top = line + pad
    side = height - grid_top - tick - 2 * line - pad
    if side < 16:
        raise ValueError(f"a map panel {height} px high leaves no room for its grid")
    grid_left = line + label_w + tick + pad
    bar_left = grid_left + side + 2 * pad
    bar_width = max(6, side // 16)
    width = bar_left + bar_width + tick + pad + math.ceil(font.getlength("0.00")) + pad + line
    return PanelLayout(width, height, font_px, grid_left, grid_top, side, bar_left, bar_width)


def _axes(img: Image.Image, lay: PanelLayout, extent_m: float) -> None:
    """Metre ticks at the grid's edges and centre: x forward along the bottom, y left up."""
    draw = ImageDraw.Draw(img)
    font = text_font(lay.font_px)
    tick = max(2, lay.font_px // 3)
    left, top, right, bottom = lay.grid_box
    g = lay.grid_side
    for k, value in enumerate((-extent_m / 2, 0.0, extent_m / 2)):
        offset = min(round(k * g / 2), g - 1)
        x, y = left + offset, bottom - 1 - offset
        draw.line([(x, bottom), (x, bottom + tick)], fill=TEXT_COLOR)
        draw.text((x, bottom + tick), _tick_label(value), fill=TEXT_COLOR, font=font, anchor="mt")
        draw.line([(left - tick - 1, y), (left - 1, y)], fill=TEXT_COLOR)
        draw.text((left - tick - 2, y), _tick_label(value), fill=TEXT_COLOR, font=font, anchor="rm")
    label_y = bottom + tick + lay.font_px + max(2, lay.font_px // 3)
    draw.text(
        ((left + right) / 2, label_y), "x forward [m]", fill=TEXT_COLOR, font=font, anchor="mt"
    )
    _rotated_text(img, (lay.font_px / 2 + 1, (top + bottom) / 2), "y left [m]", lay.font_px)


def _colour_bar(img: Image.Image, lay: PanelLayout, style: MapStyle) -> None:
    """A vertical bar from 0 (bottom) to vmax (top) with three ticks and its label."""
    draw = ImageDraw.Draw(img)
    font = text_font(lay.font_px)
    tick = max(2, lay.font_px // 3)
    _, top, _, bottom = lay.grid_box
    g = lay.grid_side
    values = (np.arange(g)[::-1] + 0.5) / g * style.vmax
    strip = np.repeat(colourise(values[:, None], style.cmap, style.vmax), lay.bar_width, axis=1)
    img.paste(Image.fromarray(strip), (lay.bar_left, top))
    right = lay.bar_left + lay.bar_width
    draw.rectangle([lay.bar_left - 1, top - 1, right, bottom], outline=TEXT_COLOR)
    for k, fraction in enumerate((0.0, 0.5, 1.0)):
        y = bottom - 1 - min(round(k * g / 2), g - 1)
        draw.line([(right, y), (right + tick, y)], fill=TEXT_COLOR)
        label = f"{fraction * style.vmax:.2g}"
        draw.text((right + tick + 2, y), label, fill=TEXT_COLOR, font=font, anchor="lm")
    _rotated_text(
        img, (lay.width - lay.font_px / 2 - 1, (top + bottom) / 2), style.bar_label, lay.font_px
    )


def panel_background(lay: PanelLayout, style: MapStyle, extent_m: float) -> Image.Image:
    """Everything of the panel but the grid: title, axes, colour bar, the grid's frame."""
    img = Image.new("RGB", (lay.width, lay.height), MARGIN_COLOR)
    draw = ImageDraw.Draw(img)
    font = text_font(lay.font_px)
    left, top, right, bottom = lay.grid_box
    draw.text(
        ((left + right) / 2, top - max(2, lay.font_px // 3)),
        style.title,
        fill=TEXT_COLOR,
        font=font,
        anchor="mb",
    )
    draw.rectangle([left - 1, top - 1, right, bottom], outline=TEXT_COLOR)
    _axes(img, lay, extent_m)
    _colour_bar(img, lay, style)
    return img


def _ego_marker(draw: ImageDraw.ImageDraw, lay: PanelLayout, color: Color) -> None:
    """A triangle at the grid centre (the ego robot) pointing forward (+x, right)."""
    left, top, _, _ = lay.grid_box
    cx, cy = left + lay.grid_side / 2, top + lay.grid_side / 2
    s = max(3.0, lay.grid_side / 28)
    points = [(cx + 1.2 * s, cy), (cx - 0.8 * s, cy - 0.9 * s), (cx - 0.8 * s, cy + 0.9 * s)]
    draw.polygon(points, fill=color, outline=(255, 255, 255))


def draw_panel(
    background: Image.Image,
    lay: PanelLayout,
    style: MapStyle,
    grid: np.ndarray | None,
    ego_color: Color,
) -> Image.Image:
    """A copy of ``background`` with ``grid`` (or a note that there is none) and the ego."""
    img = background.copy()
    left, top, right, bottom = lay.grid_box
    draw = ImageDraw.Draw(img)
    if grid is None:
        draw.rectangle([left, top, right - 1, bottom - 1], fill=MISSING_FILL)
        draw.text(
            ((left + right) / 2, (top + bottom) / 2),
            style.missing,
            fill=MISSING_TEXT,
            font=text_font(lay.font_px),
            anchor="mm",
        )
        return img
    pixels = ego_grid_image(grid, lay.grid_side, style.cmap, style.vmax)
    img.paste(Image.fromarray(pixels), (left, top))
    _ego_marker(draw, lay, ego_color)
    return img
