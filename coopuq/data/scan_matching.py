"""Poses for recordings without odometry: 2-D ICP and scan-to-map trajectory estimation.

`icp` minimises point-to-line distances (Gauss-Newton): every target point carries a normal
from a PCA of its neighbours, and a source point is pulled along that normal only, so two
scans that sample the same wall at different places still agree exactly. Targets whose
neighbourhood is not a line (clutter, isolated points) fall back to point-to-point. A Cauchy
weight, scaled each iteration by the residuals' median, limits the pull of outliers (people,
glass, occlusion edges); pairs further apart than max_dist are not matched at all.

`scan_match_trajectory` matches each scan against a local map made of the last few
keyframes (scan-to-map drifts less than chaining scan-to-scan matches: a robot standing
still accumulates no error), starting from a constant-velocity prediction.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from coopuq.data.resample import valid_returns
from coopuq.geometry import frame_to_world, relative_pose, wrap_angle

__all__ = ["icp", "scan_match_trajectory", "scan_points"]

# Weight of the along-line direction for point-to-line pairs: enough to keep the normal
# equations regular along a featureless corridor, too small to bias a well-posed match.
_ALONG_LINE = 1e-3
# Cauchy weight 1 / (1 + (r / c)^2) with c = _CAUCHY_K * (robust sigma of the residuals),
# 95 % efficient for Gaussian noise; c never drops below _SCALE_FLOOR (m), so that exact
# data (median ~ 0) does not reject everything but the best pairs.
_CAUCHY_K = 2.385
_SCALE_FLOOR = 0.005
_NORMAL_K = 6  # neighbours (self included) for the PCA normals
_NORMAL_RADIUS = 0.3  # m; farther neighbours do not count
_LINEARITY = 0.1  # smallest/largest PCA eigenvalue at most this for a line


@dataclass(frozen=True)
class _Target:
    """A point set prepared for matching: KD-tree plus per-point information matrices."""

    points: np.ndarray  # (Q, 2)
    tree: cKDTree
    info: np.ndarray  # (Q, 3) entries a, b, d of [[a, b], [b, d]]: n n^T (+ eps I) or I
    on_line: np.ndarray  # (Q,) bool


def _prepare(points: np.ndarray) -> _Target:
    """Build the KD-tree and the PCA normals of target points (Q, 2)."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    tree = cKDTree(pts)
    k = min(_NORMAL_K, pts.shape[0])
    dist, idx = tree.query(pts, k=k, distance_upper_bound=_NORMAL_RADIUS)
    dist, idx = dist.reshape(len(pts), k), idx.reshape(len(pts), k)
    near = np.isfinite(dist)
    nb = np.where(near[..., None], pts[np.minimum(idx, len(pts) - 1)], 0.0)  # (Q, k, 2)
    count = near.sum(axis=1)
    mean = nb.sum(axis=1) / count[:, None]
    d = np.where(near[..., None], nb - mean[:, None, :], 0.0)
    cov = np.einsum("qki,qkj->qij", d, d)
    evals, evecs = np.linalg.eigh(cov)  # ascending eigenvalues
    on_line = (count >= 3) & (evals[:, 0] <= _LINEARITY * evals[:, 1])
    nx, ny = evecs[:, 0, 0], evecs[:, 1, 0]
    line_info = np.column_stack([nx * nx + _ALONG_LINE, nx * ny, ny * ny + _ALONG_LINE])
    info = np.where(on_line[:, None], line_info, [1.0, 0.0, 1.0])
    return _Target(pts, tree, info, on_line)


def _match(
    source: np.ndarray, target: _Target, pose: np.ndarray, max_dist: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pairs under `pose`: (moved source points (M, 2), residuals e (M, 2), info (M, 3),
    squared Mahalanobis residuals (M,)) for the source points within max_dist of a target."""
    moved = frame_to_world(source, pose)
    dist, idx = target.tree.query(moved, distance_upper_bound=max_dist)
    ok = np.isfinite(dist)
    moved, idx = moved[ok], idx[ok]
    e = moved - target.points[idx]
    info = target.info[idx]
    a, b, d = info.T
    r2 = a * e[:, 0] ** 2 + 2.0 * b * e[:, 0] * e[:, 1] + d * e[:, 1] ** 2
    return moved, e, info, r2


def _gauss_newton_step(
    rel: np.ndarray, e: np.ndarray, info: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """Solve H delta = g for the pose update, (3,), of weighted pairs.

    rel (M, 2): moved points minus the pose's translation; e (M, 2) residuals; info (M, 3)
    as in _Target; w (M,) weights. The Jacobian of a moved point with respect to
    (x, y, theta) is J = [[1, 0, -rel_y], [0, 1, rel_x]]; H = sum w J^T W J, g = sum w J^T W e,
    written out entry by entry because einsum over (M, 3, 2) blocks is several times slower.
    """
    a, b, d = (w[:, None] * info).T
    rx, ry = rel[:, 0], rel[:, 1]
    u, v = a * e[:, 0] + b * e[:, 1], b * e[:, 0] + d * e[:, 1]  # W e
    h02, h12 = (b * rx - a * ry).sum(), (d * rx - b * ry).sum()
    h22 = (a * ry * ry - 2.0 * b * rx * ry + d * rx * rx).sum()
    h = np.array([[a.sum(), b.sum(), h02], [b.sum(), d.sum(), h12], [h02, h12, h22]])
    g = np.array([u.sum(), v.sum(), (rx * v - ry * u).sum()])
    return np.linalg.solve(h + 1e-9 * np.trace(h) * np.eye(3), g)


def _icp(
    source: np.ndarray,
    target: _Target,
    init: np.ndarray,
    max_iter: int,
    tol: float,
    max_dist: float,
) -> tuple[np.ndarray, float, float]:
    """Gauss-Newton ICP; returns (pose (3,), rms residual, fraction of source points matched)."""
    pose = np.asarray(init, dtype=np.float64).copy()
    for _ in range(max_iter):
        moved, e, info, r2 = _match(source, target, pose, max_dist)
        if moved.shape[0] < 3:
            return pose, float("inf"), moved.shape[0] / max(len(source), 1)
        sigma = 1.4826 * np.sqrt(np.median(r2))  # the median absolute residual, as a sigma
        w = 1.0 / (1.0 + r2 / max(_CAUCHY_K * sigma, _SCALE_FLOOR) ** 2)
        step = -_gauss_newton_step(moved - pose[:2], e, info, w)
        pose += step
        if np.hypot(step[0], step[1]) < tol and abs(step[2]) < tol:
            break
    pose[2] = wrap_angle(pose[2])
    moved, _, _, r2 = _match(source, target, pose, max_dist)
    if moved.shape[0] == 0:
        return pose, float("inf"), 0.0
    return pose, float(np.sqrt(r2.mean())), moved.shape[0] / len(source)


def icp(
    source_pts: np.ndarray,
    target_pts: np.ndarray,
    init: np.ndarray | None = None,
    max_iter: int = 30,
    tol: float = 1e-5,
    max_dist: float = 0.5,
) -> tuple[np.ndarray, float]:
    """Rigid transform mapping source points (P, 2) onto target points (Q, 2).

    Returns (pose (3,), rms): pose = (x, y, theta) such that
    `geometry.frame_to_world(source_pts, pose)` lies on the target's surfaces, i.e. the pose
    of the source frame in the target frame; init (3,) is the starting guess (default 0).
    rms is the root-mean-square point-to-line distance (point-to-point where the target is
    not locally a line) of the pairs within max_dist, inf when fewer than 3 pairs exist.
    Iterates until a step moves less than tol (m and rad) or max_iter steps.
    """
    src = np.asarray(source_pts, dtype=np.float64).reshape(-1, 2)
    tgt = np.asarray(target_pts, dtype=np.float64).reshape(-1, 2)
    start = np.zeros(3) if init is None else np.asarray(init, dtype=np.float64)
    if len(src) == 0 or len(tgt) == 0:
        return start.copy(), float("inf")
    pose, rms, _ = _icp(src, _prepare(tgt), start, max_iter, tol, max_dist)
    return pose, rms


def scan_points(
    ranges: np.ndarray, angles: np.ndarray, range_min: float, range_max: float
) -> np.ndarray:
    """Sensor-frame points (P, 2) of one scan's valid returns; ranges and angles (B,).

    Readings at range_max are dropped too: in the dataset's convention they mean no return.
    """
    r = np.asarray(ranges, dtype=np.float64)
    keep = valid_returns(r, range_min, range_max) & (r < range_max * (1.0 - 1e-6))
    a = np.asarray(angles, dtype=np.float64)[keep]
    return np.column_stack([r[keep] * np.cos(a), r[keep] * np.sin(a)])


def _voxel_filter(points: np.ndarray, size: float) -> np.ndarray:
    """One point (the mean) per occupied size x size cell: (P, 2) → (P', 2)."""
    cells = np.floor(points / size).astype(np.int64)
    _, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    sums = np.zeros((counts.size, 2))
    np.add.at(sums, inverse.ravel(), points)
    return sums / counts[:, None]


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose b (3,) given in the frame of pose a (3,) expressed in a's parent frame."""
    xy = frame_to_world(b[None, :2], a)[0]
    return np.array([xy[0], xy[1], wrap_angle(a[2] + b[2])])


def scan_match_trajectory(
    ranges: np.ndarray,
    angles: np.ndarray,
    range_min: float,
    range_max: float,
    *,
    max_dist: float = 0.5,
    keyframe_dist: float = 0.25,
    keyframe_angle: float = 0.15,
    map_keyframes: int = 5,
    voxel: float = 0.02,
) -> np.ndarray:
    """Sensor poses (T, 3) of consecutive scans (T, B) with beam angles (B,), first = 0.

    Each scan is matched (`icp`) against a local map, the union of the last `map_keyframes`
    keyframe scans in the frame of the first scan, from a constant-velocity guess. A scan
    becomes a keyframe once it is keyframe_dist m or keyframe_angle rad from the last one.
    A match that pairs under 30 % of the scan's points (or a scan with under 10 points)
    keeps the guess; until a scan with returns arrives the map is empty. The poses are in
    the first scan's sensor frame.
    """
    r = np.asarray(ranges)
    if r.ndim != 2 or r.shape[1] != np.asarray(angles).shape[0]:
        raise ValueError(f"ranges must be (T, B) with B = len(angles), got {r.shape}")
    poses = np.zeros((r.shape[0], 3))
    if r.shape[0] == 0:
        return poses
    keyframes: deque[np.ndarray] = deque(maxlen=map_keyframes)
    keyframes.append(scan_points(r[0], angles, range_min, range_max))
    key_pose = poses[0].copy()
    target = _prepare(_voxel_filter(keyframes[0], voxel)) if len(keyframes[0]) else None
    for t in range(1, r.shape[0]):
        motion = relative_pose(poses[t - 1], poses[t - 2]) if t >= 2 else np.zeros(3)
        guess = _compose(poses[t - 1], motion)
        pts = scan_points(r[t], angles, range_min, range_max)
        poses[t] = guess
        if target is not None and len(pts) >= 10:
            pose, rms, matched = _icp(pts, target, guess, 30, 1e-5, max_dist)
            if np.isfinite(rms) and matched >= 0.3:
                poses[t] = pose
        step = relative_pose(poses[t], key_pose)
        far = np.hypot(step[0], step[1]) >= keyframe_dist or abs(step[2]) >= keyframe_angle
        if far or target is None:
            key_pose = poses[t].copy()
            if len(pts):
                keyframes.append(frame_to_world(pts, poses[t]))
            local = np.concatenate(list(keyframes))
            target = _prepare(_voxel_filter(local, voxel)) if len(local) else None
    return poses
