"""Closed-form, vectorised 2D LiDAR: rays against line segments and circles.

Conventions (docs/conventions.md): 360 degrees, 7 m range, B beams (default 720); beam k points at
-pi + k * 2 pi / B in the robot frame; a beam that hits nothing within range returns the
max range; ranges are float32. Geometry is computed in float64.

Algorithm. Every row of beams is cast against every primitive, but not every beam is visited.
When a row's angles are uniformly spaced (the normal case, detected within 1e-9 rad), each
primitive's angular interval as seen from the origin (a segment's endpoints after clipping it
to the range disk, a circle's tangents) is mapped to the few contiguous runs of beam indices
inside it, wrap-around at +-pi included, and only those beams get the exact intersection test.
Rows that are not uniform fall back to testing every beam against every primitive in range.
Both paths run the same exact per-beam tests, so they agree to rounding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numba
import numpy as np

__all__ = [
    "DEFAULT_NUM_BEAMS",
    "MAX_RANGE",
    "beam_angles",
    "polygon_segments",
    "raycast",
    "rectangle_segments",
    "scan",
]

DEFAULT_NUM_BEAMS = 720
MAX_RANGE = 7.0

_TWO_PI = 2.0 * math.pi
# Largest deviation (rad) from exact uniform spacing for which a row takes the fast path; the
# fast path then casts the ideal uniform beams, at most this far from the requested ones.
_UNIFORM_TOL = 1e-9
# Padding (rad) of every primitive's angular interval. The intervals only prune; the exact
# per-beam test decides, so the padding just has to exceed the interval's rounding error.
_ANGLE_PAD = 1e-7
# Below these relative distances (origin almost on a segment's line, or almost on a circle)
# the angular interval is ill-conditioned and the primitive is tested against every beam.
_SEGMENT_DEGENERATE = 1e-6
_CIRCLE_DEGENERATE = 1e-9

# Status codes shared by the primitive set-up functions.
_SKIP, _INTERVAL, _FULL, _ZERO = 0, 1, 2, 3
_SEGMENT, _CIRCLE = 0, 1


@numba.njit(cache=True)
def _uniform_row(row: np.ndarray) -> tuple[bool, float, float, bool]:
    """Detect uniform spacing of one row of angles, shape (B,).

    Returns (ok, start, step, reversed): beam j of the ascending ordering points at
    start + j * step with step > 0; reversed means beam k of the row is beam B-1-k there.
    Rows spanning more than two turns, and rows with non-finite values, are not uniform.
    """
    n = row.shape[0]
    if n < 2:
        return False, 0.0, 0.0, False
    first = row[0]
    step = (row[n - 1] - first) / (n - 1)
    tol = _UNIFORM_TOL + 1e-15 * max(abs(first), abs(row[n - 1]))
    # Written as not (x <= bound) so that NaN fails every test.
    if not (1e-12 < abs(step) <= 2.0 * _TWO_PI / (n - 1)):
        return False, 0.0, 0.0, False
    for k in range(n):
        if not (abs(row[k] - (first + k * step)) <= tol):
            return False, 0.0, 0.0, False
    if step > 0.0:
        return True, first, step, False
    return True, row[n - 1], -step, True


@numba.njit(cache=True)
def _segment_setup(ox: float, oy: float, seg: np.ndarray, max_range: float) -> tuple:
    """Prepare one segment, seg shape (2, 2), for rays from (ox, oy).

    Returns (status, p, start, sweep) with p = (ax, ay, ex, ey, c): A = first endpoint - origin,
    E = second - first endpoint, c = cross(A, E). With status _INTERVAL, every beam that can hit
    within max_range lies in [start, start + sweep] (rad, counter-clockwise).
    """
    ax, ay = seg[0, 0] - ox, seg[0, 1] - oy
    ex, ey = seg[1, 0] - seg[0, 0], seg[1, 1] - seg[0, 1]
    c = ax * ey - ay * ex
    p = (ax, ay, ex, ey, c)
    e2 = ex * ex + ey * ey
    # Clip the segment parameter s to the part inside a slightly enlarged range disk,
    # |A + s E|^2 <= reach^2, so that long walls only claim the beams that can reach them.
    reach = max_range * (1.0 + 1e-6) + 1e-9
    half_b = ax * ex + ay * ey
    disc = half_b * half_b - e2 * (ax * ax + ay * ay - reach * reach)
    if e2 == 0.0 or disc < 0.0:
        return _SKIP, p, 0.0, 0.0
    root = math.sqrt(disc)
    s_lo = max(0.0, (-half_b - root) / e2)
    s_hi = min(1.0, (-half_b + root) / e2)
    if s_lo > s_hi:
        return _SKIP, p, 0.0, 0.0
    px, py = ax + s_lo * ex, ay + s_lo * ey
    qx, qy = ax + s_hi * ex, ay + s_hi * ey
    far = math.sqrt(max(px * px + py * py, qx * qx + qy * qy))
    if abs(c) <= _SEGMENT_DEGENERATE * far * math.sqrt(e2):
        return _FULL, p, 0.0, 0.0
    # The sign of c says which clipped endpoint comes first counter-clockwise; sweep < pi.
    cross_pq, dot_pq = px * qy - py * qx, px * qx + py * qy
    if c > 0.0:
        return _INTERVAL, p, math.atan2(py, px), max(0.0, math.atan2(cross_pq, dot_pq))
    return _INTERVAL, p, math.atan2(qy, qx), max(0.0, math.atan2(-cross_pq, dot_pq))


@numba.njit(cache=True)
def _circle_setup(ox: float, oy: float, circle: np.ndarray, max_range: float) -> tuple:
    """Prepare one circle, shape (3,) as x, y, radius, for rays from (ox, oy).

    Returns (status, p, start, sweep) with p = (dx, dy, h, 0, 0): D = centre - origin and
    h = |D|^2 - r^2. A circle containing the origin (h < 0) is skipped; h == 0 (origin on the
    boundary) is _ZERO: every beam touches it at t = 0.
    """
    dx, dy, r = circle[0] - ox, circle[1] - oy, circle[2]
    d2 = dx * dx + dy * dy
    h = d2 - r * r
    p = (dx, dy, h, 0.0, 0.0)
    if h <= 0.0:
        return (_SKIP if h < 0.0 else _ZERO), p, 0.0, 0.0
    dist = math.sqrt(d2)
    if dist - r > max_range:
        return _SKIP, p, 0.0, 0.0
    if h <= _CIRCLE_DEGENERATE * d2:
        return _FULL, p, 0.0, 0.0
    half = math.asin(min(1.0, r / dist))
    return _INTERVAL, p, math.atan2(dy, dx) - half, 2.0 * half


@numba.njit(cache=True)
def _visit(
    kind: int, p: tuple, ux: np.ndarray, uy: np.ndarray, best: np.ndarray, k0: int, k1: int
) -> None:
    """Exact test of beams k0..k1 (inclusive) against one primitive; lowers best, shape (B,).

    Segment (kind _SEGMENT), p = (ax, ay, ex, ey, c): solves t u = A + s E for t >= 0 and
    0 <= s <= 1; beams exactly parallel to it (zero denominator) miss. Circle (kind _CIRCLE),
    p = (dx, dy, h, _, _) with h > 0: the near root t = h / (b + sqrt(b^2 - h)), b = u . D,
    which avoids cancellation.
    """
    if kind == _SEGMENT:
        ax, ay, ex, ey, c = p
        for k in range(k0, k1 + 1):
            denom = ux[k] * ey - uy[k] * ex
            if denom != 0.0:
                inv = 1.0 / denom
                t = c * inv
                s = (ax * uy[k] - ay * ux[k]) * inv
                if t >= 0.0 and s >= 0.0 and s <= 1.0 and t < best[k]:
                    best[k] = t
    else:
        dx, dy, h = p[0], p[1], p[2]
        for k in range(k0, k1 + 1):
            b = ux[k] * dx + uy[k] * dy
            if b > 0.0:
                disc = b * b - h
                if disc >= 0.0:
                    t = h / (b + math.sqrt(disc))
                    if t < best[k]:
                        best[k] = t


@numba.njit(cache=True)
def _visit_primitive(
    kind: int,
    setup: tuple,
    a0: float,
    step: float,
    ux: np.ndarray,
    uy: np.ndarray,
    best: np.ndarray,
) -> None:
    """Apply one primitive's setup (status, p, start, sweep) to a row of beams, shape (B,).

    With step > 0 beam j points at a0 + j * step and an _INTERVAL primitive visits only the
    beams whose angle lies, modulo 2 pi, in [start, start + sweep] padded by _ANGLE_PAD;
    with step == 0 (a non-uniform row) it visits every beam.
    """
    status, p, start, sweep = setup
    n = best.shape[0]
    width = sweep + 2.0 * _ANGLE_PAD
    if status == _SKIP:
        return
    if status == _ZERO:
        best[:] = 0.0
        return
    if status == _FULL or step == 0.0 or width >= _TWO_PI:
        _visit(kind, p, ux, uy, best, 0, n - 1)
        return
    x = start - _ANGLE_PAD - a0
    x -= _TWO_PI * math.floor(x / _TWO_PI)
    # Copies of the interval shifted by whole turns; m = -1 catches the part before a0.
    m = -1
    while x + m * _TWO_PI <= (n - 1) * step:
        first = max(0.0, math.ceil((x + m * _TWO_PI) / step))
        last = min(n - 1.0, math.floor((x + width + m * _TWO_PI) / step))
        if first <= last:
            _visit(kind, p, ux, uy, best, int(first), int(last))
        m += 1


@numba.njit(cache=True)
def _cast_row(
    ox: float,
    oy: float,
    a0: float,
    step: float,
    ux: np.ndarray,
    uy: np.ndarray,
    segments: np.ndarray,
    circles: np.ndarray,
    max_range: float,
    best: np.ndarray,
) -> None:
    """Nearest hit of every beam of one row from (ox, oy) into best; beam directions ux, uy
    and best have shape (B,); a0, step as in _visit_primitive."""
    best[:] = max_range
    for i in range(segments.shape[0]):
        setup = _segment_setup(ox, oy, segments[i], max_range)
        _visit_primitive(_SEGMENT, setup, a0, step, ux, uy, best)
    for i in range(circles.shape[0]):
        setup = _circle_setup(ox, oy, circles[i], max_range)
        _visit_primitive(_CIRCLE, setup, a0, step, ux, uy, best)


@numba.njit(cache=True)
def _all_finite(values: np.ndarray) -> bool:
    """Whether every entry of a C-contiguous float64 array (any shape) is finite."""
    for v in values.ravel():
        if not math.isfinite(v):
            return False
    return True


@numba.njit(cache=True)
def _first_invalid(origins: np.ndarray, segments: np.ndarray, circles: np.ndarray) -> int:
    """0 if origins, segments and circles are finite and radii >= 0; else 1, 3 or 4 naming
    the first bad argument, or 5 for a negative radius (angles are checked while casting)."""
    if not _all_finite(origins):
        return 1
    if not _all_finite(segments):
        return 3
    if not _all_finite(circles):
        return 4
    for i in range(circles.shape[0]):
        if circles[i, 2] < 0.0:
            return 5
    return 0


@numba.njit(cache=True)
def _fill_turn_table(step: float, cos_out: np.ndarray, sin_out: np.ndarray) -> None:
    """cos_out[j], sin_out[j] = cos(j * step), sin(j * step) for j < B, outputs shape (B,).

    j = 32 q + p by angle addition: about B / 16 trig calls instead of 2 B, within a few ulp.
    """
    n = cos_out.shape[0]
    block = 32
    fine_cos = np.empty(block)
    fine_sin = np.empty(block)
    for p in range(block):
        fine_cos[p] = math.cos(p * step)
        fine_sin[p] = math.sin(p * step)
    for q in range((n + block - 1) // block):
        cq = math.cos(q * block * step)
        sq = math.sin(q * block * step)
        for p in range(min(block, n - q * block)):
            cos_out[q * block + p] = cq * fine_cos[p] - sq * fine_sin[p]
            sin_out[q * block + p] = sq * fine_cos[p] + cq * fine_sin[p]


@numba.njit(cache=True)
def _raycast_kernel(
    origins: np.ndarray,
    angles: np.ndarray,
    segments: np.ndarray,
    circles: np.ndarray,
    max_range: float,
    out: np.ndarray,
) -> int:
    """Fill out (R, B) float32 with ranges; origins (R, 2), angles (R, B), segments
    (S, 2, 2), circles (C, 3). Returns 0, or _first_invalid's code, or 2 for a non-finite
    angle; out is only meaningful when 0 is returned."""
    code = _first_invalid(origins, segments, circles)
    if code != 0:
        return code
    n_rows, n = angles.shape
    ux = np.empty(n)
    uy = np.empty(n)
    best = np.empty(n)
    # cos/sin of j * step, shared by all uniform rows with (almost) the same step.
    table_cos = np.empty(n)
    table_sin = np.empty(n)
    table_step = -1.0
    for r in range(n_rows):
        row = angles[r]
        uniform, a0, step, rev = _uniform_row(row)
        if uniform:
            if abs(step - table_step) * n > 1e-13:
                table_step = step
                _fill_turn_table(step, table_cos, table_sin)
            step = table_step
            c0, s0 = math.cos(a0), math.sin(a0)
            for j in range(n):
                ux[j] = c0 * table_cos[j] - s0 * table_sin[j]
                uy[j] = s0 * table_cos[j] + c0 * table_sin[j]
        else:
            for j in range(n):
                if not math.isfinite(row[j]):
                    return 2
                ux[j] = math.cos(row[j])
                uy[j] = math.sin(row[j])
        ox, oy = origins[r, 0], origins[r, 1]
        _cast_row(ox, oy, a0, step, ux, uy, segments, circles, max_range, best)
        # + 0.0 turns the -0.0 of a hit at t = 0 into +0.0.
        if rev:
            for j in range(n):
                out[r, n - 1 - j] = best[j] + 0.0
        else:
            for j in range(n):
                out[r, j] = best[j] + 0.0
    return 0


def _as_float(x: object, name: str, spec: str, tail: tuple[int, ...]) -> np.ndarray:
    """x as a C-contiguous float64 array of shape (N, *tail), N any; spec is the shape as
    written in the error message. An empty sequence becomes (0, *tail)."""
    arr = np.ascontiguousarray(x, dtype=np.float64)
    if arr.shape[1:] != tail or arr.ndim != 1 + len(tail):
        if arr.shape == (0,):
            return np.zeros((0, *tail), dtype=np.float64)
        raise ValueError(f"{name} must have shape {spec}, got {arr.shape}")
    return arr


def _check_max_range(max_range: float) -> float:
    value = float(max_range)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"max_range must be finite and > 0, got {max_range!r}")
    return value


def _run(
    origins: np.ndarray,
    angles: np.ndarray,
    segments: np.ndarray,
    circles: np.ndarray,
    max_range: float,
    labels: tuple[str, str],
) -> np.ndarray:
    """Run the kernel on validated shapes; labels name origins and angles in errors."""
    out = np.empty(angles.shape, dtype=np.float32)
    code = _raycast_kernel(origins, angles, segments, circles, max_range, out)
    if code == 0:
        return out
    if code == 5:
        raise ValueError(f"circles must have radius >= 0 (column 2), got shape {circles.shape}")
    name = (*labels, "segments", "circles")[code - 1]
    shape = (origins, angles, segments, circles)[code - 1].shape
    raise ValueError(f"{name} must be finite, got non-finite values in shape {shape}")


def raycast(
    origins: np.ndarray,
    angles: np.ndarray,
    segments: np.ndarray,
    circles: np.ndarray,
    max_range: float,
) -> np.ndarray:
    """Cast world-frame beams against segments and circles.

    origins (R, 2) ray origins; angles (R, B) world-frame beam angles (rad); segments (S, 2, 2)
    endpoint pairs; circles (C, 3) as x, y, radius. Returns (R, B) float32: the distance to
    the nearest hit (ray parameter t >= 0) with any segment or circle boundary, in
    [0, max_range], exactly float32(max_range) where nothing is hit within range. A circle
    containing the origin (centre distance < radius) is ignored, so a robot's own disk may be
    included; beams exactly parallel to a segment do not hit it; an origin exactly on a
    segment or a circle boundary reads 0. Uniformly spaced rows (within 1e-9 rad) take the fast
    path. Raises ValueError on bad shapes, non-finite values or negative radii.
    """
    o = _as_float(origins, "origins", "(R, 2)", (2,))
    a = np.ascontiguousarray(angles, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != o.shape[0]:
        raise ValueError(f"angles must have shape (R={o.shape[0]}, B), got {a.shape}")
    s = _as_float(segments, "segments", "(S, 2, 2)", (2, 2))
    c = _as_float(circles, "circles", "(C, 3)", (3,))
    return _run(o, a, s, c, _check_max_range(max_range), ("origins", "angles"))


@lru_cache(maxsize=16)
def _cached_beam_angles(num_beams: int) -> np.ndarray:
    """Read-only beam_angles(num_beams), shared by scan calls."""
    angles = beam_angles(num_beams)
    angles.flags.writeable = False
    return angles


def beam_angles(num_beams: int = DEFAULT_NUM_BEAMS) -> np.ndarray:
    """Robot-frame beam angles, shape (B,) float64: beam k points at -pi + k * 2 pi / B.

    Evaluated as pi * (2k - B) / B, which is the same value and makes beams 0, B/4, B/2 and
    3B/4 (when B is a multiple of 4) exactly -pi, -pi/2, 0 and pi/2.
    """
    if isinstance(num_beams, bool) or not isinstance(num_beams, (int, np.integer)):
        raise ValueError(f"num_beams must be an int, got {type(num_beams).__name__}")
    if num_beams < 1:
        raise ValueError(f"num_beams must be >= 1, got {num_beams}")
    k = np.arange(num_beams, dtype=np.float64)
    return math.pi * ((2.0 * k - num_beams) / num_beams)


def scan(
    poses: np.ndarray,
    num_beams_or_angles: int | np.ndarray,
    segments: np.ndarray,
    circles: np.ndarray,
    max_range: float = MAX_RANGE,
) -> np.ndarray:
    """LiDAR scans from robot poses.

    poses (R, 3) as x, y, theta; num_beams_or_angles an int B (docs/conventions.md) or robot-frame
    beam angles (B,); segments (S, 2, 2); circles (C, 3). Beam k of robot r points at world
    angle theta_r + angle_k. Returns (R, B) float32 ranges, see raycast.
    """
    p = _as_float(poses, "poses", "(R, 3)", (3,))
    if isinstance(num_beams_or_angles, (int, np.integer)) and not isinstance(
        num_beams_or_angles, bool
    ):
        local = _cached_beam_angles(int(num_beams_or_angles))
    else:
        local = _as_float(num_beams_or_angles, "num_beams_or_angles", "(B,) or int", ())
    world = p[:, 2:3] + local[None, :]
    origins = np.ascontiguousarray(p[:, :2])
    s = _as_float(segments, "segments", "(S, 2, 2)", (2, 2))
    c = _as_float(circles, "circles", "(C, 3)", (3,))
    labels = ("poses", "poses (theta) and num_beams_or_angles")
    return _run(origins, world, s, c, _check_max_range(max_range), labels)


def polygon_segments(polygons: Sequence[np.ndarray]) -> np.ndarray:
    """Edges of closed polygons, each (K, 2) with K >= 3 vertices, stacked as (S, 2, 2)
    float64: polygon i contributes edges (v_k, v_{k+1 mod K}). A repeated closing vertex
    (v_{K-1} == v_0) is dropped rather than producing a zero-length edge."""
    edges = []
    for i, poly in enumerate(polygons):
        v = np.asarray(poly, dtype=np.float64)
        if v.ndim == 2 and v.shape[0] > 1 and v.shape[1] == 2 and np.array_equal(v[0], v[-1]):
            v = v[:-1]
        if v.ndim != 2 or v.shape[1:] != (2,) or v.shape[0] < 3:
            raise ValueError(f"polygons[{i}] must have shape (K, 2) with K >= 3, got {v.shape}")
        if not np.isfinite(v).all():
            raise ValueError(f"polygons[{i}] must be finite, got shape {v.shape}")
        edges.append(np.stack([v, np.roll(v, -1, axis=0)], axis=1))
    if not edges:
        return np.zeros((0, 2, 2), dtype=np.float64)
    return np.ascontiguousarray(np.concatenate(edges, axis=0))


def rectangle_segments(width: float, height: float) -> np.ndarray:
    """The 4 walls of the arena [0, W] x [0, H], counter-clockwise from the bottom wall,
    shape (4, 2, 2) float64."""
    w, h = float(width), float(height)
    if not (math.isfinite(w) and math.isfinite(h) and w > 0.0 and h > 0.0):
        raise ValueError(f"width and height must be finite and > 0, got {width!r}, {height!r}")
    return polygon_segments([np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])])
