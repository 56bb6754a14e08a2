"""Ground-truth occupancy of a simulated world in any ego frame (docs/conventions.md, 'Labels').

A cell is occupied when a shape dilated by half a cell contains the cell's centre: solid convex
obstacles, the arena's border walls as lines, and circles (pedestrians' legs, other robots).
Shapes are filled row by row in closed form (numba), touching only the rows they cover.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from coopuq.data.schema import EpisodeData
from coopuq.grid import GRID_RESOLUTION, GRID_SIZE, _check_grid


@numba.njit(cache=True)
def _fill_row(out: np.ndarray, r: int, lo: float, hi: float, res: float) -> None:
    """Set the cells of row r of out (S, S) whose centre x lies in [lo, hi] to 1."""
    size = out.shape[1]
    half = size // 2
    c_lo = max(math.ceil(lo / res + half - 0.5), 0.0)
    c_hi = min(math.floor(hi / res + half - 0.5), size - 1.0)
    for c in range(int(c_lo), int(c_hi) + 1):
        out[r, c] = 1.0


@numba.njit(cache=True)
def _row_range(y0: float, y1: float, res: float, size: int) -> tuple[int, int]:
    """Rows whose centre y may lie in [y0, y1], clipped to the grid (one row of slack each side;
    callers test exactly). Empty when first > last."""
    half = size // 2
    first = max(math.floor(y0 / res + half - 0.5), 0.0)
    last = min(math.ceil(y1 / res + half - 0.5), size - 1.0)
    return int(first), int(last)


@numba.njit(cache=True)
def _capsule_rows(
    ax: float,
    ay: float,
    bx: float,
    by: float,
    d: float,
    res: float,
    rows: tuple[int, int],
    lo_row: np.ndarray,
    hi_row: np.ndarray,
) -> None:
    """Widen [lo_row[r], hi_row[r]], shape (S,), for each row r in rows (first, last) by the x
    for which (x, y_r), y_r the row's centre, lies within d of the ego-frame segment AB.

    The capsule is the union of the disks of radius d at A and B and the rectangle swept by
    AB along its normal; being convex, it meets the line in the hull of the pieces' intervals.
    With w = x - ax and wy = y_r - ay the rectangle is 0 <= ex w + ey wy <= |AB|^2 (along) and
    |ex wy - ey w| <= d |AB| (across): both are intervals in w whose ends move linearly in wy.
    """
    half = lo_row.shape[0] // 2
    ex, ey = bx - ax, by - ay
    l2 = ex * ex + ey * ey
    if ex != 0.0:
        along_slope, along_width = -ey / ex, l2 / ex
    if ey != 0.0:
        across_slope, across_half = ex / ey, d * math.sqrt(l2) / abs(ey)
    for r in range(rows[0], rows[1] + 1):
        y = (r - half + 0.5) * res
        lo, hi = lo_row[r], hi_row[r]
        for px, py in ((ax, ay), (bx, by)):
            h2 = d * d - (y - py) * (y - py)
            if h2 >= 0.0:
                h = math.sqrt(h2)
                lo, hi = min(lo, px - h), max(hi, px + h)
        wy = y - ay
        w_lo, w_hi = -math.inf, math.inf
        if ex != 0.0:
            w = along_slope * wy
            w_lo, w_hi = min(w, w + along_width), max(w, w + along_width)
        elif not (0.0 <= ey * wy <= l2):
            w_lo = math.inf  # beside the (vertical) segment's ends, and l2 == 0
        if ey != 0.0:
            w = across_slope * wy
            w_lo, w_hi = max(w_lo, w - across_half), min(w_hi, w + across_half)
        elif not (abs(ex * wy) <= d * abs(ex)):
            w_lo = math.inf  # too far from the (horizontal) segment's line
        if w_lo <= w_hi:
            lo, hi = min(lo, ax + w_lo), max(hi, ax + w_hi)
        lo_row[r], hi_row[r] = lo, hi


@numba.njit(cache=True)
def _draw_static(
    pose: np.ndarray,
    vertices: np.ndarray,
    shape_start: np.ndarray,
    closed: np.ndarray,
    bound: np.ndarray,
    res: float,
    grid: np.ndarray,
    ego: np.ndarray,
    lo_row: np.ndarray,
    hi_row: np.ndarray,
) -> None:
    """Draw the walls and obstacles (see _ground_truth_kernel) seen from pose (3,) into grid
    (S, S); ego (V, 2), lo_row and hi_row (S,) are scratch."""
    size = grid.shape[0]
    d = 0.5 * res
    extent = 0.5 * size * res + d
    px, py = pose[0], pose[1]
    cs, sn = math.cos(pose[2]), math.sin(pose[2])
    for i in range(shape_start.shape[0] - 1):
        bx, by = bound[i, 0] - px, bound[i, 1] - py
        reach = extent + bound[i, 2]
        if abs(cs * bx + sn * by) > reach or abs(-sn * bx + cs * by) > reach:
            continue
        v0, v1 = shape_start[i], shape_start[i + 1]
        y_min, y_max = math.inf, -math.inf
        for j in range(v0, v1):
            wx, wy = vertices[j, 0] - px, vertices[j, 1] - py
            ego[j, 0] = cs * wx + sn * wy
            ego[j, 1] = -sn * wx + cs * wy
            y_min, y_max = min(y_min, ego[j, 1]), max(y_max, ego[j, 1])
        r_first, r_last = _row_range(y_min - d, y_max + d, res, size)
        if r_first > r_last:
            continue
        for r in range(r_first, r_last + 1):  # (numba's slice assignment is slow)
            lo_row[r], hi_row[r] = math.inf, -math.inf
        # A convex polygon's dilated row chord is the hull of its edges' capsule chords.
        n_edges = v1 - v0 if closed[i] else v1 - v0 - 1
        for e in range(n_edges):
            a, b = v0 + e, v0 + (e + 1) % (v1 - v0)
            ay, by = ego[a, 1], ego[b, 1]
            rows = _row_range(min(ay, by) - d, max(ay, by) + d, res, size)
            _capsule_rows(ego[a, 0], ay, ego[b, 0], by, d, res, rows, lo_row, hi_row)
        for r in range(r_first, r_last + 1):
            if lo_row[r] <= hi_row[r]:
                _fill_row(grid, r, lo_row[r], hi_row[r], res)


@numba.njit(cache=True)
def _ground_truth_kernel(
    poses: np.ndarray,
    vertices: np.ndarray,
    shape_start: np.ndarray,
    closed: np.ndarray,
    bound: np.ndarray,
    circles: np.ndarray,
    circle_start: np.ndarray,
    res: float,
    out: np.ndarray,
) -> int:
    """Rasterise static shapes and circles into out (F, S, S) float32, zero on entry.

    poses (F, 3) ego world poses; vertices (V, 2) world; shape i owns vertices
    shape_start[i]:shape_start[i + 1], a closed convex polygon when closed[i] else one
    segment; bound (n, 3) world bounding circle of each shape; circles (C, 3) world x, y, r,
    frame f owning circles circle_start[f]:circle_start[f + 1]. Returns 0, or 1 for a
    non-finite pose, 2 for a negative radius.
    """
    n_frames, size = out.shape[0], out.shape[1]
    d = 0.5 * res
    ego = np.empty_like(vertices)
    lo_row, hi_row = np.empty(size), np.empty(size)
    flat = out.reshape(n_frames, size * size)
    for f in range(n_frames):
        pose = poses[f]
        if not (np.isfinite(pose[0]) and np.isfinite(pose[1]) and np.isfinite(pose[2])):
            return 1
        # The frames of a window share the ego pose: draw the static world once for them.
        prev = poses[f - 1]
        if f > 0 and pose[0] == prev[0] and pose[1] == prev[1] and pose[2] == prev[2]:
            for i in range(size * size):  # (numba's slice assignment is slow)
                flat[f, i] = flat[f - 1, i]
        else:
            _draw_static(
                pose, vertices, shape_start, closed, bound, res, out[f], ego, lo_row, hi_row
            )
    for f in range(n_frames):
        pose = poses[f]
        grid = out[f]
        px, py = pose[0], pose[1]
        cs, sn = math.cos(pose[2]), math.sin(pose[2])
        for j in range(circle_start[f], circle_start[f + 1]):
            cx, cy, rad = circles[j, 0], circles[j, 1], circles[j, 2]
            if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(rad)):
                continue  # padding
            if rad < 0.0:
                return 2
            wx, wy = cx - px, cy - py
            ex, ey = cs * wx + sn * wy, -sn * wx + cs * wy
            reach = rad + d
            r_first, r_last = _row_range(ey - reach, ey + reach, res, size)
            for r in range(r_first, r_last + 1):
                dy = (r - size // 2 + 0.5) * res - ey
                h2 = reach * reach - dy * dy
                if h2 >= 0.0:
                    h = math.sqrt(h2)
                    _fill_row(grid, r, ex - h, ex + h, res)
    return 0


def _convex_vertices(poly: np.ndarray, i: int) -> np.ndarray:
    """Validate obstacle i, (K, 2) with K >= 3, convex in either orientation; a repeated closing
    vertex is dropped. Returns (K', 2) float64."""
    v = np.asarray(poly, dtype=np.float64)
    if v.ndim == 2 and v.shape[0] > 1 and v.shape[1] == 2 and np.array_equal(v[0], v[-1]):
        v = v[:-1]
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3 or not np.isfinite(v).all():
        raise ValueError(f"obstacles[{i}] must be finite with shape (K >= 3, 2), got {v.shape}")
    e = np.roll(v, -1, axis=0) - v
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    turns = np.arctan2(cross, np.einsum("ij,ij->i", e, np.roll(e, -1, axis=0)))
    tol = 1e-9 * float(np.abs(cross).max() + 1e-300)
    # One sign of turn throughout and one full turn in total (no star polygons).
    if (
        not ((cross >= -tol).all() or (cross <= tol).all())
        or abs(abs(turns.sum()) - 2 * np.pi) > 1e-6
    ):
        raise ValueError(f"obstacles[{i}] must be a convex polygon")
    return v


class GroundTruthRasterizer:
    """True occupancy of a simulated world in any ego frame (docs/conventions.md, 'Labels').

    A cell is occupied when a shape dilated by half a cell contains the cell's centre, i.e.
    distance(centre, shape) <= resolution / 2, for: the solid convex obstacle polygons (inside
    counts, distance 0), the four arena walls (the border segments of [0, W] x [0, H], as
    lines) and the circles given per frame (pedestrian legs, other robots' disks, as solid
    disks). Outside the arena and away from walls is free; occluded regions are included.
    Cells whose centre is within rounding of a dilated boundary may go either way; with
    axis-aligned geometry on multiples of the resolution and poses on cell corners, cell
    centres sit exactly at distance resolution / 2 and rounding decides.

    Algorithm: every shape is rasterised row by row. The dilated segment ("capsule") meets a
    row's centre line in one interval, found in closed form; a convex polygon's dilated row
    interval is the hull of its edges' intervals; a circle's is a chord. Only the rows a shape
    spans are visited, and shapes whose bounding circle misses the grid are skipped. Consecutive
    frames with the same ego pose (a window's frames, all in the frame of its current time)
    draw the walls and obstacles once and copy them.
    """

    def __init__(
        self,
        width: float,
        height: float,
        obstacles: Sequence[np.ndarray],
        size: int = GRID_SIZE,
        resolution: float = GRID_RESOLUTION,
    ) -> None:
        self.size, self.resolution = _check_grid(size, resolution)
        w, h = float(width), float(height)
        if not (math.isfinite(w) and math.isfinite(h) and w > 0.0 and h > 0.0):
            raise ValueError(f"width and height must be finite and > 0, got {width}, {height}")
        self.width, self.height = w, h
        corners = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
        walls = [corners[[k, (k + 1) % 4]] for k in range(4)]
        polys = [_convex_vertices(p, i) for i, p in enumerate(obstacles)]
        shapes = walls + polys
        self._vertices = np.ascontiguousarray(np.concatenate(shapes))
        self._shape_start = np.cumsum([0] + [len(s) for s in shapes]).astype(np.int64)
        self._closed = np.array([False] * 4 + [True] * len(polys))
        centres = np.array([s.mean(axis=0) for s in shapes])
        radii = [np.linalg.norm(s - c, axis=1).max() for s, c in zip(shapes, centres, strict=True)]
        self._bound = np.ascontiguousarray(np.column_stack([centres, radii]))

    def __call__(
        self, ego_poses: np.ndarray, circles: Sequence[np.ndarray] | np.ndarray
    ) -> np.ndarray:
        """Ground-truth grids in the frames of world poses (F, 3) → (F, size, size) float32.

        circles: a list of F arrays (C_f, 3) of world x, y, r (legs and other robots at that
        frame) or one (F, C, 3) array; rows with a non-finite entry are padding and ignored.
        """
        poses = np.ascontiguousarray(ego_poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"ego_poses must have shape (F, 3), got {poses.shape}")
        n_frames = poses.shape[0]
        if isinstance(circles, np.ndarray) and circles.ndim == 3:
            if circles.shape[0] != n_frames or circles.shape[2] != 3:
                raise ValueError(
                    f"circles must have shape (F={n_frames}, C, 3), got {circles.shape}"
                )
            flat = np.ascontiguousarray(circles.reshape(-1, 3), dtype=np.float64)
            start = np.arange(n_frames + 1, dtype=np.int64) * circles.shape[1]
        else:
            if len(circles) != n_frames:
                raise ValueError(f"circles must hold F={n_frames} arrays, got {len(circles)}")
            parts = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in circles]
            flat = np.concatenate(parts) if parts else np.zeros((0, 3))
            start = np.cumsum([0] + [len(c) for c in parts]).astype(np.int64)
        out = np.zeros((n_frames, self.size, self.size), dtype=np.float32)
        code = _ground_truth_kernel(
            poses,
            self._vertices,
            self._shape_start,
            self._closed,
            self._bound,
            flat,
            start,
            self.resolution,
            out,
        )
        if code == 1:
            raise ValueError("ego_poses must be finite")
        if code == 2:
            raise ValueError("circles must have radius >= 0")
        return out


def ground_truth_for_episode(
    ep: EpisodeData,
    robot: int,
    t_frames: Sequence[int] | np.ndarray,
    ref_pose: np.ndarray | None = None,
    rasterizer: GroundTruthRasterizer | None = None,
) -> np.ndarray:
    """Ground truth of robot `robot` at steps t_frames (F,) of a simulated episode →
    (F, size, size) float32.

    The ego frame is ref_pose ((3,) or (F, 3); default the robot's pose at each step); the
    circles are the pedestrians' legs and the other active robots' disks at each step.
    """
    if ep.world is None:
        raise ValueError("ground truth needs the world state; real recordings have none")
    world = ep.world
    if rasterizer is None:
        rasterizer = GroundTruthRasterizer(world.width, world.height, world.obstacles)
    t = np.asarray(t_frames, dtype=np.int64).reshape(-1)
    if ref_pose is None:
        poses = ep.poses[t, robot]
    else:
        poses = np.broadcast_to(np.asarray(ref_pose, dtype=np.float64), (len(t), 3))
    circles = []
    for step in t:
        others = np.flatnonzero(ep.active[step]) != robot
        circles.append(
            np.concatenate([world.human_legs[step].reshape(-1, 3), ep.robot_disks(step)[others]])
        )
    return rasterizer(poses, circles)
