"""Pillow renderer for world-state snapshots (docs/world_state.md): frames, PNGs and episodes.

Frames are drawn at ``SUPERSAMPLE`` times the output size and downsampled by block averaging for
anti-aliasing; text is drawn afterwards at the output size so it stays crisp. World +y points
up in the image. Episodes are written as GIF (Pillow) or MP4 (imageio with the optional
``imageio-ffmpeg`` backend, ``pip install coopuq[video]``), always to a temporary name in the
target directory that is renamed once complete.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from coopuq.io import atomic_write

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

_EPISODE_SUFFIXES = (".gif", ".mp4")


def _blend(color: Color, other: Color, t: float) -> Color:
    """Mix ``color`` towards ``other`` by ``t`` in [0, 1] (0 keeps ``color``)."""
    r, g, b = (round(a + (o - a) * t) for a, o in zip(color, other, strict=True))
    return r, g, b


# Opaque stand-in for a 30 % green body over the floor: real alpha compositing costs a
# full-frame RGBA pass per frame, and the body only ever covers floor and LiDAR dots.
HUMAN_FILL: Color = _blend(FLOOR_COLOR, (60, 170, 90), 0.3)


def robot_color(index: int) -> Color:
    """Colour of robot ``index`` (``ROBOT_COLORS`` cycled)."""
    return ROBOT_COLORS[index % len(ROBOT_COLORS)]


# ---------------------------------------------------------------------------------------------
# Snapshot validation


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
class _Scene:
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


def _parse_arena(state: Mapping[str, Any]) -> tuple[float, float]:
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


def _parse(state: Mapping[str, Any], need_lidar: bool) -> _Scene:
    """Check the keys and shapes the renderer needs and gather them into a ``_Scene``."""
    width, height = _parse_arena(state)
    robots = _require(state, "robots", "")
    pose = _array(robots, "pose", "robots", (None, 3))
    n = pose.shape[0]
    humans = _require(state, "humans", "")
    human_pos = _array(humans, "position", "humans", (None, 2))
    m = human_pos.shape[0]
    obstacles = [
        np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in _require(state, "obstacles", "")
    ]
    return _Scene(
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


# ---------------------------------------------------------------------------------------------
# Layout: world metres -> image pixels


@dataclass(frozen=True)
class _Layout:
    """Where the arena sits in the output image; ``ss`` scales everything for supersampling."""

    width: int  # output image size in pixels
    height: int
    scale: float  # output pixels per metre
    left: float  # output x of world x = 0
    top: float  # output y of world y = arena height
    arena_height: float
    margin: int
    header: int  # height of the band above the arena: text line, then the top wall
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

    def supersampled(self) -> _Layout:
        """The same layout on the ``SUPERSAMPLE`` times larger drawing canvas."""
        return replace(self, ss=SUPERSAMPLE)


def _layout(width_m: float, height_m: float, size_px: int) -> _Layout:
    """Fit the arena plus margins and the text band so the longer image side is ``size_px``."""
    if size_px < 32:
        raise ValueError(f"size_px must be at least 32, got {size_px}")
    margin = max(4, round(size_px * 0.025))
    font_px = max(8, round(size_px / 46))
    wall = max(2.0, margin / 3)
    header = font_px + 2 * max(3, font_px // 3) + round(wall)
    spare_x, spare_y = 2 * margin, margin + header
    scale = min((size_px - spare_x) / width_m, (size_px - spare_y) / height_m)
    width = min(size_px, round(width_m * scale) + spare_x)
    height = min(size_px, round(height_m * scale) + spare_y)
    # Centre the arena in whatever rounding left over on the non-binding axis.
    left = (width - width_m * scale) / 2
    top = header + (height - spare_y - height_m * scale) / 2
    return _Layout(width, height, scale, left, top, height_m, margin, header, wall, font_px)


def world_to_pixel(state: Mapping[str, Any], xy: Any, size_px: int = 640) -> np.ndarray:
    """Image coordinates (..., 2) as (row, col) of world points (..., 2) in ``render_frame``.

    Coordinates are continuous: pixel ``[int(row), int(col)]`` contains the point.
    """
    lay = _layout(*_parse_arena(state), size_px)
    uv = lay.to_px(np.asarray(xy, dtype=np.float64))
    return np.ascontiguousarray(uv[..., ::-1])


# ---------------------------------------------------------------------------------------------
# Drawing (all on the supersampled canvas)


def _disk(draw: ImageDraw.ImageDraw, c: np.ndarray, r: float, **style: Any) -> None:
    """A circle of radius ``r`` canvas pixels centred at canvas point ``c``."""
    draw.ellipse([c[0] - r, c[1] - r, c[0] + r, c[1] + r], **style)


def _draw_arena(draw: ImageDraw.ImageDraw, lay: _Layout, scene: _Scene) -> None:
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


def _draw_obstacles(draw: ImageDraw.ImageDraw, lay: _Layout, scene: _Scene) -> None:
    """Grey filled polygons with a darker outline."""
    for polygon in scene.obstacles:
        if len(polygon) < 3:
            continue
        points = [tuple(p) for p in lay.to_px(polygon)]
        draw.polygon(points, fill=OBSTACLE_FILL, outline=OBSTACLE_OUTLINE, width=lay.px(1.5))


def _draw_humans(draw: ImageDraw.ImageDraw, lay: _Layout, scene: _Scene) -> None:
    """Pedestrian body disks (light, outlined) with their two dark leg circles."""
    centres = lay.to_px(scene.human_pos)
    legs = lay.to_px(scene.legs[..., :2])
    for i, centre in enumerate(centres):
        style = {"fill": HUMAN_FILL, "outline": HUMAN_OUTLINE, "width": lay.px(1)}
        _disk(draw, centre, lay.metres(scene.human_radius[i]), **style)
        for k in range(2):
            _disk(draw, legs[i, k], lay.metres(scene.legs[i, k, 2]), fill=LEG_COLOR)


@lru_cache(maxsize=8)
def _dot_offsets(radius: int) -> np.ndarray:
    """Integer (dx, dy) offsets covering a disk of ``radius`` canvas pixels."""
    d = np.arange(-radius, radius + 1)
    dx, dy = np.meshgrid(d, d)
    keep = dx**2 + dy**2 <= radius**2 + radius  # slightly round, not diamond-shaped
    return np.stack([dx[keep], dy[keep]], axis=-1)


def _lidar_hits(scene: _Scene, i: int) -> np.ndarray:
    """World points (K, 2) of robot ``i``'s beams that hit something (range < max range)."""
    assert scene.lidar is not None
    angles, ranges, max_range = scene.lidar
    r = ranges[i]
    hit = np.isfinite(r) & (r < max_range)
    x, y, theta = scene.pose[i]
    a = theta + angles[hit]
    return np.stack([x + r[hit] * np.cos(a), y + r[hit] * np.sin(a)], axis=-1)


def _draw_lidar(draw: ImageDraw.ImageDraw, lay: _Layout, scene: _Scene) -> None:
    """LiDAR hits as small dots in a lighter shade of the robot's colour.

    Inactive robots are skipped: their last scan is stale and only clutters the frame.
    """
    offsets = _dot_offsets(lay.px(1.25 * max(1.0, max(lay.width, lay.height) / 640)))
    for i in np.flatnonzero(scene.active):
        hits = np.floor(lay.to_px(_lidar_hits(scene, i))).astype(np.int64)
        if len(hits) == 0:
            continue
        # One draw.point call with every pixel of every dot keeps this out of a Python loop.
        # Pillow reads a buffer of C floats (float32, per the ImagePath docs) without building
        # a list; a float64 buffer would be misread.
        pixels = (hits[:, None, :] + offsets[None]).reshape(-1).astype(np.float32)
        draw.point(pixels, fill=_blend(robot_color(i), (255, 255, 255), 0.3))


def _draw_cross(draw: ImageDraw.ImageDraw, c: np.ndarray, arm: float, **style: Any) -> None:
    """An X-shaped cross with arms of ``arm`` canvas pixels centred at ``c``."""
    draw.line([c[0] - arm, c[1] - arm, c[0] + arm, c[1] + arm], **style)
    draw.line([c[0] - arm, c[1] + arm, c[0] + arm, c[1] - arm], **style)


def _draw_goals(draw: ImageDraw.ImageDraw, lay: _Layout, scene: _Scene) -> None:
    """Each robot's goal as a cross, joined to the robot's rim by a thin line."""
    centres = lay.to_px(scene.pose[:, :2])
    goals = lay.to_px(scene.goal)
    for i in range(len(centres)):
        color = robot_color(i) if scene.active[i] else _blend(robot_color(i), FLOOR_COLOR, 0.55)
        light = _blend(color, FLOOR_COLOR, 0.45)
        offset = goals[i] - centres[i]
        distance = float(np.hypot(*offset))
        r = lay.metres(scene.radius[i])
        if distance > r:
            rim = centres[i] + offset * (r / distance)
            draw.line([tuple(rim), tuple(goals[i])], fill=light, width=lay.px(1))
        _draw_cross(draw, goals[i], lay.metres(0.15), fill=color, width=lay.px(2.5))


def _draw_robots(draw: ImageDraw.ImageDraw, lay: _Layout, scene: _Scene) -> None:
    """Robot disks (hollow and faded once inactive) with a heading line."""
    centres = lay.to_px(scene.pose[:, :2])
    for i, centre in enumerate(centres):
        r = lay.metres(scene.radius[i])
        color = robot_color(i)
        if scene.active[i]:
            style = {"fill": color, "outline": _blend(color, (0, 0, 0), 0.35), "width": lay.px(1)}
            heading = HEADING_COLOR
        else:
            faded = _blend(color, FLOOR_COLOR, 0.45)
            style = {"outline": faded, "width": lay.px(2.5)}
            heading = faded
        _disk(draw, centre, r, **style)
        # The line starts off-centre so the centre pixel keeps the robot's colour.
        theta = scene.pose[i, 2]
        direction = np.array([np.cos(theta), -np.sin(theta)])  # canvas y points down
        start, end = centre + 0.4 * r * direction, centre + 1.4 * r * direction
        draw.line([tuple(start), tuple(end)], fill=heading, width=lay.px(2))


# ---------------------------------------------------------------------------------------------
# Text (drawn on the output-size image)


@lru_cache(maxsize=16)
def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """Pillow's bundled font at ``size`` px (the bitmap default without FreeType)."""
    try:
        return ImageFont.load_default(size=size)
    except (ImportError, OSError, TypeError):  # Pillow built without FreeType
        return ImageFont.load_default()


def _draw_text(img: Image.Image, lay: _Layout, scene: _Scene, title: str | None) -> None:
    """The time/step/title line above the arena and event labels beside inactive robots."""
    draw = ImageDraw.Draw(img)
    line = f"t = {scene.time:.1f} s   step {scene.step}"
    if title:
        line += f"   {title}"
    draw.text(
        (lay.margin, (lay.header - lay.wall) / 2),
        line,
        fill=TEXT_COLOR,
        font=_font(lay.font_px),
        anchor="lm",
    )
    label_font = _font(max(8, round(lay.font_px * 0.8)))
    centres = lay.to_px(scene.pose[:, :2])
    for i in np.flatnonzero(~scene.active):
        r = lay.metres(scene.radius[i])
        text = scene.event[i] if i < len(scene.event) and scene.event[i] else "inactive"
        color = _blend(robot_color(i), (0, 0, 0), 0.3)
        xy = (centres[i, 0] + 0.8 * r, centres[i, 1] - 0.8 * r)
        draw.text(xy, str(text), fill=color, font=label_font, anchor="lb")


# ---------------------------------------------------------------------------------------------
# Public API


def _downsample(canvas: Image.Image, size: tuple[int, int]) -> Image.Image:
    """Average ``SUPERSAMPLE`` x ``SUPERSAMPLE`` pixel blocks: anti-aliasing at a quarter of
    LANCZOS's cost (which dominated the frame time), then fit the exact output size."""
    small = canvas.reduce(SUPERSAMPLE)
    return small if small.size == size else small.resize(size, Image.Resampling.BILINEAR)


def _render_image(
    state: Mapping[str, Any], size_px: int = 640, show_lidar: bool = True, title: str | None = None
) -> Image.Image:
    """Render one snapshot as an RGB Pillow image."""
    scene = _parse(state, need_lidar=show_lidar)
    out = _layout(scene.width, scene.height, size_px)
    lay = out.supersampled()
    canvas = Image.new("RGB", (out.width * lay.ss, out.height * lay.ss), FLOOR_COLOR)
    draw = ImageDraw.Draw(canvas)
    steps: list[Callable[[ImageDraw.ImageDraw, _Layout, _Scene], None]] = [
        _draw_arena,
        _draw_obstacles,
        _draw_humans,
    ]
    if show_lidar:
        steps.append(_draw_lidar)
    steps += [_draw_goals, _draw_robots]
    for step in steps:
        step(draw, lay, scene)
    img = _downsample(canvas, (out.width, out.height))
    _draw_text(img, out, scene, title)
    return img


def render_frame(
    state: Mapping[str, Any], size_px: int = 640, show_lidar: bool = True, title: str | None = None
) -> np.ndarray:
    """Render a world-state snapshot as an (H, W, 3) uint8 image.

    The longer image side is ``size_px``; the arena keeps its aspect ratio, with a small margin
    and a text line (time, step, ``title``) above it. A missing snapshot key raises KeyError
    naming it; a badly shaped array raises ValueError. ``lidar`` is only needed when
    ``show_lidar`` is true.
    """
    return np.array(_render_image(state, size_px, show_lidar, title))


def _write_atomically(path: Any, write: Callable[[Path], None]) -> Path:
    """Run ``write(tmp)`` on a marked temporary sibling, renamed to ``path`` when it succeeds."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(final, owner="render") as tmp:
        write(tmp)
    return final


def save_png(state: Mapping[str, Any], path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Render ``state`` (``render_frame`` keyword arguments) and write it as a PNG at ``path``."""
    img = _render_image(state, **kwargs)
    return _write_atomically(path, lambda tmp: img.save(tmp, format="PNG"))


def _check_episode_target(path: Path, fps: int) -> str:
    """Validate the episode extension, frame rate and backend; return the lower-case suffix."""
    suffix = path.suffix.lower()
    if suffix not in _EPISODE_SUFFIXES:
        raise ValueError(
            f"unsupported episode extension {path.suffix or '(none)'!r} for {path.name!r}: "
            f"use one of {', '.join(_EPISODE_SUFFIXES)}"
        )
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise RuntimeError(
            "writing .mp4 needs the optional imageio-ffmpeg backend: "
            "pip install coopuq[video] (or save the episode as .gif)"
        )
    return suffix


def _frames(
    first: Image.Image, rest: Sequence[Mapping[str, Any]], kwargs: dict[str, Any]
) -> Iterator[Image.Image]:
    """``first``, then the remaining states rendered lazily, all checked to be ``first``'s size."""
    yield first
    for k, state in enumerate(rest, start=1):
        img = _render_image(state, **kwargs)
        if img.size != first.size:
            raise ValueError(
                f"frame {k} is {img.size[0]}x{img.size[1]} px but frame 0 is "
                f"{first.size[0]}x{first.size[1]}: the arena size changed within the episode"
            )
        yield img


def _write_gif(tmp: Path, frames: Iterator[Image.Image], fps: int) -> None:
    """An animated GIF that loops forever, 1000 / fps ms per frame."""
    first = next(frames)
    first.save(
        tmp,
        format="GIF",
        save_all=True,
        append_images=frames,
        loop=0,
        duration=round(1000 / fps),
    )


def _even(img: Image.Image) -> np.ndarray:
    """The frame padded to even width and height, which yuv420p H.264 requires."""
    w, h = img.size
    if w % 2 == 0 and h % 2 == 0:
        return np.asarray(img)
    padded = Image.new("RGB", (w + w % 2, h + h % 2), MARGIN_COLOR)
    padded.paste(img, (0, 0))
    return np.asarray(padded)


def _write_mp4(tmp: Path, frames: Iterator[Image.Image], fps: int) -> None:
    """An H.264 MP4 through imageio's FFMPEG plugin (needs imageio-ffmpeg)."""
    import imageio.v2 as iio

    with iio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, macro_block_size=1) as writer:
        for img in frames:
            writer.append_data(_even(img))


def save_episode(
    states: Sequence[Mapping[str, Any]],
    path: str | os.PathLike[str],
    fps: int = 10,
    **kwargs: Any,
) -> Path:
    """Render ``states`` and write them as an animation at ``path`` (``.gif`` or ``.mp4``).

    ``kwargs`` go to ``render_frame`` (``size_px``, ``show_lidar``, ``title``). GIFs loop
    forever with 1000 / fps ms per frame (consecutive identical frames are merged by Pillow,
    their durations added). ``.mp4`` needs ``pip install coopuq[video]``; without it this
    raises RuntimeError. Other extensions raise ValueError, as does an empty ``states``.
    The file appears only once complete.
    """
    target = Path(path)
    suffix = _check_episode_target(target, fps)
    if len(states) == 0:
        raise ValueError("save_episode needs at least one state")
    # Rendered before any file exists, so bad kwargs or a bad first state leave nothing behind.
    first = _render_image(states[0], **kwargs)
    writer = _write_gif if suffix == ".gif" else _write_mp4
    frames = _frames(first, states[1:], kwargs)
    return _write_atomically(target, lambda tmp: writer(tmp, frames, fps))
