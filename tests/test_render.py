"""Tests for coopuq.sim.render on hand-built world-state snapshots (docs/world_state.md)."""

from __future__ import annotations

import copy
import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from coopuq.sim.render import (
    FLOOR_COLOR,
    LEG_COLOR,
    LEGEND,
    LEGEND_MIN_PX,
    MIN_LABEL_PX,
    OBSTACLE_FILL,
    ROBOT_COLORS,
    WALL_COLOR,
    render_frame,
    save_episode,
    save_png,
    world_to_pixel,
)
from coopuq.sim.render_draw import HUMAN_FILL, blend, font_size

SIZE = 320  # small frames keep the suite fast; layout and colours do not depend on it
TOL = 8  # per-channel tolerance for LANCZOS ringing near edges
MAX_RANGE = 7.0
N_BEAMS = 8


def make_state(**robot_overrides: Any) -> dict[str, Any]:
    """A 10 x 8 arena, one 2 m square obstacle, two robots, one pedestrian, 8 LiDAR beams.

    Robot 0 (red) sits low at (2, 2) facing +y; robot 1 (blue) sits high at (8, 6.8) facing -x.
    Robot 0 has hits on the top wall, the left wall and at (2 - 0.5 sqrt2, 2 + 0.5 sqrt2).
    """
    angles = -np.pi + np.arange(N_BEAMS) * 2 * np.pi / N_BEAMS
    ranges = np.full((2, N_BEAMS), MAX_RANGE, dtype=np.float32)
    ranges[0, 4] = 6.0  # robot-frame 0 = world +y: the top wall at (2, 8)
    ranges[0, 6] = 2.0  # robot-frame +pi/2 = world -x: the left wall at (0, 2)
    ranges[0, 5] = 1.0  # robot-frame +pi/4 = world 3pi/4: a hit in open floor
    robots = {
        "names": ["robot_0", "robot_1"],
        "pose": np.array([[2.0, 2.0, np.pi / 2], [8.0, 6.8, np.pi]]),
        "velocity": np.zeros((2, 2)),
        "radius": np.array([0.2, 0.2]),
        "goal": np.array([[8.5, 1.0], [1.5, 6.8]]),
        "active": np.array([True, True]),
        "event": [None, None],
    }
    robots.update(robot_overrides)
    return {
        "time": 1.5,
        "step": 15,
        "arena": {"width": 10.0, "height": 8.0},
        "obstacles": [np.array([[4.0, 3.0], [6.0, 3.0], [6.0, 5.0], [4.0, 5.0]])],
        "robots": robots,
        "humans": {
            "position": np.array([[7.5, 3.5]]),
            "velocity": np.zeros((1, 2)),
            "radius": np.array([0.35]),
            "legs": np.array([[[7.4, 3.5, 0.08], [7.6, 3.5, 0.08]]]),
            "goal": np.array([[9.0, 1.0]]),
        },
        "lidar": {"angles": angles, "ranges": ranges, "max_range": MAX_RANGE},
    }


def pixel(img: np.ndarray, state: dict[str, Any], xy: tuple[float, float]) -> np.ndarray:
    """The RGB value of the image pixel containing world point ``xy``."""
    row, col = world_to_pixel(state, np.array(xy), SIZE)
    return img[int(row), int(col)].astype(int)


def close_to(value: np.ndarray, color: tuple[int, int, int], tol: int = TOL) -> bool:
    """Whether ``value`` matches ``color`` within ``tol`` per channel."""
    return bool(np.all(np.abs(value - np.array(color)) <= tol))


@pytest.fixture(scope="module")
def state() -> dict[str, Any]:
    return make_state()


@pytest.fixture(scope="module")
def frame(state: dict[str, Any]) -> np.ndarray:
    return render_frame(state, size_px=SIZE, title="test")


def test_frame_is_uint8_rgb_with_longer_side_size_px(frame: np.ndarray) -> None:
    assert frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[1] == SIZE  # the arena is wider than tall
    assert frame.shape[0] < SIZE


def test_tall_arena_makes_a_tall_image() -> None:
    state = make_state()
    state["arena"] = {"width": 8.0, "height": 10.0}
    img = render_frame(state, size_px=SIZE)
    assert img.shape[0] == SIZE
    assert img.shape[1] < SIZE


def test_arena_keeps_its_aspect_ratio(frame: np.ndarray) -> None:
    walls = np.all(np.abs(frame.astype(int) - np.array(WALL_COLOR)) <= 10, axis=-1)
    rows, cols = np.nonzero(walls)
    wall_width = cols.max() - cols.min()
    wall_height = rows.max() - rows.min()
    # The wall band adds the same few pixels to both sides of the 10 x 8 m floor.
    assert wall_width / wall_height == pytest.approx(10.0 / 8.0, rel=0.04)


def test_size_px_scales_the_image(state: dict[str, Any]) -> None:
    for size in (160, 1000):
        img = render_frame(state, size_px=size)
        assert img.shape[1] == size
        corners = world_to_pixel(state, np.array([[0.0, 0.0], [10.0, 8.0]]), size)
        (row_bottom, col_left), (row_top, col_right) = corners
        assert 0 < row_top < row_bottom < img.shape[0]
        assert 0 < col_left < col_right < img.shape[1]
        assert (col_right - col_left) / (row_bottom - row_top) == pytest.approx(10.0 / 8.0)


def test_robot_centres_have_robot_colours(frame: np.ndarray, state: dict[str, Any]) -> None:
    for i, (x, y, _) in enumerate(state["robots"]["pose"]):
        assert close_to(pixel(frame, state, (x, y)), ROBOT_COLORS[i])


def test_obstacle_interior_is_grey(frame: np.ndarray, state: dict[str, Any]) -> None:
    assert close_to(pixel(frame, state, (5.0, 4.0)), OBSTACLE_FILL)


def test_empty_floor_is_background(frame: np.ndarray, state: dict[str, Any]) -> None:
    for xy in [(1.0, 5.0), (9.0, 4.5), (5.0, 7.5)]:
        assert close_to(pixel(frame, state, xy), FLOOR_COLOR, tol=2)


def test_world_y_points_up(frame: np.ndarray) -> None:
    red = np.all(np.abs(frame.astype(int) - np.array(ROBOT_COLORS[0])) <= 4, axis=-1)
    blue = np.all(np.abs(frame.astype(int) - np.array(ROBOT_COLORS[1])) <= 4, axis=-1)
    height = frame.shape[0]
    # Robot 1 and its goal are at y = 6.8 of 8 m (top); robot 0 and its goal at y <= 2.
    assert np.nonzero(blue)[0].max() < 0.3 * height
    assert np.nonzero(red)[0].min() > 0.6 * height


def test_lidar_hit_is_drawn_in_a_red_shade(state: dict[str, Any]) -> None:
    hit = (2.0 - 0.5 * np.sqrt(2.0), 2.0 + 0.5 * np.sqrt(2.0))
    with_lidar = pixel(render_frame(state, size_px=SIZE), state, hit)
    without = pixel(render_frame(state, size_px=SIZE, show_lidar=False), state, hit)
    r, g, b = with_lidar
    assert r > g + 40 and r > b + 40
    assert close_to(without, FLOOR_COLOR, tol=2)


def test_lidar_is_not_needed_without_show_lidar(state: dict[str, Any]) -> None:
    no_lidar = {k: v for k, v in state.items() if k != "lidar"}
    render_frame(no_lidar, size_px=SIZE, show_lidar=False)
    with pytest.raises(KeyError, match="lidar"):
        render_frame(no_lidar, size_px=SIZE)


def test_inactive_robot_is_hollow_and_labelled() -> None:
    done = make_state(active=np.array([False, True]), event=["collision", None])
    img = render_frame(done, size_px=SIZE)
    assert close_to(pixel(img, done, (2.0, 2.0)), FLOOR_COLOR, tol=12)
    other = render_frame(make_state(active=np.array([False, True]), event=["goal", None]), SIZE)
    assert not np.array_equal(img, other)  # only the label text differs


def test_missing_key_is_named(state: dict[str, Any]) -> None:
    broken = copy.deepcopy(state)
    del broken["robots"]["pose"]
    with pytest.raises(KeyError, match="robots.pose"):
        render_frame(broken)


def test_bad_shape_is_named(state: dict[str, Any]) -> None:
    broken = copy.deepcopy(state)
    broken["lidar"]["ranges"] = broken["lidar"]["ranges"][:, :3]
    with pytest.raises(ValueError, match="lidar.ranges"):
        render_frame(broken)


def test_save_png_matches_render_frame(state: dict[str, Any], tmp_path: Path) -> None:
    path = save_png(state, tmp_path / "sub" / "frame.png", size_px=SIZE)
    assert path == tmp_path / "sub" / "frame.png"
    np.testing.assert_array_equal(np.array(Image.open(path)), render_frame(state, SIZE))
    assert sorted(p.name for p in path.parent.iterdir()) == ["frame.png"]


def episode(n: int) -> list[dict[str, Any]]:
    """``n`` states with robot 0 moving right, so no two frames are identical."""
    states = []
    for k in range(n):
        s = make_state()
        s["robots"]["pose"][0, 0] += 0.5 * k
        s["time"], s["step"] = 0.1 * k, k
        states.append(s)
    return states


def test_gif_has_one_frame_per_state(tmp_path: Path) -> None:
    path = save_episode(episode(3), tmp_path / "ep.gif", fps=10, size_px=SIZE)
    expected = render_frame(episode(1)[0], SIZE).shape
    with Image.open(path) as gif:
        assert gif.n_frames == 3
        assert gif.size == (expected[1], expected[0])
        assert gif.info["loop"] == 0
        assert gif.info["duration"] == 100
    assert [p.name for p in tmp_path.iterdir()] == ["ep.gif"]


@pytest.mark.skipif(
    importlib.util.find_spec("imageio_ffmpeg") is not None, reason="imageio-ffmpeg is installed"
)
def test_mp4_without_ffmpeg_asks_for_the_video_extra(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match=r"coopuq\[video\]"):
        save_episode(episode(2), tmp_path / "ep.mp4", size_px=SIZE)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(
    importlib.util.find_spec("imageio_ffmpeg") is None, reason="needs coopuq[video]"
)
def test_mp4_with_ffmpeg_has_one_frame_per_state(tmp_path: Path) -> None:
    import imageio.v2 as iio

    path = save_episode(episode(3), tmp_path / "ep.mp4", size_px=SIZE)
    with iio.get_reader(path) as reader:
        n_frames = sum(1 for _ in reader.iter_data())  # len() is inf for ffmpeg streams
    assert n_frames == 3
    assert [p.name for p in tmp_path.iterdir()] == ["ep.mp4"]


def test_unknown_extension_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.avi"):
        save_episode(episode(2), tmp_path / "ep.avi")
    assert list(tmp_path.iterdir()) == []


def test_empty_episode_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="at least one"):
        save_episode([], tmp_path / "ep.gif")


def test_failed_episode_leaves_no_file(tmp_path: Path) -> None:
    states = episode(3)
    del states[2]["humans"]  # fails while the GIF is being written
    with pytest.raises(KeyError, match="humans"):
        save_episode(states, tmp_path / "ep.gif", size_px=SIZE)
    assert list(tmp_path.iterdir()) == []


def test_failed_episode_keeps_the_previous_file(tmp_path: Path) -> None:
    path = save_episode(episode(2), tmp_path / "ep.gif", size_px=SIZE)
    before = path.read_bytes()
    states = episode(3)
    states[1]["arena"] = {"width": 12.0, "height": 8.0}  # a frame of another size
    with pytest.raises(ValueError, match="frame 1"):
        save_episode(states, path, size_px=SIZE)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["ep.gif"]


# ---------------------------------------------------------------------------------------------
# Legend, label size, goal lines (frames at the episodes job's default size)

DEFAULT = 480  # EpisodesJob's scale.render_size


@pytest.fixture(scope="module")
def legend_frame(state: dict[str, Any]) -> np.ndarray:
    return render_frame(state, size_px=DEFAULT)


def _legend_band(img: np.ndarray, state: dict[str, Any], size: int = DEFAULT) -> np.ndarray:
    """The rows below the arena's bottom wall."""
    bottom_row, _ = world_to_pixel(state, np.array([0.0, 0.0]), size)
    return img[int(bottom_row) + 6 :]


def test_a_legend_below_the_arena_shows_each_mark(
    legend_frame: np.ndarray, state: dict[str, Any]
) -> None:
    assert legend_frame.shape[1] == DEFAULT  # the legend fits without shrinking the arena
    band = _legend_band(legend_frame, state).astype(int)
    for color in (ROBOT_COLORS[0], OBSTACLE_FILL, HUMAN_FILL, LEG_COLOR):
        assert np.any(np.all(np.abs(band - np.array(color)) <= 6, axis=-1)), color
    assert [e.text for e in LEGEND if e.mark == "goal_line"] == [
        "straight line to goal, not the path"
    ]
    # the layout with the legend places world points where render_frame draws them
    for i, (x, y, _) in enumerate(state["robots"]["pose"]):
        row, col = world_to_pixel(state, np.array([x, y]), DEFAULT)
        assert close_to(legend_frame[int(row), int(col)].astype(int), ROBOT_COLORS[i])


def test_the_legend_is_optional_and_off_by_default_on_small_frames(state: dict[str, Any]) -> None:
    assert LEGEND_MIN_PX == DEFAULT
    small = render_frame(state, size_px=SIZE)
    forced = render_frame(state, size_px=SIZE, legend=True)
    assert forced.shape[1] == SIZE and forced.shape[0] > small.shape[0]
    without = render_frame(state, size_px=DEFAULT, legend=False)
    assert without.shape[0] < render_frame(state, size_px=DEFAULT).shape[0]
    np.testing.assert_array_equal(render_frame(state, size_px=SIZE, legend=False), small)


def _row_span(mask: np.ndarray) -> int:
    rows = np.flatnonzero(np.any(mask, axis=1))
    return int(rows.max() - rows.min() + 1)


def test_labels_are_at_least_12_px_at_the_default_size() -> None:
    assert font_size(DEFAULT) >= MIN_LABEL_PX == 12 and font_size(640) == 16
    done = make_state(active=np.array([False, True]), event=["collision", None])
    img = render_frame(done, size_px=DEFAULT, legend=False).astype(int)
    top_row, _ = world_to_pixel(done, np.array([0.0, 8.0]), DEFAULT, legend=False)
    header = img[: int(top_row) - 6]  # above the top wall: "t = 1.5 s   step 15"
    # 12 px type: 12 rows from the top of 't' to the bottom of the digits (10 px type: 10)
    assert _row_span(np.all(header < 90, axis=-1)) >= 11
    # the event label beside robot 0 at (2, 2), in a darker shade of its red
    row, col = (int(v) for v in world_to_pixel(done, np.array([2.0, 2.0]), DEFAULT, False))
    around = img[row - 40 : row, col : col + 100]
    label = np.all(np.abs(around - np.array(blend(ROBOT_COLORS[0], (0, 0, 0), 0.3))) <= 40, axis=-1)
    assert _row_span(label) >= 9  # "collision": 9 rows at 12 px, 8 at 10 or 11 px


def test_goal_lines_are_dashed(state: dict[str, Any]) -> None:
    img = render_frame(state, size_px=DEFAULT, show_lidar=False).astype(int)
    start, goal = state["robots"]["pose"][1, :2], state["robots"]["goal"][1]  # along y = 6.8
    ts = np.linspace(0.15, 0.85, 200)
    on_line = [
        not close_to(pixel_at(img, state, start + t * (goal - start)), FLOOR_COLOR, tol=6)
        for t in ts
    ]
    changes = int(np.sum(np.diff(on_line) != 0))
    assert any(on_line) and changes >= 10  # dash, gap, dash, ...


def pixel_at(img: np.ndarray, state: dict[str, Any], xy: np.ndarray) -> np.ndarray:
    row, col = world_to_pixel(state, np.asarray(xy), DEFAULT)
    return img[int(row), int(col)]


def test_rendering_is_deterministic(state: dict[str, Any], legend_frame: np.ndarray) -> None:
    np.testing.assert_array_equal(render_frame(state, size_px=DEFAULT), legend_frame)
