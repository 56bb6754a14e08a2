"""Pillow renderer for world-state snapshots (docs/world_state.md): frames, PNGs and episodes.

A frame is the arena seen from above (world +y up) with a text line above it (time, step,
title) and, from ``LEGEND_MIN_PX`` up, a legend below it naming every mark: robots and their
heading, robots that are done, pedestrians, goals, the dashed straight line from each robot
to its goal (a direction, not the path it plans), LiDAR returns and obstacles. Shapes are
drawn at ``SUPERSAMPLE`` times the output size (`coopuq.sim.render_draw`) and downsampled by
block averaging for anti-aliasing; text is drawn afterwards at the output size, 1/40 of the
frame high (``MIN_LABEL_PX`` = 12 px at the default 480 px), so it stays crisp. The same
snapshot and arguments give the same pixels. Episodes are written as GIF (Pillow) or MP4
(imageio with the optional ``imageio-ffmpeg`` backend, ``pip install coopuq[video]``),
always to a temporary name in the target directory that is renamed once complete.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from coopuq.io import atomic_write
from coopuq.sim.render_draw import (
    FLOOR_COLOR,
    HEADING_COLOR,
    LEG_COLOR,
    MARGIN_COLOR,
    MIN_LABEL_PX,
    OBSTACLE_FILL,
    OBSTACLE_OUTLINE,
    ROBOT_COLORS,
    SUPERSAMPLE,
    TEXT_COLOR,
    WALL_COLOR,
    FrameLayout,
    blend,
    draw_arena,
    draw_goals,
    draw_humans,
    draw_lidar,
    draw_obstacles,
    draw_robots,
    robot_color,
    text_font,
)
from coopuq.sim.render_legend import (
    LEGEND,
    LEGEND_MIN_PX,
    draw_legend_text,
    draw_swatch,
    fit_frame,
    wants_legend,
)
from coopuq.sim.render_scene import Scene, parse_arena, parse_scene

__all__ = [
    "FLOOR_COLOR",
    "HEADING_COLOR",
    "LEGEND",
    "LEGEND_MIN_PX",
    "LEG_COLOR",
    "MIN_LABEL_PX",
    "OBSTACLE_FILL",
    "OBSTACLE_OUTLINE",
    "ROBOT_COLORS",
    "WALL_COLOR",
    "render_frame",
    "robot_color",
    "save_episode",
    "save_png",
    "world_to_pixel",
]

_EPISODE_SUFFIXES = (".gif", ".mp4")


# ---------------------------------------------------------------------------------------------
# Text (drawn on the output-size image)


def _draw_text(img: Image.Image, lay: FrameLayout, scene: Scene, title: str | None) -> None:
    """The time/step/title line above the arena and event labels beside inactive robots."""
    draw = ImageDraw.Draw(img)
    line = f"t = {scene.time:.1f} s   step {scene.step}"
    if title:
        line += f"   {title}"
    font = text_font(lay.font_px)
    draw.text(
        (lay.margin, (lay.header - lay.wall) / 2), line, fill=TEXT_COLOR, font=font, anchor="lm"
    )
    centres = lay.to_px(scene.pose[:, :2])
    for i in np.flatnonzero(~scene.active):
        r = lay.metres(scene.radius[i])
        text = scene.event[i] if i < len(scene.event) and scene.event[i] else "inactive"
        color = blend(robot_color(i), (0, 0, 0), 0.3)
        xy = (centres[i, 0] + 0.8 * r, centres[i, 1] - 0.8 * r)
        draw.text(xy, str(text), fill=color, font=font, anchor="lb")


# ---------------------------------------------------------------------------------------------
# Frames


def world_to_pixel(
    state: Mapping[str, Any], xy: Any, size_px: int = 640, legend: bool | None = None
) -> np.ndarray:
    """Image coordinates (..., 2) as (row, col) of world points (..., 2) in ``render_frame``
    with the same ``size_px`` and ``legend``.

    Coordinates are continuous: pixel ``[int(row), int(col)]`` contains the point.
    """
    width_m, height_m = parse_arena(state)
    lay, _ = fit_frame(width_m, height_m, size_px, wants_legend(legend, size_px))
    uv = lay.to_px(np.asarray(xy, dtype=np.float64))
    return np.ascontiguousarray(uv[..., ::-1])


def _downsample(canvas: Image.Image, size: tuple[int, int]) -> Image.Image:
    """Average ``SUPERSAMPLE`` x ``SUPERSAMPLE`` pixel blocks: anti-aliasing at a quarter of
    LANCZOS's cost (which dominated the frame time), then fit the exact output size."""
    small = canvas.reduce(SUPERSAMPLE)
    return small if small.size == size else small.resize(size, Image.Resampling.BILINEAR)


def _render_image(
    state: Mapping[str, Any],
    size_px: int = 640,
    show_lidar: bool = True,
    title: str | None = None,
    legend: bool | None = None,
) -> Image.Image:
    """Render one snapshot as an RGB Pillow image."""
    scene = parse_scene(state, need_lidar=show_lidar)
    out, placed = fit_frame(scene.width, scene.height, size_px, wants_legend(legend, size_px))
    if not show_lidar:  # nothing of that mark is drawn: its legend slot stays empty
        placed = [p for p in placed if p.entry.mark != "lidar"]
    lay = out.supersampled()
    canvas = Image.new("RGB", (out.width * lay.ss, out.height * lay.ss), FLOOR_COLOR)
    draw = ImageDraw.Draw(canvas)
    steps: list[Callable[[ImageDraw.ImageDraw, FrameLayout, Scene], None]] = [
        draw_arena,
        draw_obstacles,
        draw_humans,
    ]
    if show_lidar:
        steps.append(draw_lidar)
    steps += [draw_goals, draw_robots]
    for step in steps:
        step(draw, lay, scene)
    for p in placed:
        draw_swatch(draw, lay, p)
    img = _downsample(canvas, (out.width, out.height))
    _draw_text(img, out, scene, title)
    draw_legend_text(img, out, placed)
    return img


def render_frame(
    state: Mapping[str, Any],
    size_px: int = 640,
    show_lidar: bool = True,
    title: str | None = None,
    legend: bool | None = None,
) -> np.ndarray:
    """Render a world-state snapshot as an (H, W, 3) uint8 image.

    The longer image side is ``size_px``; the arena keeps its aspect ratio, with a small margin,
    a text line (time, step, ``title``) above it and the legend below it (``legend``: None
    draws it from ``LEGEND_MIN_PX`` up). A missing snapshot key raises KeyError naming it; a
    badly shaped array raises ValueError. ``lidar`` is only needed when ``show_lidar`` is true.
    """
    return np.array(_render_image(state, size_px, show_lidar, title, legend))


# ---------------------------------------------------------------------------------------------
# Files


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


def has_mp4_backend() -> bool:
    """Whether MP4 can be written: imageio-ffmpeg installed and its ffmpeg binary present
    (the `video` extra). The one check behind every MP4 writer's refusal."""
    try:
        importlib.import_module("imageio_ffmpeg").get_ffmpeg_exe()
    except (ImportError, RuntimeError, OSError):
        return False
    return True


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
    if suffix == ".mp4" and not has_mp4_backend():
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


def write_gif(tmp: Path, frames: Iterator[Image.Image], fps: int) -> None:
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


def write_mp4(tmp: Path, frames: Iterator[Image.Image], fps: int) -> None:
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

    ``kwargs`` go to ``render_frame`` (``size_px``, ``show_lidar``, ``title``, ``legend``).
    GIFs loop forever with 1000 / fps ms per frame (consecutive identical frames are merged by
    Pillow, their durations added). ``.mp4`` needs ``pip install coopuq[video]``; without it this
    raises RuntimeError. Other extensions raise ValueError, as does an empty ``states``.
    The file appears only once complete.
    """
    target = Path(path)
    suffix = _check_episode_target(target, fps)
    if len(states) == 0:
        raise ValueError("save_episode needs at least one state")
    # Rendered before any file exists, so bad kwargs or a bad first state leave nothing behind.
    first = _render_image(states[0], **kwargs)
    writer = write_gif if suffix == ".gif" else write_mp4
    frames = _frames(first, states[1:], kwargs)
    return _write_atomically(target, lambda tmp: writer(tmp, frames, fps))
