"""ICP and scan-matched trajectories against synthetic references and a real recording."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from coopuq.data.recordings import read_scans
from coopuq.data.scan_matching import icp, scan_match_trajectory, scan_points
from coopuq.geometry import frame_to_world, relative_pose, wrap_angle
from coopuq.sim.lidar import beam_angles, polygon_segments, scan
from tests.conftest import REAL_FIXTURES

REAL = REAL_FIXTURES
HOKUYO = REAL / "hokuyo_indoor_ros1.bag"

# An L-shaped room with a few convex obstacles: no direction is unconstrained.
ROOM = np.array([[0, 0], [12, 0], [12, 8], [7, 8], [7, 6], [0, 6]], dtype=float)
OBSTACLES = [
    np.array([[3.5, 2.6], [4.3, 2.6], [4.3, 3.4], [3.5, 3.4]]),
    np.array([[7.5, 2.5], [8.5, 2.9], [7.9, 3.7]]),
    np.array([[1.0, 0.5], [1.6, 0.5], [1.6, 1.0], [1.0, 1.0]]),
    np.array([[10.2, 6.4], [10.8, 6.4], [10.8, 7.0], [10.2, 7.0]]),
]
SEGMENTS = polygon_segments([ROOM, *OBSTACLES])
ANGLES = beam_angles(720)
MAX_RANGE = 7.0


def _render(poses: np.ndarray, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """Scans (T, 720) from world poses (T, 3); Gaussian range noise on real returns only."""
    ranges = scan(poses, ANGLES, SEGMENTS, np.zeros((0, 3)), MAX_RANGE)
    if noise:
        rng = np.random.default_rng(seed)
        hit = ranges < MAX_RANGE
        ranges = np.where(hit, ranges + rng.normal(0, noise, ranges.shape), ranges)
    return ranges.astype(np.float32)


def _points(ranges: np.ndarray) -> np.ndarray:
    return scan_points(ranges, ANGLES, 0.05, MAX_RANGE)


def _errors(pose: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(translation error m, rotation error deg)."""
    d = pose - truth
    return float(np.hypot(d[0], d[1])), abs(math.degrees(wrap_angle(d[2])))


def test_icp_hand_worked_exact_correspondences() -> None:
    # Three walls sampled densely; the source is the same points moved by the inverse of a
    # known pose, so frame_to_world(source, pose) reproduces the target exactly.
    t = np.linspace(0, 1, 200)[:, None]
    walls = np.concatenate([t * [4, 0], [4, 0] + t * [0, 3], [0, 3] + t * [4, 0] * 0.5])
    pose = np.array([0.12, -0.07, math.radians(4.0)])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    source = (walls - pose[:2]) @ np.array([[c, -s], [s, c]])
    assert np.allclose(frame_to_world(source, pose), walls)
    found, rms = icp(source, walls)
    assert np.allclose(found, pose, atol=1e-7) and rms < 1e-6


def test_icp_two_views_of_a_room() -> None:
    # Two ray-cast scans sample the walls at different places: point-to-line still recovers
    # the relative pose to well under 1 mm / 0.1 deg.
    a, b = np.array([1.5, 1.8, 0.3]), np.array([1.9, 2.1, 0.45])
    ranges = _render(np.stack([a, b]))
    pose, rms = icp(_points(ranges[1]), _points(ranges[0]))
    dt, dr = _errors(pose, relative_pose(b, a))
    assert dt < 1e-3 and dr < 0.1
    assert rms < 0.05  # all pairs within max_dist, occlusion edges included


def test_icp_noise_and_outliers() -> None:
    a, b = np.array([6.0, 2.0, -0.4]), np.array([6.3, 1.8, -0.2])
    truth = relative_pose(b, a)
    rng = np.random.default_rng(3)
    worst = []
    for seed in range(5):
        ranges = _render(np.stack([a, b]), noise=0.01, seed=seed)
        clutter = rng.uniform(-3, 3, size=(60, 2))  # people, reflections: not in the target
        found, _ = icp(np.vstack([_points(ranges[1]), clutter]), _points(ranges[0]))
        worst.append(_errors(found, truth))
    dt, dr = np.max(worst, axis=0)
    assert dt < 0.01 and dr < 0.2


def test_icp_converges_from_a_poor_guess() -> None:
    a, b = np.array([3.0, 4.5, 1.0]), np.array([3.3, 4.4, 1.15])
    ranges = _render(np.stack([a, b]))
    pose, _ = icp(_points(ranges[1]), _points(ranges[0]), max_iter=60)
    dt, dr = _errors(pose, relative_pose(b, a))  # started 0.32 m and 8.6 deg away
    assert dt < 2e-3 and dr < 0.1


def test_icp_without_correspondences() -> None:
    pose, rms = icp(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[50.0, 50.0]]))
    assert rms == math.inf and np.array_equal(pose, np.zeros(3))
    pose, rms = icp(np.zeros((0, 2)), np.ones((5, 2)), init=np.array([1.0, 2.0, 0.5]))
    assert rms == math.inf and np.array_equal(pose, [1.0, 2.0, 0.5])


def _drive(steps: int) -> np.ndarray:
    """World poses (steps, 3) along most of an ellipse around the room's middle."""
    s = np.linspace(0.0, 1.0, steps)
    phi = -math.pi / 2 + 1.15 * math.pi * s
    x, y = 6 + 4 * np.cos(phi), 3.2 + 1.6 * np.sin(phi)
    heading = np.arctan2(np.gradient(y), np.gradient(x)) + 0.2 * np.sin(6 * s)
    return np.column_stack([x, y, heading])


def test_scan_match_trajectory_synthetic_drive() -> None:
    truth = _drive(100)
    length = np.hypot(*np.diff(truth[:, :2], axis=0).T).sum()
    assert 9.5 < length < 12.0  # ~1 m/s at 10 Hz
    ranges = _render(truth, noise=0.01, seed=7)
    est = scan_match_trajectory(ranges, ANGLES, 0.05, MAX_RANGE)
    ref = relative_pose(truth, truth[0])  # the estimate is in the first scan's frame
    assert np.array_equal(est[0], np.zeros(3))
    drift = np.hypot(*(est[:, :2] - ref[:, :2]).T)
    assert drift.max() < 0.03
    assert np.degrees(np.abs(wrap_angle(est[:, 2] - ref[:, 2]))).max() < 0.5


def test_scan_match_trajectory_standing_still() -> None:
    ranges = _render(np.tile([[5.0, 3.0, 0.7]], (20, 1)), noise=0.01, seed=2)
    est = scan_match_trajectory(ranges, ANGLES, 0.05, MAX_RANGE)
    assert np.abs(est[:, :2]).max() < 5e-3 and np.degrees(np.abs(est[:, 2])).max() < 0.1


def test_scan_match_trajectory_keeps_the_guess_without_returns() -> None:
    truth = _drive(100)[:15]
    ranges = _render(truth)
    ranges[6:8] = MAX_RANGE  # two blind scans: constant velocity carries the pose over them
    est = scan_match_trajectory(ranges, ANGLES, 0.05, MAX_RANGE)
    assert np.isfinite(est).all()
    ref = relative_pose(truth, truth[0])
    assert np.hypot(*(est[-1, :2] - ref[-1, :2])) < 0.01


def test_scan_match_trajectory_starting_blind() -> None:
    truth = np.tile([[5.0, 3.0, 0.7]], (6, 1))
    ranges = _render(truth)
    ranges[0] = MAX_RANGE  # the map starts with the first scan that has returns
    est = scan_match_trajectory(ranges, ANGLES, 0.05, MAX_RANGE)
    assert np.abs(est).max() < 1e-3


@pytest.mark.slow  # 7 s; the synthetic drive stays in the default suite
@pytest.mark.skipif(not REAL.is_dir(), reason=f"real recordings not found at {REAL}")
def test_scan_match_trajectory_real_hokuyo() -> None:
    # The recording has no odometry or ground truth, so this checks plausibility only: a
    # smooth path (a robot indoors moves < 0.3 m and turns < 30 deg per 10 Hz scan) whose
    # poses make consecutive scans overlap.
    scans = read_scans(HOKUYO)
    angles = scans.angle_min + scans.angle_increment * np.arange(scans.ranges.shape[1])
    est = scan_match_trajectory(scans.ranges, angles, scans.range_min, scans.range_max)
    assert est.shape == (360, 3) and np.isfinite(est).all()
    step = np.hypot(*np.diff(est[:, :2], axis=0).T)
    turn = np.degrees(np.abs(wrap_angle(np.diff(est[:, 2]))))
    assert step.max() < 0.3 and turn.max() < 30
    assert 1.0 < step.sum() < 30.0  # it does move

    overlap = []
    for t in range(1, 360, 7):
        prev = frame_to_world(scan_points(scans.ranges[t - 1], angles, 0.02, 5.6), est[t - 1])
        cur = frame_to_world(scan_points(scans.ranges[t], angles, 0.02, 5.6), est[t])
        dist, _ = cKDTree(prev).query(cur)
        overlap.append(np.mean(dist < 0.05))
    assert np.median(overlap) > 0.8
