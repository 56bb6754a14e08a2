"""Poses, frames and the Γ transform (eq. 4).

A pose is (x, y, θ) in the world frame: metres and radians, θ counter-clockwise from +x.
A pose's frame has x forward along θ and y to the left.
"""

from __future__ import annotations

import numpy as np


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
