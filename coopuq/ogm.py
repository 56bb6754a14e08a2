"""Occupancy grids: scans to hit grids, warping grids between frames, ground-truth rasters.

The grid (DESIGN.md): `size` x `size` cells of `resolution` metres centred on the robot, in the
robot's frame. With half = size / 2, `grid[r, c]` covers ego x in [(c - half) res,
(c - half + 1) res) and ego y in [(r - half) res, (r - half + 1) res): columns run along +x
(forward), rows along +y (left). A point's cell is (floor(y / res) + half, floor(x / res) + half),
with the division evaluated as a product with 1 / res (exactly 10 for 0.1 m cells); cell centres
sit at ((c - half + 0.5) res, (r - half + 0.5) res). `point_cells` and `rasterize` evaluate the
same expression, so they agree bit for bit; a point within rounding of a cell border may land in
either cell.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from coopuq.data.schema import EpisodeData

__all__ = [
    "GRID_RESOLUTION",
    "GRID_SIZE",
    "GroundTruthRasterizer",
    "cell_centers",
    "ground_truth_for_episode",
    "point_cells",
    "rasterize",
    "scan_grid",
    "scan_to_points",
    "warp_grid",
]

GRID_SIZE = 64
GRID_RESOLUTION = 0.1


def _check_grid(size: int, resolution: float) -> tuple[int, float]:
    """Validated (size, resolution): size an even int >= 2, resolution finite and > 0."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2 or size % 2:
        raise ValueError(f"size must be an even int >= 2, got {size!r}")
    res = float(resolution)
    if not (math.isfinite(res) and res > 0.0):
        raise ValueError(f"resolution must be finite and > 0, got {resolution!r}")
    return int(size), res


def cell_centers(size: int = GRID_SIZE, resolution: float = GRID_RESOLUTION) -> np.ndarray:
    """Ego-frame centres of the grid's cells, (size, size, 2) float64: [r, c] = (x_c, y_r)."""
    size, res = _check_grid(size, resolution)
    axis = (np.arange(size) - size // 2 + 0.5) * res
    x, y = np.meshgrid(axis, axis)
    return np.stack([x, y], axis=-1)


def point_cells(
    points: np.ndarray, size: int = GRID_SIZE, resolution: float = GRID_RESOLUTION
) -> tuple[np.ndarray, np.ndarray]:
    """Cells of ego-frame points (..., P, 2) → ((..., P, 2) int64 (row, col), (..., P) inside).

    `inside` is False for points off the grid and for non-finite points; their (row, col) is
    (-1, -1), so index only where `inside` holds.
    """
    size, res = _check_grid(size, resolution)
    p = np.asarray(points, dtype=np.float64)
    if p.ndim < 2 or p.shape[-1] != 2:
        raise ValueError(f"points must have shape (..., P, 2), got {p.shape}")
    with np.errstate(invalid="ignore"):
        idx = np.floor(p[..., ::-1] * (1.0 / res)) + size // 2  # (row, col) from (y, x)
        inside = np.all((idx >= 0) & (idx < size), axis=-1)
    cells = np.where(inside[..., None], idx, -1.0).astype(np.int64)
    return cells, inside


@numba.njit(cache=True)
def _rasterize_kernel(
    points: np.ndarray, mask: np.ndarray, use_mask: bool, res: float, out: np.ndarray
) -> None:
    """Set out[n, row, col] = 1 for each point of points (N, P, 2) inside the grid; out is
    (N, S, S) float32 and zero on entry; mask (N, P) is read only when use_mask."""
    size = out.shape[1]
    half = size // 2
    inv = 1.0 / res
    for n in range(points.shape[0]):
        grid = out[n]
        for p in range(points.shape[1]):
            if use_mask and not mask[n, p]:
                continue
            u = math.floor(points[n, p, 0] * inv) + half
            v = math.floor(points[n, p, 1] * inv) + half
            # Written as comparisons that NaN fails, before any int conversion.
            if u >= 0 and u < size and v >= 0 and v < size:
                grid[int(v), int(u)] = 1.0


def rasterize(
    points: np.ndarray,
    size: int = GRID_SIZE,
    resolution: float = GRID_RESOLUTION,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Hit grid of ego-frame points (..., P, 2) → (..., size, size) float32 in {0, 1}.

    A cell is 1 when at least one point lies in it. Points off the grid, non-finite points and
    points whose mask (broadcastable to (..., P)) is False are dropped.
    """
    size, res = _check_grid(size, resolution)
    p = np.asarray(points)
    if p.dtype not in (np.float32, np.float64):
        p = p.astype(np.float64)
    if p.ndim < 2 or p.shape[-1] != 2:
        raise ValueError(f"points must have shape (..., P, 2), got {p.shape}")
    lead, n_points = p.shape[:-2], p.shape[-2]
    flat = np.ascontiguousarray(p.reshape(math.prod(lead), n_points, 2))
    if mask is None:
        m = np.zeros((0, 0), dtype=np.bool_)
    else:
        m = np.ascontiguousarray(np.broadcast_to(np.asarray(mask, dtype=np.bool_), p.shape[:-1]))
        m = m.reshape(flat.shape[:2])
    out = np.zeros((flat.shape[0], size, size), dtype=np.float32)
    _rasterize_kernel(flat, m, mask is not None, res, out)
    return out.reshape(*lead, size, size)


def scan_to_points(
    ranges: np.ndarray, angles: np.ndarray, max_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Scan ranges (..., B) at sensor-frame beam angles (B,) → ((..., B, 2) float64 points,
    (..., B) valid).

    Only real returns become points: a beam is valid when its range is finite, > 0 and below
    max_range (compared in the ranges' dtype, so a float32 scan's no-return value
    float32(max_range) is invalid even when max_range is not a float32 number). Invalid beams'
    points are NaN.
    """
    r = np.asarray(ranges)
    if r.dtype not in (np.float32, np.float64):
        r = r.astype(np.float64)
    a = np.asarray(angles, dtype=np.float64)
    if a.ndim != 1 or r.ndim < 1 or r.shape[-1] != a.shape[0]:
        raise ValueError(f"ranges (..., B) and angles (B,) disagree: {r.shape} vs {a.shape}")
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(r) & (r > 0) & (r < r.dtype.type(max_range))
    rr = np.where(valid, r, np.nan).astype(np.float64)
    points = np.stack([rr * np.cos(a), rr * np.sin(a)], axis=-1)
    return points, valid


def scan_grid(
    ranges: np.ndarray,
    angles: np.ndarray,
    max_range: float,
    size: int = GRID_SIZE,
    resolution: float = GRID_RESOLUTION,
) -> np.ndarray:
    """Own-frame hit grid of scans (..., B) at beam angles (B,) → (..., size, size) float32."""
    points, valid = scan_to_points(ranges, angles, max_range)
    return rasterize(points, size, resolution, mask=valid)


# ----------------------------------------------------------------------------- warping


@numba.njit(cache=True)
def _cell_affine(src: np.ndarray, dst: np.ndarray, res: float, size: int) -> tuple:
    """Γ of eq. 4 from the dst frame to the src frame, in cell units: poses (3,) → (a, b, u0,
    v0) such that the dst cell (r, c) centre sits at u = a c - b r + u0, v = b c + a r + v0 in
    the src grid, where cell (r', c') spans u in [c', c' + 1) and v in [r', r' + 1)."""
    a, b = math.cos(dst[2] - src[2]), math.sin(dst[2] - src[2])
    cs, sn = math.cos(src[2]), math.sin(src[2])
    dx, dy = dst[0] - src[0], dst[1] - src[1]
    ox, oy = cs * dx + sn * dy, -sn * dx + cs * dy  # the dst origin in the src frame
    half = size // 2
    k = half - 0.5  # cell centre (c, r) is at metres ((c - k) res, (r - k) res)
    return a, b, ox / res + half - k * (a - b), oy / res + half - k * (b + a)


@numba.njit(cache=True)
def _warp_kernel(
    grid: np.ndarray,
    src: np.ndarray,
    dst: np.ndarray,
    res: float,
    order: int,
    out: np.ndarray,
    covered: np.ndarray,
) -> None:
    """Resample grid (K, M, S, S) from frames src (K, 3) into frames dst (K, 3): out (same
    shape as grid, zero on entry) and covered (K, S, S)."""
    size = grid.shape[2]
    for k in range(grid.shape[0]):
        a, b, u0, v0 = _cell_affine(src[k], dst[k], res, size)
        g = grid[k]
        o = out[k]
        for r in range(size):
            for c in range(size):
                u = a * c - b * r + u0
                v = b * c + a * r + v0
                if not (u >= 0 and u < size and v >= 0 and v < size):
                    continue
                covered[k, r, c] = True
                if order == 0:
                    ci, ri = int(u), int(v)  # u, v >= 0: truncation is floor
                    for m in range(g.shape[0]):
                        o[m, r, c] = g[m, ri, ci]
                    continue
                # Bilinear on cell centres; neighbours off the grid count as 0.
                # floor(u - 0.5) as a truncation of the positive u + 0.5 (cheaper than floor).
                ci, ri = int(u + 0.5) - 1, int(v + 0.5) - 1
                wc, wr = u - 0.5 - ci, v - 0.5 - ri
                # float32 weights: the grids are float32, and this halves the conversions.
                w00, w01 = np.float32((1.0 - wr) * (1.0 - wc)), np.float32((1.0 - wr) * wc)
                w10, w11 = np.float32(wr * (1.0 - wc)), np.float32(wr * wc)
                if ci >= 0 and ci < size - 1 and ri >= 0 and ri < size - 1:
                    for m in range(g.shape[0]):
                        o[m, r, c] = (
                            w00 * g[m, ri, ci]
                            + w01 * g[m, ri, ci + 1]
                            + w10 * g[m, ri + 1, ci]
                            + w11 * g[m, ri + 1, ci + 1]
                        )
                    continue
                # At the border: drop the taps that fall off the grid.
                w00 *= np.float32(ri >= 0 and ci >= 0)
                w01 *= np.float32(ri >= 0 and ci < size - 1)
                w10 *= np.float32(ri < size - 1 and ci >= 0)
                w11 *= np.float32(ri < size - 1 and ci < size - 1)
                r1, c1 = min(ri + 1, size - 1), min(ci + 1, size - 1)
                ri, ci = max(ri, 0), max(ci, 0)
                for m in range(g.shape[0]):
                    o[m, r, c] = (
                        w00 * g[m, ri, ci]
                        + w01 * g[m, ri, c1]
                        + w10 * g[m, r1, ci]
                        + w11 * g[m, r1, c1]
                    )


def warp_grid(
    grid: np.ndarray,
    src_pose: np.ndarray,
    dst_pose: np.ndarray,
    resolution: float = GRID_RESOLUTION,
    order: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Re-express grids from the frame of world pose src_pose in the frame of dst_pose.

    Late fusion uses it to bring neighbours' forecasts into the ego frame (eq. 5, via Γ of
    eq. 4). Each dst cell centre is mapped into the src frame and the src grid sampled there:
    order=0 takes the src cell containing it, order=1 interpolates bilinearly between src cell
    centres (neighbours off the grid count as 0). `covered` marks the dst cells whose centre
    falls inside the src grid's extent; the others are 0.

    Shapes: grid (..., S, S) with poses (3,) → ((..., S, S) float32, (S, S) bool); with
    batched poses (K, 3) (either or both, broadcast), grid (K, ..., S, S) →
    ((K, ..., S, S) float32, (K, S, S) bool).
    """
    if order not in (0, 1):
        raise ValueError(f"order must be 0 or 1, got {order!r}")
    _, res = _check_grid(2, resolution)
    g = np.asarray(grid)
    src = np.asarray(src_pose, dtype=np.float64)
    dst = np.asarray(dst_pose, dtype=np.float64)
    if g.ndim < 2 or g.shape[-1] != g.shape[-2] or g.shape[-1] % 2:
        raise ValueError(f"grid must have shape (..., S, S) with S even, got {g.shape}")
    if src.shape[-1:] != (3,) or dst.shape[-1:] != (3,) or src.ndim > 2 or dst.ndim > 2:
        raise ValueError(f"poses must have shape (3,) or (K, 3), got {src.shape}, {dst.shape}")
    if not (np.isfinite(src).all() and np.isfinite(dst).all()):
        raise ValueError("poses must be finite")
    size = g.shape[-1]
    batched = src.ndim == 2 or dst.ndim == 2
    if batched:
        k = np.broadcast_shapes(src.shape, dst.shape)[0]
        if g.ndim < 3 or g.shape[0] != k:
            raise ValueError(f"batched poses (K={k}, 3) need grid (K, ..., S, S), got {g.shape}")
        src, dst = np.broadcast_to(src, (k, 3)), np.broadcast_to(dst, (k, 3))
        flat = g.reshape(k, math.prod(g.shape[1:-2]), size, size)
    else:
        src, dst = src[None], dst[None]
        flat = g.reshape(1, math.prod(g.shape[:-2]), size, size)
    flat = np.ascontiguousarray(flat, dtype=np.float32)
    out = np.zeros(flat.shape, dtype=np.float32)
    covered = np.zeros((flat.shape[0], size, size), dtype=np.bool_)
    _warp_kernel(
        flat, np.ascontiguousarray(src), np.ascontiguousarray(dst), res, order, out, covered
    )
    return out.reshape(g.shape), covered if batched else covered[0]


# ----------------------------------------------------------------------------- ground truth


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
    """True occupancy of a simulated world in any ego frame (DESIGN.md 'Ground truth').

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
