"""Occupancy grids: scans to hit grids and warping grids between frames.

The grid (docs/conventions.md): `size` x `size` cells of `resolution` metres centred on the
robot, in the robot's frame. With half = size / 2, `grid[r, c]` covers ego x in [(c - half) res,
(c - half + 1) res) and ego y in [(r - half) res, (r - half + 1) res): columns run along +x
(forward), rows along +y (left). A point's cell is (floor(y / res) + half, floor(x / res) + half),
with the division evaluated as a product with 1 / res (exactly 10 for 0.1 m cells); cell centres
sit at ((c - half + 0.5) res, (r - half + 0.5) res). `point_cells` and `rasterize` evaluate the
same expression, so they agree bit for bit; a point within rounding of a cell border may land in
either cell.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "GRID_RESOLUTION",
    "GRID_SIZE",
    "GroundTruthRasterizer",
    "beam_directions",
    "cell_centers",
    "ground_truth_for_episode",
    "point_cells",
    "rasterize",
    "rasterize_scans",
    "scan_grid",
    "scan_to_points",
    "warp_grid",
]

from coopuq.grid import GRID_RESOLUTION, GRID_SIZE, _check_grid  # noqa: E402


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
def _mark(grid: np.ndarray, x: float, y: float, inv: float) -> None:
    """Set the cell of ego-frame point (x, y) in grid (S, S) to 1 if the point is on it: the one
    cell rule every rasteriser here uses (module docstring)."""
    size = grid.shape[0]
    half = size // 2
    u = math.floor(x * inv) + half
    v = math.floor(y * inv) + half
    # Written as comparisons that NaN fails, before any int conversion.
    if u >= 0 and u < size and v >= 0 and v < size:
        grid[int(v), int(u)] = 1.0


@numba.njit(cache=True)
def _rasterize_kernel(
    points: np.ndarray, mask: np.ndarray, use_mask: bool, res: float, out: np.ndarray
) -> None:
    """Set out[n, row, col] = 1 for each point of points (N, P, 2) inside the grid; out is
    (N, S, S) float32 and zero on entry; mask (N, P) is read only when use_mask."""
    inv = 1.0 / res
    for n in range(points.shape[0]):
        grid = out[n]
        for p in range(points.shape[1]):
            if use_mask and not mask[n, p]:
                continue
            _mark(grid, points[n, p, 0], points[n, p, 1], inv)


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


def beam_directions(angles: np.ndarray) -> np.ndarray:
    """Unit vectors of sensor-frame beam angles (B,) → (B, 2) float64 (cos, sin), the form
    `rasterize_scans` takes (computed once per beam layout, not once per scan)."""
    a = np.asarray(angles, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"angles must have shape (B,), got {a.shape}")
    return np.ascontiguousarray(np.column_stack([np.cos(a), np.sin(a)]))


@numba.njit(cache=True)
def _scan_kernel(ranges, directions, max_range, moves, frames, drop, drop_r2, res, out) -> int:
    """Rasterise scan k of ranges (K, B) into out[frames[k]] (F, S, S), zero on entry, after
    moving its points by moves[k] (x, y, θ) and dropping those closer than sqrt(drop_r2[k]) to
    drop[k] (x, y); max_range is in the ranges' dtype. Returns 0, or 1 for a frame out of
    range, 2 for a negative or NaN drop_r2 (checked before anything is drawn)."""
    for k in range(ranges.shape[0]):
        if not (frames[k] >= 0 and frames[k] < out.shape[0]):
            return 1
        if not drop_r2[k] >= 0.0:
            return 2
    inv = 1.0 / res
    for k in range(ranges.shape[0]):
        c, s = np.cos(moves[k, 2]), np.sin(moves[k, 2])
        ox, oy = moves[k, 0], moves[k, 1]
        mx, my, mr2 = drop[k, 0], drop[k, 1], drop_r2[k]
        grid = out[frames[k]]
        for b in range(ranges.shape[1]):
            r = ranges[k, b]
            if not (r > 0.0 and r < max_range):  # NaN and inf fail too
                continue
            dc, ds = directions[b, 0], directions[b, 1]
            x = r * (dc * c - ds * s) + ox
            y = r * (ds * c + dc * s) + oy
            if (x - mx) ** 2 + (y - my) ** 2 < mr2:
                continue
            _mark(grid, x, y, inv)
    return 0


def _per_scan(value, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    return np.ascontiguousarray(a if a.shape == shape else np.broadcast_to(a, shape))


def rasterize_scans(
    ranges: np.ndarray,
    directions: np.ndarray,
    max_range: float,
    moves: np.ndarray,
    frames: np.ndarray | None = None,
    num_frames: int | None = None,
    drop_centres: np.ndarray | None = None,
    drop_radius: np.ndarray | float = 0.0,
    size: int = GRID_SIZE,
    resolution: float = GRID_RESOLUTION,
) -> np.ndarray:
    """Hit grids of scans moved into one frame → (num_frames, size, size) float32 in {0, 1}.

    Scan k, ranges (K, B) along `directions` (B, 2) (`beam_directions`), was taken by a sensor
    whose pose in the grid's frame is moves[k] = (x, y, θ) (Γ of eq. 4 applied to its points:
    p = (x, y) + R(θ) r d_b). Its valid returns (`scan_to_points`' rule: finite, > 0 and below
    max_range in the ranges' dtype) are moved, those closer than drop_radius[k] (scalar or
    (K,), >= 0; 0 drops none) to drop_centres[k] ((K, 2) or (2,), grid frame) are dropped
    (e.g. points on the ego robot's own body), and the rest marked in grid frames[k] (K,)
    ints in [0, num_frames) (default: scan k in grid k) by `rasterize`'s cell rule.
    """
    size, res = _check_grid(size, resolution)
    r = np.asarray(ranges)
    if r.dtype not in (np.float32, np.float64):
        r = r.astype(np.float64)
    d = np.asarray(directions, dtype=np.float64)
    if r.ndim != 2 or d.shape != (r.shape[1], 2):
        raise ValueError(f"ranges (K, B) and directions (B, 2) disagree: {r.shape} vs {d.shape}")
    k = r.shape[0]
    m = np.asarray(moves, dtype=np.float64)
    if m.shape != (k, 3):
        raise ValueError(f"moves must have shape (K={k}, 3), got {m.shape}")
    f = np.arange(k) if frames is None else np.asarray(frames)
    n = k if num_frames is None else int(num_frames)
    if f.shape != (k,) or f.dtype.kind not in "iu":
        raise ValueError(f"frames must be (K={k},) integers in [0, {n}), got {f.dtype} {f.shape}")
    centres = _per_scan(0.0 if drop_centres is None else drop_centres, (k, 2))
    radius = _per_scan(drop_radius, (k,))
    out = np.zeros((n, size, size), dtype=np.float32)
    code = _scan_kernel(
        np.ascontiguousarray(r),
        np.ascontiguousarray(d),
        r.dtype.type(max_range),
        np.ascontiguousarray(m),
        np.ascontiguousarray(f, dtype=np.int64),
        centres,
        np.copysign(radius**2, radius),  # a negative radius stays negative, to be refused
        res,
        out,
    )
    if code == 1:
        raise ValueError(f"frames must be (K={k},) integers in [0, {n}), got {f.min()}..{f.max()}")
    if code == 2:
        raise ValueError(f"drop_radius must be >= 0, got {drop_radius!r}")
    return out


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


# ground truth lives in its own module; re-exported here, where the API is documented
from coopuq.ground_truth import GroundTruthRasterizer, ground_truth_for_episode  # noqa: E402
