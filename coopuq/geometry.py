"""Poses, frames and the Γ transform (eq. 4); the polygon helpers, in one place.

A pose is (x, y, θ) in the world frame: metres and radians, θ counter-clockwise from +x.
A pose's frame has x forward along θ and y to the left. Polygons are (K, 2) float arrays of
vertices; unless a helper says otherwise they are convex with counter-clockwise vertices.
Everything here is numpy only, so the tests can check it against shapely independently.
"""

from __future__ import annotations

import math

import numpy as np

_EPS = 1e-9


def wrap_angle(theta: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-π, π).  Shape is preserved."""
    return (np.asarray(theta) + np.pi) % (2.0 * np.pi) - np.pi


def rotation_matrix(theta: np.ndarray | float) -> np.ndarray:
    """Rotation matrices for angles (...,) → (..., 2, 2) mapping frame vectors to world vectors."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def world_to_frame(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World points (..., P, 2) expressed in the frame of `pose` (..., 3) → (..., P, 2)."""
    pose = np.asarray(pose, dtype=np.float64)
    d = np.asarray(points, dtype=np.float64) - pose[..., None, :2]
    c, s = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def frame_to_world(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Points (..., P, 2) in the frame of `pose` (..., 3) expressed in the world → (..., P, 2)."""
    pose = np.asarray(pose, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    c, s = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]
    x = c * p[..., 0] - s * p[..., 1] + pose[..., None, 0]
    y = s * p[..., 0] + c * p[..., 1] + pose[..., None, 1]
    return np.stack([x, y], axis=-1)


def transform_points(points: np.ndarray, src_pose: np.ndarray, dst_pose: np.ndarray) -> np.ndarray:
    """Γ of eq. 4: points (..., P, 2) in the frame of `src_pose` → the frame of `dst_pose`.

    Poses are (..., 3) world poses (x, y, θ) and broadcast against the points' leading dims.
    """
    return world_to_frame(frame_to_world(points, src_pose), dst_pose)


def relative_pose(pose: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """World pose(s) (..., 3) expressed in the frame of `reference` (..., 3) → (..., 3)."""
    pose = np.asarray(pose, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    xy = world_to_frame(pose[..., None, :2], reference)[..., 0, :]
    return np.concatenate([xy, wrap_angle(pose[..., 2:3] - reference[..., 2:3])], axis=-1)


def rotate_vectors(vectors: np.ndarray, theta: np.ndarray | float) -> np.ndarray:
    """Rotate 2-D vectors (..., 2) counter-clockwise by θ (broadcast over leading dims)."""
    v = np.asarray(vectors, dtype=np.float64)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Euclidean distance from points (P, 2) to segments (S, 2, 2) → (P, S)."""
    p = np.asarray(points, dtype=np.float64)[:, None, :]
    a = np.asarray(segments, dtype=np.float64)[None, :, 0, :]
    ab = np.asarray(segments, dtype=np.float64)[None, :, 1, :] - a
    t = np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-18)
    closest = a + np.clip(t, 0.0, 1.0)[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)


# --------------------------------------------------------------------------- polygons


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area of a (K, 2) polygon: positive when its vertices run counter-clockwise."""
    v = np.asarray(poly, dtype=np.float64)
    v = v - v.mean(axis=0)  # centring keeps the products small for far-away polygons
    w = np.roll(v, -1, axis=0)
    return 0.5 * float(np.sum(v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]))


def polygon_perimeter(poly: np.ndarray) -> float:
    """Sum of the edge lengths of a closed (K, 2) polygon."""
    return float(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).sum())


def polygon_diameter(poly: np.ndarray) -> float:
    """Largest distance between two vertices of a (K, 2) polygon."""
    return float(np.linalg.norm(poly[:, None, :] - poly[None, :, :], axis=-1).max())


def polygon_edges(poly: np.ndarray) -> np.ndarray:
    """Edges of a closed (K, 2) polygon as (K, 2, 2) segments: edge k runs v_k -> v_{k+1}."""
    return np.stack([poly, np.roll(poly, -1, axis=0)], axis=1)


def _edge_turns(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Edges e_k = v_{k+1} − v_k, the next edges e_{k+1}, and their (K,) cross and dot products."""
    e = np.roll(poly, -1, axis=0) - poly
    e_next = np.roll(e, -1, axis=0)
    cross = e[:, 0] * e_next[:, 1] - e[:, 1] * e_next[:, 0]
    return e, e_next, cross, np.einsum("ij,ij->i", e, e_next)


def turn_angles(poly: np.ndarray) -> np.ndarray:
    """(K,) signed direction change from edge k to edge k+1 (at vertex k+1), in radians."""
    _, _, cross, dot = _edge_turns(poly)
    return np.arctan2(cross, dot)


def is_convex_ccw(poly: np.ndarray, tol: float = _EPS) -> bool:
    """True if the (K, 2) polygon, K >= 3, turns strictly left at every vertex (convex, CCW)."""
    if poly.ndim != 2 or poly.shape[0] < 3 or poly.shape[1] != 2:
        return False
    turns = turn_angles(poly)
    # Strict left turns alone admit star polygons that wind twice; the total turn rules them out.
    return bool(np.all(turns > tol) and abs(turns.sum() - 2.0 * np.pi) < 1e-6)


def ensure_ccw(vertices: np.ndarray) -> np.ndarray:
    """(K, 2) float64 copy of a polygon with counter-clockwise vertices."""
    v = np.array(vertices, dtype=np.float64)
    return v[::-1].copy() if signed_area(v) < 0 else v


def _drop_repeats(v: np.ndarray, tol: float) -> np.ndarray:
    """(K', 2): a closed polygon without consecutive (cyclic) repeated vertices."""
    step = np.hypot(*(np.roll(v, -1, axis=0) - v).T)
    return v[step > tol]


def is_convex_polygon(vertices: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether a (K, 2) polygon, of either orientation, is strictly convex and simple.

    Repeated consecutive vertices (a closing copy of the first one, say) are ignored; at least 3
    distinct vertices must remain, every turn must have the same sign with |sin(turn)| > tol (so
    collinear vertices fail), and the turns must add up to one full revolution (a pentagram does
    not).
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.isfinite(v).all():
        return False
    scale = float(np.ptp(v, axis=0).max())
    v = _drop_repeats(v, tol * scale)
    if len(v) < 3 or scale == 0.0:
        return False
    e, f, cross, dot = _edge_turns(v)
    sine = cross / (np.hypot(*e.T) * np.hypot(*f.T))
    if not ((sine > tol).all() or (sine < -tol).all()):
        return False
    return abs(abs(float(np.sum(np.arctan2(cross, dot)))) - 2.0 * math.pi) < 1e-6


def convex_hull(points: np.ndarray, tol: float = _EPS) -> np.ndarray:
    """Convex hull of (N, 2) points (Andrew's monotone chain): CCW, lexicographically first
    vertex first; a vertex whose left turn (cross product of its two edges) is <= `tol` is
    dropped as collinear."""
    pts = np.unique(np.asarray(points, dtype=np.float64), axis=0)
    if len(pts) < 3:
        return pts

    def chain(seq: np.ndarray) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for p in seq:
            while len(out) >= 2:
                a, b = out[-2], out[-1]
                if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) > tol:
                    break
                out.pop()
            out.append(p)
        return out

    lower, upper = chain(pts), chain(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=np.float64)


def points_in_convex(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(N,) bool: which (N, 2) points lie inside or on a convex CCW (K, 2) polygon."""
    e = np.roll(poly, -1, axis=0) - poly
    rel = points[:, None, :] - poly[None, :, :]
    cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
    return np.all(cross >= -_EPS, axis=1)


def convex_polygons_intersect(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex polygons (touching counts as intersecting)."""
    for poly in (a, b):
        e = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-e[:, 1], e[:, 0]], axis=1)
        pa, pb = a @ normals.T, b @ normals.T
        if np.any((pa.max(axis=0) < pb.min(axis=0)) | (pb.max(axis=0) < pa.min(axis=0))):
            return False
    return True


def convex_polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Minimum distance between two convex polygons; 0 when they intersect."""
    if convex_polygons_intersect(a, b):
        return 0.0
    # Disjoint convex polygons are closest at a vertex of one and an edge of the other.
    d_ab = point_segment_distance(a, polygon_edges(b)).min()
    d_ba = point_segment_distance(b, polygon_edges(a)).min()
    return float(min(d_ab, d_ba))


def inflated_area(poly: np.ndarray, radius: float) -> float:
    """Area of a convex polygon grown by a disk (Steiner: A + P r + pi r^2)."""
    return abs(signed_area(poly)) + polygon_perimeter(poly) * radius + np.pi * radius**2


def nearest_disk_clearance(
    centres: np.ndarray, radius: float, others: np.ndarray, other_radii: np.ndarray
) -> np.ndarray:
    """(N,) clearance of N disks of one radius to the nearest of M other disks:
    min_j |c_i − o_j| − ρ − ρ_j (0 is touching, negative is overlap).

    centres (N, 2), others (M, 2), other_radii (M,); +inf for every disk when M = 0.
    """
    if len(others) == 0:
        return np.full(len(centres), np.inf)
    d = np.linalg.norm(centres[:, None, :] - others[None, :, :], axis=-1)
    return np.min(d - other_radii[None, :], axis=1) - radius
