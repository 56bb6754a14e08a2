"""Fig. 5's animation (coopuq.report.fig5) on real world states of a few NavMesh steps."""

from __future__ import annotations

import importlib.util

import matplotlib
import numpy as np
import pytest
from PIL import Image

from coopuq.baselines.navmesh import NavMeshPolicy
from coopuq.geometry import world_to_frame
from coopuq.report.fig5 import EpisodeFrames, Fig5Frames, fig5_frame, write_fig5
from coopuq.report.gif_palette import PaletteMapper, shared_palette
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.render import render_frame, world_to_pixel
from coopuq.sim.scenarios import load_scenario

SIZE = 128  # tiny frames keep this fast; the layout scales with it
EXTENT = 6.4
CELLS = 16


def navmesh_states(steps: int) -> list[dict]:
    """World states of one NavMesh episode cut at ``steps`` steps (all robots time out)."""
    cfg = load_scenario("train", max_steps=steps, num_beams=36, num_pedestrians=[2, 2])
    env = CoopNavEnv(cfg)
    env.reset(seed=3)
    policy = NavMeshPolicy()
    policy.reset(env)
    states = [env.world_state()]
    while env.agents:
        env.step(policy(env))
        states.append(env.world_state())
    return states


@pytest.fixture(scope="module")
def long_states() -> list[dict]:
    return navmesh_states(6)


@pytest.fixture(scope="module")
def short_states(long_states) -> list[dict]:
    return navmesh_states(3)


def maps(count: int, value: float = 0.0) -> np.ndarray:
    return np.full((count, CELLS, CELLS), value, dtype=np.float32)


def plain(states) -> EpisodeFrames:
    return EpisodeFrames("no cooperation", states, None, None, EXTENT)


def with_maps(states, forecast=None, uncertainty=None) -> EpisodeFrames:
    n = len(states)
    forecast = maps(n) if forecast is None else forecast
    uncertainty = maps(n, 0.5) if uncertainty is None else uncertainty
    return EpisodeFrames("CoopUQ", states, forecast, uncertainty, EXTENT)


def world_region(frame: np.ndarray, frames: Fig5Frames, row: int) -> np.ndarray:
    x, y = frames.layout.world_origin(row)
    w, h = frames.layout.world_px[row]
    return frame[y : y + h, x : x + w]


def test_gif_has_one_frame_per_step_of_the_longer_episode_and_the_same_bytes(
    tmp_path, long_states, short_states
):
    assert len(short_states) == 4 and len(long_states) == 7
    left, right = plain(short_states), with_maps(long_states)
    a = write_fig5(left, right, tmp_path / "a.gif", fps=10, size_px=SIZE)
    b = write_fig5(left, right, tmp_path / "b.gif", fps=10, size_px=SIZE)
    assert a.read_bytes() == b.read_bytes()
    frames = Fig5Frames(left, right, SIZE)
    lay = frames.layout
    assert lay.width % 2 == 0 and lay.height % 2 == 0
    # two rows, each at least its world view and header high; world plus two panels wide
    assert lay.height >= 2 * max(h for _, h in lay.world_px)
    assert lay.width >= lay.world_column + 2 * lay.panel.width
    with Image.open(a) as gif:
        assert gif.n_frames == len(long_states) == len(frames)
        assert gif.info["loop"] == 0 and gif.info["duration"] == 100
        for k in range(gif.n_frames):
            gif.seek(k)
            assert gif.size == (lay.width, lay.height)
            decoded = np.asarray(gif.convert("RGB")).astype(int)
            exact = np.asarray(frames.image(k)).astype(int)
            error = np.abs(decoded - exact).sum(axis=-1)
            assert error.mean() < 2.0 and (error == 0).mean() > 0.8, k  # one shared palette
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "b.gif"]


def test_world_view_is_the_renderers_frame_and_the_shorter_episode_holds_its_last(
    long_states, short_states
):
    frames = Fig5Frames(plain(short_states), plain(long_states), SIZE)
    last = len(short_states) - 1
    held = []
    for k in range(len(frames)):
        frame = np.asarray(frames.image(k))
        for row, states in enumerate((short_states, long_states)):
            state = states[min(k, len(states) - 1)]
            expect = render_frame(state, size_px=SIZE, show_lidar=False)
            assert np.array_equal(world_region(frame, frames, row), expect), (k, row)
        if k >= last:
            held.append(frame)
    # while held, only the header's note changes after the last real frame of the short row
    top = frames.layout.content_top(0)
    bottom = frames.layout.content_top(1) - frames.layout.header_lines * frames.layout.line_px
    for frame in held[2:]:
        assert np.array_equal(frame[:bottom], held[1][:bottom])
    assert not np.array_equal(held[0][:top], held[1][:top])  # the note appears


def cell_centre(box, row: int, col: int) -> tuple[int, int]:
    """Pixel (x, y) of grid cell [row, col]'s centre, drawn like imshow(origin="lower")."""
    left, top, right, _ = box
    g = right - left
    return left + int((col + 0.5) * g / CELLS), top + int((CELLS - row - 0.5) * g / CELLS)


def colour_of(cmap: str, value: float) -> np.ndarray:
    return np.round(np.asarray(matplotlib.colormaps[cmap](value)[:3]) * 255)


def test_ego_grids_show_forward_right_left_up_on_shared_colour_scales(long_states):
    n = len(long_states)
    forecast = maps(n)
    forecast[:, CELLS // 2, CELLS - 1] = 1.0  # just ahead of the robot, at the front edge
    forecast[:, CELLS - 1, CELLS // 2] = 0.5  # to its left
    uncertainty = maps(n, 0.25)
    uncertainty[:, 0, 0] = 2.0  # above eq. 9's range: both rows' scale then runs to 2
    top_row = with_maps(long_states, uncertainty=maps(n, 1.0))
    bottom_row = with_maps(long_states, forecast, uncertainty)
    frames = Fig5Frames(top_row, bottom_row, SIZE)
    frame = np.asarray(frames.image(2)).astype(int)
    box = frames.layout.grid_box(1, 0)
    left, top, right, bottom = box
    centre = ((left + right) / 2, (top + bottom) / 2)
    ahead, to_left = (
        cell_centre(box, CELLS // 2, CELLS - 1),
        cell_centre(box, CELLS - 1, CELLS // 2),
    )
    assert ahead[0] > centre[0] + 0.4 * (right - left) and abs(ahead[1] - centre[1]) < 10
    assert to_left[1] < centre[1] - 0.4 * (bottom - top) and abs(to_left[0] - centre[0]) < 10
    assert np.abs(frame[ahead[1], ahead[0]] - colour_of("gray_r", 1.0)).max() <= 1
    assert np.abs(frame[to_left[1], to_left[0]] - colour_of("gray_r", 0.5)).max() <= 1
    behind = cell_centre(box, CELLS // 2, 0)
    assert np.abs(frame[behind[1], behind[0]] - colour_of("gray_r", 0.0)).max() <= 1
    u_box = frames.layout.grid_box(1, 1)
    x, y = cell_centre(u_box, CELLS // 2, 2)
    assert np.abs(frame[y, x] - colour_of("magma", 0.125)).max() <= 1  # 0.25 of 2
    x, y = cell_centre(u_box, 0, 0)
    assert np.abs(frame[y, x] - colour_of("magma", 1.0)).max() <= 1
    x, y = cell_centre(frames.layout.grid_box(0, 1), CELLS // 2, 2)
    assert np.abs(frame[y, x] - colour_of("magma", 0.5)).max() <= 1  # 1.0 of 2


def test_world_view_outlines_the_ego_grid_where_there_are_maps(long_states):
    frames = Fig5Frames(plain(long_states), with_maps(long_states), SIZE)
    k = 4
    frame = np.asarray(frames.image(k))
    state = long_states[k]
    drawn = world_region(frame, frames, 1).astype(int)
    bare = render_frame(state, size_px=SIZE, show_lidar=False).astype(int)
    assert np.array_equal(world_region(frame, frames, 0), bare)  # no maps: no outline
    rows, cols = np.nonzero(np.abs(drawn - bare).sum(axis=-1))
    assert len(rows) > 20
    # changed pixels back to world metres (world_to_pixel is affine), then into the ego frame
    origin, unit = world_to_pixel(state, np.array([[0.0, 0.0], [1.0, 1.0]]), SIZE)
    scale = unit - origin  # (row, col) pixels per metre along world (x, y)
    world = np.stack(
        [(cols + 0.5 - origin[1]) / scale[1], (rows + 0.5 - origin[0]) / scale[0]], axis=-1
    )
    ego = world_to_frame(world, np.asarray(state["robots"]["pose"][0]))
    half_side = np.abs(ego).max(axis=-1)
    tolerance = 1.5 / abs(scale[1])  # a pixel and a half
    assert np.all(np.abs(half_side - EXTENT / 2) < tolerance)
    width, height = state["arena"]["width"], state["arena"]["height"]
    assert np.all((world > -tolerance) & (world < np.array([width, height]) + tolerance))


def test_key_frame_matches_the_animation(long_states, short_states):
    left, right = plain(short_states), with_maps(long_states)
    frames = Fig5Frames(left, right, SIZE)
    assert np.array_equal(fig5_frame(left, right, 5, SIZE), np.asarray(frames.image(5)))
    with pytest.raises(IndexError, match="out of range"):
        frames.image(len(long_states))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"title": ""}, "EpisodeFrames.title"),
        ({"states": []}, "EpisodeFrames.states is empty"),
        ({"ego": 3}, "EpisodeFrames.ego is 3 but the episode has 3 robots"),
        ({"ego": -1}, "EpisodeFrames.ego"),
        ({"grid_extent_m": 0.0}, "EpisodeFrames.grid_extent_m"),
        ({"grid_extent_m": float("nan")}, "EpisodeFrames.grid_extent_m"),
        ({"forecast": maps(6)}, "EpisodeFrames.forecast has 6 frames but states has 7"),
        ({"forecast": maps(7, 1.5)}, r"EpisodeFrames.forecast values must be \[0, 1\]"),
        ({"forecast": np.zeros((7, 4, 5))}, "EpisodeFrames.forecast grids must be square"),
        ({"forecast": np.zeros((7, 4))}, r"EpisodeFrames.forecast must be a \(T\+1, H, W\)"),
        ({"uncertainty": maps(7, -0.1)}, "EpisodeFrames.uncertainty values must be >= 0"),
        ({"uncertainty": maps(7, np.nan)}, "EpisodeFrames.uncertainty has non-finite"),
    ],
)
def test_bad_episode_is_one_clear_line(long_states, change, message):
    fields = {
        "title": "t",
        "states": long_states,
        "forecast": None,
        "uncertainty": None,
        "grid_extent_m": EXTENT,
    }
    with pytest.raises(ValueError, match=message):
        EpisodeFrames(**{**fields, **change})


def test_bad_path_is_a_clear_error_and_leaves_nothing_behind(tmp_path, long_states):
    left, right = plain(long_states), with_maps(long_states)
    missing = tmp_path / "no_such_dir" / "fig5.gif"
    with pytest.raises(FileNotFoundError, match="no_such_dir.*does not exist"):
        write_fig5(left, right, missing, size_px=SIZE)
    with pytest.raises(ValueError, match="unsupported extension '.png'"):
        write_fig5(left, right, tmp_path / "fig5.png", size_px=SIZE)
    with pytest.raises(ValueError, match="fig5 fps must be a positive integer"):
        write_fig5(left, right, tmp_path / "fig5.gif", fps=0, size_px=SIZE)
    with pytest.raises(ValueError, match="fig5 size_px must be an integer >= 96"):
        write_fig5(left, right, tmp_path / "fig5.gif", size_px=40)
    # state 1 is not among the palette's sample frames (0, 3, 6): it fails inside the write
    broken = [long_states[0], {k: v for k, v in long_states[1].items() if k != "robots"}]
    broken += long_states[2:4]
    with pytest.raises(KeyError, match="robots"):
        write_fig5(left, plain(broken), tmp_path / "fig5.gif", size_px=SIZE)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is not None, reason="has ffmpeg")
def test_mp4_without_ffmpeg_says_how_to_get_it(tmp_path, long_states):
    with pytest.raises(ValueError, match=r"pip install coopuq\[video\]"):
        write_fig5(plain(long_states), plain(long_states), tmp_path / "fig5.mp4", size_px=SIZE)
    assert list(tmp_path.iterdir()) == []


def test_palette_keeps_fixed_colours_and_maps_each_colour_to_its_nearest_entry():
    rng = np.random.default_rng(0)
    sample = Image.fromarray(rng.integers(0, 256, (40, 50, 3), dtype=np.uint8))
    fixed = [(255, 255, 255), (20, 20, 20), (255, 255, 255), (214, 39, 40)]
    palette = shared_palette([sample], fixed, frequent=8)
    assert palette.shape == (256, 3)
    assert palette[:3].tolist() == [[255, 255, 255], [20, 20, 20], [214, 39, 40]]
    frame = np.concatenate([rng.integers(0, 256, (30, 50, 3)), np.full((1, 50, 3), 255)])
    mapped = PaletteMapper(palette)(Image.fromarray(frame.astype(np.uint8)))
    assert mapped.mode == "P"
    brute = ((frame[:, :, None, :] - palette[None, None].astype(int)) ** 2).sum(-1).argmin(-1)
    assert np.array_equal(np.asarray(mapped), brute)  # first entry on ties, like argmin
    assert np.asarray(mapped.convert("RGB"))[-1].tolist() == [[255, 255, 255]] * 50


def test_default_frames_have_12_px_text_and_the_renderers_key(long_states):
    from coopuq.report.fig5 import SIZE_PX
    from coopuq.sim.render_legend import LEGEND_MIN_PX

    frames = Fig5Frames(plain(long_states), with_maps(long_states))
    assert frames.size_px == SIZE_PX >= LEGEND_MIN_PX  # the world views carry their key
    assert frames.layout.font_px >= 12 and frames.layout.panel.font_px >= 12


def test_outcomes_stay_above_the_world_view_and_the_key_line_has_a_1_m_bar(long_states):
    frames = Fig5Frames(plain(long_states), with_maps(long_states), SIZE)
    lay = frames.layout
    frame = np.asarray(frames.image(3)).astype(int)
    ink = np.abs(frame - 255).sum(axis=-1) > 0
    right_of_world = lay.margin + lay.world_column + 1
    for row in (0, 1):  # the outcome lines (after the title line): nothing over the panels
        top = lay.row_top(row) + lay.line_px
        assert not ink[top : lay.content_top(row), right_of_world:].any(), row
    # the key line's scale bar: a horizontal run as long as 1 m of the world view
    origin, unit = world_to_pixel(long_states[0], np.array([[0.0, 0.0], [1.0, 0.0]]), SIZE)
    metre = unit[1] - origin[1]
    y = round(lay.key_centre_y)
    runs = np.flatnonzero(np.diff(np.concatenate([[0], ink[y].astype(int), [0]])))
    lengths = runs[1::2] - runs[::2]
    assert np.any(np.abs(lengths - metre) <= 2), (lengths, metre)
    assert lay.key_centre_y + lay.line_px / 2 <= lay.height


def test_each_uncertainty_bar_says_what_its_map_is(long_states):
    from coopuq.report.fig4_panel import FUSED_UNCERTAINTY, OWN_UNCERTAINTY
    from coopuq.report.fig5_sweep import uncertainty_label

    assert uncertainty_label(("cmarl_uncertainty", "none")) == OWN_UNCERTAINTY
    assert uncertainty_label(("coopuq", "early")) == FUSED_UNCERTAINTY
    assert uncertainty_label(("coopuq", "late")) == FUSED_UNCERTAINTY
    own = with_maps(long_states)
    assert own.uncertainty_label == OWN_UNCERTAINTY  # the default
    fused = EpisodeFrames(
        "CoopUQ", long_states, own.forecast, own.uncertainty, EXTENT,
        uncertainty_label=FUSED_UNCERTAINTY,
    )  # fmt: skip
    a = np.asarray(Fig5Frames(own, own, SIZE).image(0)).astype(int)
    b = np.asarray(Fig5Frames(own, fused, SIZE).image(0)).astype(int)
    rows, cols = np.nonzero(np.abs(a - b).sum(axis=-1))
    lay = Fig5Frames(own, own, SIZE).layout
    _, _, grid_right, _ = lay.grid_box(1, 1)
    # only the bottom row's uncertainty bar label differs: right of its bar, within the row
    assert rows.min() >= lay.content_top(1) and cols.min() > grid_right + lay.panel.bar_width
    with pytest.raises(ValueError, match="EpisodeFrames.uncertainty_label must be"):
        EpisodeFrames("x", long_states, None, None, EXTENT, uncertainty_label=" ")
