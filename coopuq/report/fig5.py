"""The paper's Fig. 5 as an animation: one test episode under two policies, side by side.

Two rows, one per episode (say no cooperation above, CoopUQ below). Each row has a header
(the episode's title, then every robot's outcome so far in the robot's colour, above the
world view they describe), the world as `coopuq.sim.render` draws it (with the time and step,
and from its 480 px default the renderer's key to robots, pedestrians, goals and obstacles),
then the ego robot's forecast and its uncertainty map in the ego frame
(`coopuq.report.fig5_panels`: titles, metre axes, colour bars saying what each map is).
Where the policy predicts, the world view also outlines the ego grid's footprint, so the
panels can be placed in the arena; a key line at the bottom names that outline and gives a
1 m scale bar of the world views. Episodes of different lengths: the shorter one holds its
last frame (its header says so) until the longer one ends, so the animation has
max(T) + 1 frames. Written as GIF (Pillow, every frame on one palette made by
`coopuq.report.gif_palette`) or MP4 (imageio-ffmpeg, ``pip install coopuq[video]``) through
`coopuq.io.atomic_write`; the same input gives the same bytes.

Cost at the default 480 px (12 px text): 1.5x the time and bytes of 360 px (9 px text; a
61-frame GIF of 64 x 64 maps took 1.9 s against 1.25 s a frame and 13.7 against 9.4 MB on the
2-core machine under heavy load; 360 px took about 80 ms a frame there when quiet). Pillow
holds the paletted frames (1526 x 1162, 1.8 MB each) until the GIF is written.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageChops, ImageDraw

from coopuq.checks import describe, integer
from coopuq.geometry import frame_to_world
from coopuq.io import atomic_write
from coopuq.report.fig4_panel import OCCUPANCY_CMAP, UNCERTAINTY_CMAP
from coopuq.report.fig5_episode import EpisodeFrames, outcome, robot_label
from coopuq.report.fig5_panels import (
    MISSING_FILL,
    MISSING_TEXT,
    MapStyle,
    PanelLayout,
    colour_table,
    draw_panel,
    occupancy_style,
    panel_background,
    panel_layout,
    uncertainty_style,
)
from coopuq.report.gif_palette import on_palette, shared_palette
from coopuq.sim.events import EVENTS

# `save_episode`'s writers, so Fig. 5 loops and is encoded as episodes are.
from coopuq.sim.render import (
    has_mp4_backend,
    render_frame,
    world_to_pixel,
    write_gif,
    write_mp4,
)
from coopuq.sim.render_draw import (
    FLOOR_COLOR,
    HEADING_COLOR,
    HUMAN_FILL,
    HUMAN_OUTLINE,
    LEG_COLOR,
    MARGIN_COLOR,
    OBSTACLE_FILL,
    OBSTACLE_OUTLINE,
    TEXT_COLOR,
    WALL_COLOR,
    blend,
    dashed_line,
    faded,
    font_size,
    robot_color,
    text_font,
)

__all__ = ["EpisodeFrames", "Fig5Frames", "Fig5Layout", "fig5_frame", "write_fig5"]

MIN_SIZE_PX = 96
SIZE_PX = 480  # the renderer's size from which its text is 12 px and its key is drawn
SUFFIXES = (".gif", ".mp4")
HELD_NOTE = "episode over: last frame held"
SCALE_BAR_M = 1.0
FOOTPRINT_KEY = "robot {ego}'s grid: the area its two panels show"


# ---------------------------------------------------------------------------------------------
# Layout


def _outcome_cell_px(robots: int, font_px: int) -> int:
    """Width of one outcome column: the longest label any robot can get, plus a gap."""
    font = text_font(font_px)
    widest = max((*EVENTS, "running", "done"), key=len)
    return math.ceil(font.getlength(robot_label(robots - 1, robots - 1, widest))) + font_px


@dataclass(frozen=True)
class Fig5Layout:
    """Where everything sits in a frame (output pixels); both rows are laid out alike."""

    width: int
    height: int
    font_px: int
    margin: int
    line_px: int  # one text line of the row header
    header_lines: int
    note_line: int  # 1 when the held note gets a line of its own (beside the title it would
    # reach past the world column, over the forecast panel), else 0
    row_px: int  # the height of the world view and the panels
    world_px: tuple[tuple[int, int], tuple[int, int]]  # (width, height) of each row's world
    world_column: int  # width of the world column (the wider of the two)
    panel: PanelLayout
    columns: int  # outcome labels per header line, within the world column

    def row_top(self, row: int) -> int:
        return self.margin + row * (self.header_lines * self.line_px + self.row_px + self.margin)

    def content_top(self, row: int) -> int:
        return self.row_top(row) + self.header_lines * self.line_px

    def world_origin(self, row: int) -> tuple[int, int]:
        """Top-left corner of the row's world view, centred in its column and row."""
        w, h = self.world_px[row]
        return (
            self.margin + (self.world_column - w) // 2,
            self.content_top(row) + (self.row_px - h) // 2,
        )

    def panel_left(self, index: int) -> int:
        return (
            self.margin + self.world_column + (index + 1) * self.margin + index * self.panel.width
        )

    def grid_box(self, row: int, index: int) -> tuple[int, int, int, int]:
        """(left, top, right, bottom) of panel ``index``'s grid (0 forecast, 1 uncertainty)."""
        l, t, r, b = self.panel.grid_box
        x, y = self.panel_left(index), self.content_top(row)
        return l + x, t + y, r + x, b + y

    @property
    def key_centre_y(self) -> float:
        """Output y of the key line's centre, below the second row."""
        return self.row_top(2) + self.line_px / 2


def _even(n: int) -> int:
    return n + n % 2  # H.264 (yuv420p) needs even sides; GIFs get the same size


def _layout(episodes: tuple[EpisodeFrames, EpisodeFrames], size_px: int) -> Fig5Layout:
    sizes = []
    for ep in episodes:
        h, w, _ = render_frame(ep.states[0], size_px=size_px, show_lidar=False).shape
        sizes.append((w, h))
    font_px = font_size(size_px)
    margin = max(4, round(size_px * 0.025))
    row_px = max(h for _, h in sizes)
    world_column = max(w for w, _ in sizes)
    panel = panel_layout(row_px, font_px)
    width = margin + world_column + 2 * (margin + panel.width) + margin
    robots = max(ep.robot_count() for ep in episodes)
    columns = max(1, world_column // _outcome_cell_px(robots, font_px))
    font = text_font(font_px)
    widest = max(font.getlength(_held_title(ep.title)) for ep in episodes)
    note_line = int(widest > world_column)
    header_lines = 1 + note_line + math.ceil(robots / columns)
    line_px = round(1.4 * font_px)
    height = margin + 2 * (header_lines * line_px + row_px + margin) + line_px + margin
    return Fig5Layout(
        _even(width), _even(height), font_px, margin, line_px, header_lines, note_line, row_px,
        (sizes[0], sizes[1]), world_column, panel, columns,
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Drawing


def _footprint(img: Image.Image, state: dict, ep: EpisodeFrames, size_px: int) -> None:
    """Dashed outline of the ego grid in the world view, clipped to the arena."""
    pose = np.asarray(state["robots"]["pose"], dtype=np.float64)[ep.ego]
    half = ep.grid_extent_m / 2
    corners = frame_to_world(
        np.array([[half, half], [-half, half], [-half, -half], [half, -half]]), pose
    )
    uv = world_to_pixel(state, corners, size_px)[..., ::-1]  # (col, row) = Pillow's (x, y)
    arena = state["arena"]
    (c0, r1), (c1, r0) = world_to_pixel(
        state, [[0.0, 0.0], [float(arena["width"]), float(arena["height"])]], size_px
    )[..., ::-1]
    line = Image.new("L", img.size, 0)
    draw = ImageDraw.Draw(line)
    for k in range(4):
        dashed_line(draw, uv[k], uv[(k + 1) % 4], max(3.0, size_px / 80), fill=255, width=1)
    clip = Image.new("L", img.size, 0)
    ImageDraw.Draw(clip).rectangle([c0, r0, c1, r1], fill=255)
    color = blend(robot_color(ep.ego), (0, 0, 0), 0.2)
    img.paste(Image.new("RGB", img.size, color), (0, 0), ImageChops.multiply(line, clip))


def _world(ep: EpisodeFrames, index: int, size_px: int, expect: tuple[int, int]) -> Image.Image:
    state = ep.states[index]
    img = Image.fromarray(render_frame(state, size_px=size_px, show_lidar=False))
    if img.size != expect:
        raise ValueError(
            f"{ep.title!r}: state {index} renders {img.size[0]}x{img.size[1]} px but state 0 "
            f"{expect[0]}x{expect[1]}: the arena changed within the episode"
        )
    if ep.has_maps:
        _footprint(img, state, ep, size_px)
    return img


def _held_title(title: str) -> str:
    return f"{title}   ({HELD_NOTE})"


def _header(
    img: Image.Image, lay: Fig5Layout, row: int, ep: EpisodeFrames, index: int, held: bool
) -> None:
    """The row's title line, a note while the episode holds its last frame (beside the
    title, or below it where the two would pass the world column), and each robot's outcome
    so far, in columns above the world view, in the robot's colour."""
    draw = ImageDraw.Draw(img)
    font = text_font(lay.font_px)
    top = lay.row_top(row)
    lines = [ep.title]
    if held and lay.note_line:
        lines.append(f"({HELD_NOTE})")
    elif held:
        lines = [_held_title(ep.title)]
    for k, text in enumerate(lines):
        xy = (lay.margin, top + (k + 0.5) * lay.line_px)
        draw.text(xy, text, fill=TEXT_COLOR, font=font, anchor="lm")
    state = ep.states[index]
    cell = lay.world_column // lay.columns
    first = 1 + lay.note_line
    for i in range(ep.robot_count()):
        line, column = divmod(i, lay.columns)
        xy = (lay.margin + column * cell, top + (first + line + 0.5) * lay.line_px)
        label = robot_label(i, ep.ego, outcome(state, i))
        draw.text(xy, label, fill=blend(robot_color(i), (0, 0, 0), 0.3), font=font, anchor="lm")


def _metre_px(ep: EpisodeFrames, size_px: int) -> float:
    """Output pixels per metre of the episode's world view."""
    (_, c0), (_, c1) = world_to_pixel(ep.states[0], [[0.0, 0.0], [SCALE_BAR_M, 0.0]], size_px)
    return float(c1 - c0) / SCALE_BAR_M


def _key(img: Image.Image, lay: Fig5Layout, ep: EpisodeFrames, size_px: int) -> None:
    """The bottom line: a dashed square naming the ego grid's outline (where a row has maps)
    and a 1 m scale bar at the world views' scale (both rows show the same arena size)."""
    draw = ImageDraw.Draw(img)
    font = text_font(lay.font_px)
    y = lay.key_centre_y
    x = float(lay.margin)
    half = lay.font_px * 0.45
    if ep.has_maps:
        color = blend(robot_color(ep.ego), (0, 0, 0), 0.2)
        corners = [(x, y - half), (x + 2 * half, y - half), (x + 2 * half, y + half), (x, y + half)]
        for k in range(4):
            dashed_line(draw, corners[k], corners[(k + 1) % 4], max(2.0, half / 2), fill=color)
        text = FOOTPRINT_KEY.format(ego=ep.ego)
        x += 2 * half + lay.font_px / 2
        draw.text((x, y), text, fill=TEXT_COLOR, font=font, anchor="lm")
        x += font.getlength(text) + 2.5 * lay.font_px
    bar = _metre_px(ep, size_px) * SCALE_BAR_M
    tick = lay.font_px / 3
    draw.line([(x, y), (x + bar, y)], fill=TEXT_COLOR, width=2)
    for end in (x, x + bar):
        draw.line([(end, y - tick), (end, y + tick)], fill=TEXT_COLOR, width=2)
    label = f"{SCALE_BAR_M:g} m in the world views"
    draw.text((x + bar + lay.font_px / 2, y), label, fill=TEXT_COLOR, font=font, anchor="lm")


class Fig5Frames:
    """Renders Fig. 5's frames for two episodes (the layout and static parts built once)."""

    def __init__(self, left: EpisodeFrames, right: EpisodeFrames, size_px: int = SIZE_PX):
        for name, ep in (("left", left), ("right", right)):
            if not isinstance(ep, EpisodeFrames):
                raise ValueError(f"fig5 {name} must be an EpisodeFrames, got {describe(ep)}")
        integer("fig5 size_px", size_px, MIN_SIZE_PX)
        self.episodes = (left, right)
        self.size_px = size_px
        self.layout = _layout(self.episodes, size_px)
        self.count = max(len(ep.states) for ep in self.episodes)
        peaks = [float(ep.uncertainty.max()) for ep in self.episodes if ep.uncertainty is not None]
        vmax = max([1.0, *peaks])  # eq. 9 maps lie in [0, 1]; a shared scale either way
        self._worlds: dict[int, tuple[int, Image.Image]] = {}
        self._styles = []
        self._backgrounds = []
        for ep in self.episodes:
            styles = (
                occupancy_style(f"robot {ep.ego} forecast, last horizon step"),
                uncertainty_style(f"robot {ep.ego} uncertainty", vmax, ep.uncertainty_label),
            )
            self._styles.append(styles)
            self._backgrounds.append(
                [panel_background(self.layout.panel, s, ep.grid_extent_m) for s in styles]
            )

    def _world(self, row: int, index: int) -> Image.Image:
        """Row ``row``'s world view of state ``index``, kept while an episode holds its last
        frame (it is drawn again only when the state changes)."""
        cached = self._worlds.get(row)
        if cached is None or cached[0] != index:
            ep = self.episodes[row]
            cached = (index, _world(ep, index, self.size_px, self.layout.world_px[row]))
            self._worlds[row] = cached
        return cached[1]

    def __len__(self) -> int:
        return self.count

    def image(self, k: int) -> Image.Image:
        """Frame ``k`` (0 .. len - 1) as an RGB image."""
        if not 0 <= k < self.count:
            raise IndexError(f"fig5 frame {k} out of range 0 .. {self.count - 1}")
        lay = self.layout
        canvas = Image.new("RGB", (lay.width, lay.height), MARGIN_COLOR)
        for row, ep in enumerate(self.episodes):
            index = min(k, len(ep.states) - 1)
            canvas.paste(self._world(row, index), lay.world_origin(row))
            for p, maps in enumerate((ep.forecast, ep.uncertainty)):
                style: MapStyle = self._styles[row][p]
                grid = None if maps is None else maps[index]
                panel = draw_panel(
                    self._backgrounds[row][p], lay.panel, style, grid, robot_color(ep.ego)
                )
                canvas.paste(panel, (lay.panel_left(p), lay.content_top(row)))
            _header(canvas, lay, row, ep, index, held=k >= len(ep.states))
        keyed = next((ep for ep in self.episodes if ep.has_maps), self.episodes[0])
        _key(canvas, lay, keyed, self.size_px)
        return canvas

    def __iter__(self) -> Iterator[Image.Image]:
        return (self.image(k) for k in range(self.count))


def fig5_frame(
    left: EpisodeFrames, right: EpisodeFrames, k: int, size_px: int = SIZE_PX
) -> np.ndarray:
    """Frame ``k`` of Fig. 5 as an (H, W, 3) uint8 array (for key frames and checks)."""
    return np.asarray(Fig5Frames(left, right, size_px).image(k))


# ---------------------------------------------------------------------------------------------
# Files


def _check_target(path: Path, fps: int) -> str:
    """Validate the file name, frame rate and video backend before anything is drawn."""
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(
            f"fig5 path {str(path)!r}: unsupported extension {path.suffix or '(none)'!r}, "
            f"use {' or '.join(SUFFIXES)}"
        )
    integer("fig5 fps", fps, 1)
    if not path.parent.is_dir():
        raise FileNotFoundError(
            f"fig5 path {str(path)!r}: directory {str(path.parent)!r} does not exist"
        )
    if path.is_dir():
        raise IsADirectoryError(f"fig5 path {str(path)!r} is a directory")
    if suffix == ".mp4" and not has_mp4_backend():
        raise ValueError(
            f"fig5 path {str(path)!r}: writing .mp4 needs ffmpeg: pip install coopuq[video] "
            "(or write fig5.gif)"
        )
    return suffix


def _flat_colours(episodes: tuple[EpisodeFrames, ...]) -> list[tuple[int, int, int]]:
    """The colours the frames draw as flat areas or text, kept exact in a GIF's palette."""
    colours = [MARGIN_COLOR, TEXT_COLOR, FLOOR_COLOR, WALL_COLOR, OBSTACLE_FILL]
    colours += [OBSTACLE_OUTLINE, HUMAN_FILL, HUMAN_OUTLINE, LEG_COLOR, HEADING_COLOR]
    colours += [MISSING_FILL, MISSING_TEXT]
    for cmap in (OCCUPANCY_CMAP, UNCERTAINTY_CMAP):  # 32 levels of each map's colour scale
        colours += [tuple(int(v) for v in c) for c in colour_table(cmap)[::8]]
    for i in range(max(ep.robot_count() for ep in episodes)):
        c = robot_color(i)
        colours += [c, faded(c), blend(c, (0, 0, 0), 0.3)]
    return colours


def write_fig5(
    left: EpisodeFrames,
    right: EpisodeFrames,
    path: str | os.PathLike[str],
    fps: int = 10,
    size_px: int = SIZE_PX,
) -> Path:
    """Write Fig. 5 (``left`` episode in the top row, ``right`` below) as ``.gif`` or ``.mp4``.

    ``size_px`` is the longer side of each world view (as in `render_frame`); the panels
    take its height. The GIF loops forever at ``fps`` (1000 / fps ms a frame). The directory
    must exist; the file appears only once complete, and nothing is left behind on an error.
    """
    target = Path(path)
    suffix = _check_target(target, fps)
    frames = Fig5Frames(left, right, size_px)  # bad input fails here, before any file exists
    if suffix == ".gif":
        last = len(frames) - 1
        samples = [frames.image(k) for k in sorted({0, last // 2, last})]
        palette = shared_palette(samples, _flat_colours(frames.episodes))
        images, writer = on_palette(frames, palette), write_gif
    else:
        images, writer = iter(frames), write_mp4
    with atomic_write(target, owner="fig5") as tmp:
        writer(tmp, images, fps)
    return target
