"""Drawing primitives of the renderer: colours, where the arena sits in the frame (metres ->
pixels), and each world element (walls, obstacles, pedestrians, LiDAR, goals, robots).

Everything here draws on the supersampled canvas (``FrameLayout.ss`` times the output size);
`coopuq.sim.render` composes a frame from these and adds the text and the legend. Each element
is drawn by one item function (``robot_disk``, ``human_body`` ...) that the legend reuses, so
its swatches look exactly like the frame. World +y points up in the image.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np
from PIL import ImageDraw, ImageFont

from coopuq.sim.render_scene import Scene

Color = tuple[int, int, int]

#: Robot colours by index (cycled): red, blue, orange as in the paper's figures, then more.
ROBOT_COLORS: tuple[Color, ...] = (
    (214, 39, 40),  # red
    (31, 119, 180),  # blue
    (255, 127, 14),  # orange
    (44, 160, 44),  # green
    (148, 103, 189),  # purple
    (140, 86, 75),  # brown
    (227, 119, 194),  # pink
    (23, 190, 207),  # cyan
    (188, 189, 34),  # olive
    (127, 127, 127),  # grey
)

SUPERSAMPLE = 2
MARGIN_COLOR: Color = (255, 255, 255)
FLOOR_COLOR: Color = (243, 241, 234)
WALL_COLOR: Color = (45, 45, 52)
OBSTACLE_FILL: Color = (150, 150, 150)
OBSTACLE_OUTLINE: Color = (80, 80, 80)
HUMAN_OUTLINE: Color = (70, 135, 85)
LEG_COLOR: Color = (50, 50, 55)
HEADING_COLOR: Color = (25, 25, 25)
TEXT_COLOR: Color = (20, 20, 20)
GOAL_DASH_PX = 5.0  # output pixels of each dash of the line to a goal, and of each gap
MIN_LABEL_PX = 12  # text height from 480 px frames up (the default renders: 480 and 640)


def blend(color: Color, other: Color, t: float) -> Color:
    """Mix ``color`` towards ``other`` by ``t`` in [0, 1] (0 keeps ``color``)."""
    r, g, b = (round(a + (o - a) * t) for a, o in zip(color, other, strict=True))
    return r, g, b


# Opaque stand-in for a 30 % green body over the floor: real alpha compositing costs a
# full-frame RGBA pass per frame, and the body only ever covers floor and LiDAR dots.
HUMAN_FILL: Color = blend(FLOOR_COLOR, (60, 170, 90), 0.3)


def robot_color(index: int) -> Color:
    """Colour of robot ``index`` (``ROBOT_COLORS`` cycled)."""
    return ROBOT_COLORS[index % len(ROBOT_COLORS)]


def faded(color: Color) -> Color:
    """The colour of a robot that is done (inactive)."""
    return blend(color, FLOOR_COLOR, 0.45)


def lidar_color(index: int) -> Color:
    return blend(robot_color(index), (255, 255, 255), 0.3)


@lru_cache(maxsize=16)
def text_font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """Pillow's bundled font at ``size`` px (the bitmap default without FreeType)."""
    try:
        return ImageFont.load_default(size=size)
    except (ImportError, OSError, TypeError):  # Pillow built without FreeType
        return ImageFont.load_default()


# ---------------------------------------------------------------------------------------------
# Layout: world metres -> image pixels


@dataclass(frozen=True)
class FrameLayout:
    """Where the arena sits in the output image; ``ss`` scales everything for supersampling."""

    width: int  # output image size in pixels
    height: int
    scale: float  # output pixels per metre
    left: float  # output x of world x = 0
    top: float  # output y of world y = arena height
    arena_height: float
    margin: int
    header: int  # height of the band above the arena: text line, then the top wall
    footer: int  # height of the legend band below the bottom wall (0: no legend)
    wall: float  # wall thickness, drawn outside the floor
    font_px: int
    ss: int = 1

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """World points (..., 2) -> canvas coordinates (..., 2) as (x right, y down)."""
        xy = np.asarray(xy, dtype=np.float64)
        u = (self.left + xy[..., 0] * self.scale) * self.ss
        v = (self.top + (self.arena_height - xy[..., 1]) * self.scale) * self.ss
        return np.stack([u, v], axis=-1)

    def metres(self, length: float) -> float:
        """A world length in canvas pixels."""
        return length * self.scale * self.ss

    def px(self, output_pixels: float) -> int:
        """A line width given in output pixels, in canvas pixels (at least 1)."""
        return max(1, round(output_pixels * self.ss))

    @property
    def legend_top(self) -> float:
        """Output y where the legend band starts: below the floor, its wall and the margin."""
        return self.top + self.arena_height * self.scale + self.margin

    def supersampled(self) -> FrameLayout:
        """The same layout on the ``SUPERSAMPLE`` times larger drawing canvas."""
        return replace(self, ss=SUPERSAMPLE)


def font_size(size_px: int) -> int:
    """Text height in output pixels: 1/40 of the frame, so ``MIN_LABEL_PX`` (12) from the
    default 480 px renders up, never below 8."""
    return max(8, round(size_px / 40))


def frame_layout(width_m: float, height_m: float, size_px: int, footer: int = 0) -> FrameLayout:
    """Fit the arena, the margins, the text band above and ``footer`` output pixels of legend
    below so that the longer image side is ``size_px``."""
    if size_px < 32:
        raise ValueError(f"size_px must be at least 32, got {size_px}")
    margin = max(4, round(size_px * 0.025))
    font_px = font_size(size_px)
    wall = max(2.0, margin / 3)
    header = font_px + 2 * max(3, font_px // 3) + round(wall)
    spare_x, spare_y = 2 * margin, margin + header + footer
    scale = min((size_px - spare_x) / width_m, (size_px - spare_y) / height_m)
    if scale <= 0:
        raise ValueError(f"size_px {size_px} leaves no room for the arena and its text")
    width = min(size_px, round(width_m * scale) + spare_x)
    height = min(size_px, round(height_m * scale) + spare_y)
    # Centre the arena in whatever rounding left over on the non-binding axis.
    left = (width - width_m * scale) / 2
    top = header + (height - spare_y - height_m * scale) / 2
    return FrameLayout(
        width, height, scale, left, top, height_m, margin, header, footer, wall, font_px
    )


# ---------------------------------------------------------------------------------------------
# Item functions: one thing at a canvas point (the frame and the legend both use them)


def disk(draw: ImageDraw.ImageDraw, c: np.ndarray, r: float, **style: Any) -> None:
    """A circle of radius ``r`` canvas pixels centred at canvas point ``c``."""
    draw.ellipse([c[0] - r, c[1] - r, c[0] + r, c[1] + r], **style)


def cross(draw: ImageDraw.ImageDraw, c: np.ndarray, arm: float, **style: Any) -> None:
    """An X-shaped cross with arms of ``arm`` canvas pixels centred at ``c``."""
    draw.line([c[0] - arm, c[1] - arm, c[0] + arm, c[1] + arm], **style)
    draw.line([c[0] - arm, c[1] + arm, c[0] + arm, c[1] - arm], **style)


def dashed_line(
    draw: ImageDraw.ImageDraw, a: np.ndarray, b: np.ndarray, dash: float, **style: Any
) -> None:
    """Dashes of ``dash`` canvas pixels with gaps as long, from ``a`` towards ``b``."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    length = float(np.hypot(*(b - a)))
    if length == 0:
        return
    unit = (b - a) / length
    for start in np.arange(0.0, length, 2 * dash):
        end = min(start + dash, length)
        draw.line([tuple(a + start * unit), tuple(a + end * unit)], **style)


def robot_disk(
    draw: ImageDraw.ImageDraw,
    lay: FrameLayout,
    centre: np.ndarray,
    r: float,
    theta: float,
    color: Color,
    active: bool,
) -> None:
    """A robot of radius ``r`` canvas pixels: filled while active, a faded ring once done,
    with a heading line that starts off-centre so the centre keeps the robot's colour."""
    if active:
        style = {"fill": color, "outline": blend(color, (0, 0, 0), 0.35), "width": lay.px(1)}
        heading = HEADING_COLOR
    else:
        style = {"outline": faded(color), "width": lay.px(2.5)}
        heading = faded(color)
    disk(draw, centre, r, **style)
    direction = np.array([np.cos(theta), -np.sin(theta)])  # canvas y points down
    start, end = centre + 0.4 * r * direction, centre + 1.4 * r * direction
    draw.line([tuple(start), tuple(end)], fill=heading, width=lay.px(2))


def human_body(
    draw: ImageDraw.ImageDraw, lay: FrameLayout, centre: np.ndarray, r: float, legs
) -> None:
    """A pedestrian's light, outlined body disk and its leg circles ((x, y, r) canvas)."""
    disk(draw, centre, r, fill=HUMAN_FILL, outline=HUMAN_OUTLINE, width=lay.px(1))
    for x, y, leg_r in legs:
        disk(draw, np.array([x, y]), leg_r, fill=LEG_COLOR)


def goal_cross(draw: ImageDraw.ImageDraw, lay: FrameLayout, c: np.ndarray, color: Color) -> None:
    cross(draw, c, lay.metres(0.15), fill=color, width=lay.px(2.5))


def goal_line(
    draw: ImageDraw.ImageDraw, lay: FrameLayout, a: np.ndarray, b: np.ndarray, color: Color
) -> None:
    """The straight line to a goal (not a planned path): dashed, lighter than the robot."""
    light = blend(color, FLOOR_COLOR, 0.45)
    dashed_line(draw, a, b, lay.px(GOAL_DASH_PX), fill=light, width=lay.px(1))


def obstacle_polygon(draw: ImageDraw.ImageDraw, lay: FrameLayout, points: list) -> None:
    draw.polygon(points, fill=OBSTACLE_FILL, outline=OBSTACLE_OUTLINE, width=lay.px(1.5))


@lru_cache(maxsize=8)
def _dot_offsets(radius: int) -> np.ndarray:
    """Integer (dx, dy) offsets covering a disk of ``radius`` canvas pixels."""
    d = np.arange(-radius, radius + 1)
    dx, dy = np.meshgrid(d, d)
    keep = dx**2 + dy**2 <= radius**2 + radius  # slightly round, not diamond-shaped
    return np.stack([dx[keep], dy[keep]], axis=-1)


def lidar_dots(draw: ImageDraw.ImageDraw, lay: FrameLayout, pixels: np.ndarray, color) -> None:
    """Small dots at canvas points (K, 2), in one draw.point call (no Python loop)."""
    if len(pixels) == 0:
        return
    offsets = _dot_offsets(lay.px(1.25 * max(1.0, max(lay.width, lay.height) / 640)))
    hits = np.floor(pixels).astype(np.int64)
    # Pillow reads a buffer of C floats (float32, per the ImagePath docs) without building a
    # list; a float64 buffer would be misread.
    flat = (hits[:, None, :] + offsets[None]).reshape(-1).astype(np.float32)
    draw.point(flat, fill=color)


# ---------------------------------------------------------------------------------------------
# Scene elements


def draw_arena(draw: ImageDraw.ImageDraw, lay: FrameLayout, scene: Scene) -> None:
    """Margins around the floor (the canvas starts as floor) and the walls just outside it."""
    (x0, y1), (x1, y0) = lay.to_px(np.array([[0.0, 0.0], [scene.width, scene.height]]))
    wall = lay.px(lay.wall)
    outer = (x0 - wall, y0 - wall, x1 + wall, y1 + wall)
    w, h = draw.im.size
    for box in (
        (0, 0, w, outer[1]),
        (0, outer[3], w, h),
        (0, 0, outer[0], h),
        (outer[2], 0, w, h),
    ):
        draw.rectangle(box, fill=MARGIN_COLOR)
    draw.rectangle(outer, outline=WALL_COLOR, width=wall)


def draw_obstacles(draw: ImageDraw.ImageDraw, lay: FrameLayout, scene: Scene) -> None:
    """Grey filled polygons with a darker outline."""
    for polygon in scene.obstacles:
        if len(polygon) >= 3:
            obstacle_polygon(draw, lay, [tuple(p) for p in lay.to_px(polygon)])


def draw_humans(draw: ImageDraw.ImageDraw, lay: FrameLayout, scene: Scene) -> None:
    centres = lay.to_px(scene.human_pos)
    legs = lay.to_px(scene.legs[..., :2])
    for i, centre in enumerate(centres):
        leg_circles = [(*legs[i, k], lay.metres(scene.legs[i, k, 2])) for k in range(2)]
        human_body(draw, lay, centre, lay.metres(scene.human_radius[i]), leg_circles)


def lidar_hits(scene: Scene, i: int) -> np.ndarray:
    """World points (K, 2) of robot ``i``'s beams that hit something (range < max range)."""
    assert scene.lidar is not None
    angles, ranges, max_range = scene.lidar
    r = ranges[i]
    hit = np.isfinite(r) & (r < max_range)
    x, y, theta = scene.pose[i]
    a = theta + angles[hit]
    return np.stack([x + r[hit] * np.cos(a), y + r[hit] * np.sin(a)], axis=-1)


def draw_lidar(draw: ImageDraw.ImageDraw, lay: FrameLayout, scene: Scene) -> None:
    """LiDAR hits as small dots in a lighter shade of the robot's colour.

    Inactive robots are skipped: their last scan is stale and only clutters the frame.
    """
    for i in np.flatnonzero(scene.active):
        lidar_dots(draw, lay, lay.to_px(lidar_hits(scene, i)), lidar_color(i))


def draw_goals(draw: ImageDraw.ImageDraw, lay: FrameLayout, scene: Scene) -> None:
    """Each robot's goal as a cross, joined to the robot's rim by the dashed straight line."""
    centres = lay.to_px(scene.pose[:, :2])
    goals = lay.to_px(scene.goal)
    for i in range(len(centres)):
        color = robot_color(i) if scene.active[i] else blend(robot_color(i), FLOOR_COLOR, 0.55)
        offset = goals[i] - centres[i]
        distance = float(np.hypot(*offset))
        r = lay.metres(scene.radius[i])
        if distance > r:
            goal_line(draw, lay, centres[i] + offset * (r / distance), goals[i], color)
        goal_cross(draw, lay, goals[i], color)


def draw_robots(draw: ImageDraw.ImageDraw, lay: FrameLayout, scene: Scene) -> None:
    centres = lay.to_px(scene.pose[:, :2])
    for i, centre in enumerate(centres):
        r = lay.metres(scene.radius[i])
        theta = scene.pose[i, 2]
        robot_disk(draw, lay, centre, r, theta, robot_color(i), bool(scene.active[i]))
