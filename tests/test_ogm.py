"""Tests for coopuq.ogm against hand-worked cases, numpy, scikit-image and shapely."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LinearRing, Point, Polygon

from coopuq.data.schema import EpisodeData, WorldTrack
from coopuq.geometry import transform_points
from coopuq.ogm import (
    GroundTruthRasterizer,
    beam_directions,
    cell_centers,
    ground_truth_for_episode,
    point_cells,
    rasterize,
    rasterize_scans,
    scan_grid,
    scan_to_points,
    warp_grid,
)
from coopuq.sim.lidar import beam_angles, polygon_segments, rectangle_segments, scan

RES = 0.1
HALF_CELL = RES / 2
TIE = 1e-6  # cells this close to a dilated boundary may go either way


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def world_centres(pose: np.ndarray, size: int = 64) -> np.ndarray:
    """(size * size, 2) world positions of the cell centres, written out independently."""
    k = (np.arange(size) - size // 2 + 0.5) * RES
    x, y = np.meshgrid(k, k)  # [r, c] -> x = k[c], y = k[r]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack(
        [pose[0] + c * x.ravel() - s * y.ravel(), pose[1] + s * x.ravel() + c * y.ravel()]
    )


# -- cells and rasterize ---------------------------------------------------------------------
def test_cell_centers_and_point_cells_agree() -> None:
    centres = cell_centers()
    assert centres.shape == (64, 64, 2)
    np.testing.assert_allclose(centres[32, 32], [0.05, 0.05])
    np.testing.assert_allclose(centres[0, 63], [3.15, -3.15])
    cells, inside = point_cells(centres.reshape(-1, 2))
    assert inside.all()
    rows, cols = np.divmod(np.arange(64 * 64), 64)
    np.testing.assert_array_equal(cells, np.column_stack([rows, cols]))
    small = cell_centers(4, 0.5)
    np.testing.assert_allclose(small[:, 0, 0], [-0.75] * 4)
    np.testing.assert_allclose(small[0, :, 0], [-0.75, -0.25, 0.25, 0.75])


def test_point_cells_outside_is_minus_one() -> None:
    pts = np.array([[0.05, 0.05], [3.2, 0.0], [np.nan, 0.0], [-0.01, -3.25], [np.inf, 1.0]])
    cells, inside = point_cells(pts)
    np.testing.assert_array_equal(inside, [True, False, False, False, False])
    np.testing.assert_array_equal(cells, [[32, 32]] + [[-1, -1]] * 4)
    assert cells.dtype == np.int64


@pytest.mark.parametrize(
    ("point", "cell"),
    [
        ((0.05, 0.05), (32, 32)),
        ((-0.05, 0.05), (32, 31)),
        ((0.31, -0.01), (31, 35)),
        ((0.0, 0.0), (32, 32)),  # half-open: the origin belongs to the cell on its +x, +y side
        ((-3.2, -3.2), (0, 0)),  # the grid's lower edges are inside ...
        ((3.19, 3.19), (63, 63)),
    ],
)
def test_rasterize_hand_worked(point: tuple[float, float], cell: tuple[int, int]) -> None:
    grid = rasterize(np.array([point]))
    assert grid.dtype == np.float32 and grid.shape == (64, 64)
    assert grid[cell] == 1.0 and grid.sum() == 1.0


def test_rasterize_drops_points_off_the_grid() -> None:
    # ... its upper edges are not, and neither is anything beyond the lower ones.
    pts = np.array(
        [[3.2, 0.0], [0.0, 3.2], [3.2, 3.2], [-3.2000001, 0.0], [0.0, -3.21], [10.0, -10.0]]
    )
    assert rasterize(pts).sum() == 0.0
    assert rasterize(np.array([[np.nan, 0.0], [0.0, np.inf], [-np.inf, 0.5]])).sum() == 0.0
    assert rasterize(np.zeros((0, 2))).shape == (64, 64)


def test_rasterize_matches_histogram_reference_in_batches() -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform(-4.0, 4.0, (2, 3, 500, 2))
    mask = rng.random((2, 3, 500)) < 0.7
    edges = (np.arange(65) - 32) * RES
    grids = rasterize(pts, mask=mask)
    assert grids.shape == (2, 3, 64, 64) and grids.dtype == np.float32
    for i in range(2):
        for j in range(3):
            p = pts[i, j][mask[i, j]]
            # histogram2d's first axis is x (our columns): transpose to [row, col].
            counts, _, _ = np.histogram2d(p[:, 0], p[:, 1], bins=[edges, edges])
            np.testing.assert_array_equal(grids[i, j], (counts.T > 0).astype(np.float32))
    np.testing.assert_array_equal(rasterize(pts.astype(np.float32)), rasterize(pts))
    assert set(np.unique(rasterize(pts))) <= {0.0, 1.0}


def test_rasterize_size_and_resolution() -> None:
    grid = rasterize(np.array([[0.3, -0.3], [-0.2, 0.9]]), size=4, resolution=0.5)
    expected = np.zeros((4, 4), dtype=np.float32)
    expected[1, 2] = expected[3, 1] = 1.0
    np.testing.assert_array_equal(grid, expected)
    with pytest.raises(ValueError, match="even"):
        rasterize(np.zeros((1, 2)), size=63)
    with pytest.raises(ValueError, match="resolution"):
        rasterize(np.zeros((1, 2)), resolution=0.0)


# -- scans -----------------------------------------------------------------------------------
def test_scan_to_points_validity_and_geometry() -> None:
    angles = np.array([0.0, np.pi / 2, -np.pi / 2, np.pi, 0.3, 0.3, 0.3])
    ranges = np.array([1.0, 2.0, 0.5, 7.0, 0.0, np.nan, np.inf])
    points, valid = scan_to_points(ranges, angles, 7.0)
    np.testing.assert_array_equal(valid, [True, True, True, False, False, False, False])
    np.testing.assert_allclose(points[:3], [[1.0, 0.0], [0.0, 2.0], [0.0, -0.5]], atol=1e-15)
    assert np.isnan(points[~valid]).all()
    batch, batch_valid = scan_to_points(np.stack([ranges, ranges[::-1]]), angles, 7.0)
    assert batch.shape == (2, 7, 2) and batch_valid.shape == (2, 7)
    # float32 no-return value of a max range that is not a float32 number stays invalid.
    _, v32 = scan_to_points(np.array([5.6, 5.5], dtype=np.float32), np.zeros(2), 5.6)
    np.testing.assert_array_equal(v32, [False, True])
    with pytest.raises(ValueError):
        scan_to_points(np.ones(3), np.zeros(4), 7.0)


def test_scan_grid_hand_worked() -> None:
    angles = beam_angles(8)  # -pi, -3pi/4, ..., 3pi/4
    ranges = np.full(8, 7.0, dtype=np.float32)
    ranges[4] = 1.03  # straight ahead
    ranges[6] = 0.27  # to the left
    grid = scan_grid(ranges, angles, 7.0)
    assert grid.shape == (64, 64) and grid.sum() == 2.0
    assert grid[32, 42] == 1.0 and grid[34, 32] == 1.0
    assert scan_grid(np.stack([ranges, ranges]), angles, 7.0).shape == (2, 64, 64)


def test_rasterize_scans_hand_worked() -> None:
    """A sensor at (1.05, −0.45) facing +y sees 1.03 m ahead: (1.05, 0.58), cell (37, 42); its
    beam to the right hits 0.46 m away at (1.51, −0.45), cell (27, 47), unless dropped within
    0.3 m of (1.35, −0.45). A second scan, unmoved, goes to the same grid: its forward hit at
    (0.27, 0), cell (32, 34)."""
    angles = beam_angles(4)  # back, right, forward, left
    ranges = np.array([[7.0, 0.46, 1.03, 7.0], [7.0, 7.0, 0.27, 0.0]], dtype=np.float32)
    moves = np.array([[1.05, -0.45, np.pi / 2], [0.0, 0.0, 0.0]])
    d = beam_directions(angles)
    grids = rasterize_scans(ranges, d, 7.0, moves, np.array([0, 0]), 2)
    assert grids.shape == (2, 64, 64) and grids[1].sum() == 0
    assert {tuple(c) for c in np.argwhere(grids[0])} == {(37, 42), (27, 47), (32, 34)}
    dropped = rasterize_scans(
        ranges, d, 7.0, moves, drop_centres=[1.35, -0.45], drop_radius=[0.3, 0]
    )
    assert {tuple(c) for c in np.argwhere(dropped[0])} == {(37, 42)}
    assert {tuple(c) for c in np.argwhere(dropped[1])} == {(32, 34)}


def test_rasterize_scans_matches_points_moved_by_gamma() -> None:
    rng = np.random.default_rng(7)
    angles = beam_angles(90)
    ranges = rng.uniform(0.0, 8.0, (6, 90)).astype(np.float32)
    ranges[:, ::7] = np.nan
    moves = np.column_stack([rng.uniform(-2, 2, (6, 2)), rng.uniform(-np.pi, np.pi, 6)])
    centres, radius = rng.uniform(-1, 1, (6, 2)), rng.uniform(0, 1.5, 6)
    frames = np.array([0, 2, 2, 1, 0, 2])
    got = rasterize_scans(ranges, beam_directions(angles), 7.0, moves, frames, 4, centres, radius)
    points, valid = scan_to_points(ranges, angles, 7.0)
    moved = transform_points(points, moves, np.zeros(3))  # the sensor frames → the grid's
    keep = valid & (np.hypot(*(moved - centres[:, None]).transpose(2, 0, 1)) >= radius[:, None])
    want = np.zeros((4, 64, 64), np.float32)
    for k in range(6):
        want[frames[k]] = np.maximum(want[frames[k]], rasterize(moved[k], mask=keep[k]))
    assert want[3].sum() == 0 and want.sum() > 100
    assert np.sum(got != want) <= 2  # points within rounding of a cell border may differ


def test_rasterize_scans_rejects_bad_input() -> None:
    d, moves = beam_directions(beam_angles(4)), np.zeros((2, 3))
    ranges = np.ones((2, 4), np.float32)
    with pytest.raises(ValueError, match="disagree"):
        rasterize_scans(np.ones((2, 5)), d, 7.0, moves)
    with pytest.raises(ValueError, match=r"moves must have shape \(K=2, 3\)"):
        rasterize_scans(ranges, d, 7.0, moves[:1])
    with pytest.raises(ValueError, match=r"frames must be \(K=2,\) integers in \[0, 2\)"):
        rasterize_scans(ranges, d, 7.0, moves, np.array([0, 2]), 2)
    with pytest.raises(ValueError, match="drop_radius must be >= 0"):
        rasterize_scans(ranges, d, 7.0, moves, drop_radius=-0.1)


# -- warp_grid -------------------------------------------------------------------------------
def skimage_warp(grid: np.ndarray, src_pose: np.ndarray, dst_pose: np.ndarray) -> np.ndarray:
    """The same resampling with scikit-image: dst (col, row) → metres → src frame → src
    (col, row), bilinear, constant 0 outside."""
    from skimage.transform import AffineTransform, EuclideanTransform, warp

    size = grid.shape[-1]
    to_metres = AffineTransform(scale=RES, translation=(-(size / 2 - 0.5) * RES,) * 2)
    c, s = math.cos(src_pose[2]), math.sin(src_pose[2])
    dx, dy = dst_pose[0] - src_pose[0], dst_pose[1] - src_pose[1]
    dst_in_src = EuclideanTransform(
        rotation=dst_pose[2] - src_pose[2], translation=(c * dx + s * dy, -s * dx + c * dy)
    )
    inverse_map = to_metres + dst_in_src + to_metres.inverse
    return warp(grid, inverse_map, order=1, mode="constant", cval=0.0, preserve_range=True)


def test_warp_identity() -> None:
    rng = np.random.default_rng(1)
    grid = rng.random((3, 64, 64)).astype(np.float32)
    pose = np.array([2.0, -1.0, 0.4])
    nearest, covered = warp_grid(grid, pose, pose, order=0)
    np.testing.assert_array_equal(nearest, grid)
    assert covered.shape == (64, 64) and covered.all()
    bilinear, _ = warp_grid(grid, pose, pose, order=1)
    assert bilinear.dtype == np.float32 and bilinear.shape == grid.shape
    np.testing.assert_allclose(bilinear, grid, atol=1e-6)


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.5])
def test_warp_translation_by_one_cell(heading: float) -> None:
    rng = np.random.default_rng(2)
    grid = (rng.random((64, 64)) < 0.3).astype(np.float32)
    src = np.array([1.0, 2.0, heading])
    dst = src + np.array([RES * math.cos(heading), RES * math.sin(heading), 0.0])
    warped, covered = warp_grid(grid, src, dst, order=0)
    # The dst robot stands one cell ahead, so everything appears one column nearer.
    np.testing.assert_array_equal(warped[:, :63], grid[:, 1:])
    np.testing.assert_array_equal(warped[:, 63], 0.0)
    assert covered[:, :63].all() and not covered[:, 63].any()


def test_warp_rotation_by_quarter_turn() -> None:
    grid = np.zeros((64, 64), dtype=np.float32)
    grid[32, 40] = 1.0  # src (x, y) = (0.85, 0.05): ahead of a robot facing +x
    grid[40, 32] = 0.5  # src (0.05, 0.85): on its left
    warped, covered = warp_grid(grid, np.zeros(3), np.array([0.0, 0.0, np.pi / 2]), order=0)
    # Facing +y, the first is on the right (x = 0.05, y = -0.85) and the second ahead
    # (x = 0.85, y = -0.05).
    expected = np.zeros_like(grid)
    expected[23, 32] = 1.0
    expected[31, 40] = 0.5
    np.testing.assert_array_equal(warped, expected)
    assert covered.all()


def test_warp_bilinear_matches_skimage() -> None:
    rng = np.random.default_rng(3)
    for _ in range(6):
        grid = rng.random((64, 64))
        src = np.array([*rng.uniform(0.0, 10.0, 2), rng.uniform(-np.pi, np.pi)])
        dst = src + np.array([*rng.uniform(-2.0, 2.0, 2), rng.uniform(-np.pi, np.pi)])
        warped, covered = warp_grid(grid, src, dst, order=1)
        reference = skimage_warp(grid, src, dst)
        assert 0 < covered.sum() < 64 * 64
        np.testing.assert_allclose(warped[covered], reference[covered], atol=1e-5)
        np.testing.assert_array_equal(warped[~covered], 0.0)


def test_warp_nearest_matches_gamma() -> None:
    # order=0 is "the src cell containing Γ(dst cell centre)", Γ being geometry's eq. 4.
    rng = np.random.default_rng(6)
    centres = cell_centers().reshape(-1, 2)
    for _ in range(5):
        grid = rng.random((64, 64))
        src = np.array([*rng.uniform(0.0, 10.0, 2), rng.uniform(-np.pi, np.pi)])
        dst = src + np.array([*rng.uniform(-3.0, 3.0, 2), rng.uniform(-np.pi, np.pi)])
        warped, covered = warp_grid(grid, src, dst, order=0)
        in_src = transform_points(centres, dst, src)
        cells, inside = point_cells(in_src)
        frac = in_src / RES - np.floor(in_src / RES)
        clear = np.all(np.minimum(frac, 1.0 - frac) > 1e-9, axis=1)  # not on a cell border
        np.testing.assert_array_equal(covered.ravel()[clear], inside[clear])
        hit = clear & inside
        expected = grid[cells[hit, 0], cells[hit, 1]].astype(np.float32)
        np.testing.assert_array_equal(warped.ravel()[hit], expected)


def test_warp_covered_half_overlap() -> None:
    grid = np.ones((2, 64, 64), dtype=np.float32)
    # dst 3.2 m ahead: dst cell c has centre x = (c - 31.5) 0.1 + 3.2 in the src frame,
    # inside [-3.2, 3.2) exactly for c <= 31.
    warped, covered = warp_grid(grid, np.zeros(3), np.array([3.2, 0.0, 0.0]), order=0)
    assert covered[:, :32].all() and not covered[:, 32:].any()
    np.testing.assert_array_equal(warped[:, :, :32], 1.0)
    np.testing.assert_array_equal(warped[:, :, 32:], 0.0)
    # dst 3.2 m to the right: only its rows r >= 32 see the src grid.
    _, covered = warp_grid(grid, np.zeros(3), np.array([0.0, -3.2, 0.0]))
    assert covered[32:].all() and not covered[:32].any()


def test_warp_batched_poses() -> None:
    rng = np.random.default_rng(4)
    grids = rng.random((3, 5, 64, 64)).astype(np.float32)
    src = rng.uniform(-1.0, 1.0, (3, 3))
    dst = np.array([0.3, -0.2, 1.0])
    warped, covered = warp_grid(grids, src, dst)
    assert warped.shape == grids.shape and covered.shape == (3, 64, 64)
    for k in range(3):
        w, c = warp_grid(grids[k], src[k], dst)
        np.testing.assert_array_equal(warped[k], w)
        np.testing.assert_array_equal(covered[k], c)
    with pytest.raises(ValueError, match="K=3"):
        warp_grid(grids[0], src, dst)
    with pytest.raises(ValueError, match="order"):
        warp_grid(grids[0], src[0], dst, order=3)


# -- ground truth ----------------------------------------------------------------------------
def shapely_truth(
    pose: np.ndarray, width: float, height: float, obstacles: list, circles: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(64, 64) occupied and tie masks: distance from each centre to the nearest shape."""
    pts = shapely.points(world_centres(pose))
    geoms = [LinearRing([(0, 0), (width, 0), (width, height), (0, height)])]
    geoms += [Polygon(p) for p in obstacles]
    dist = np.min([shapely.distance(pts, g) for g in geoms], axis=0)
    for x, y, r in circles:
        dist = np.minimum(dist, shapely.distance(pts, Point(x, y)) - r)
    return (dist <= HALF_CELL).reshape(64, 64), (np.abs(dist - HALF_CELL) < TIE).reshape(64, 64)


def random_convex(rng: np.random.Generator, width: float, height: float) -> np.ndarray:
    centre = rng.uniform([1.0, 1.0], [width - 1.0, height - 1.0])
    pts = centre + rng.normal(0.0, rng.uniform(0.2, 1.0), (8, 2))
    hull = shapely.MultiPoint(pts).convex_hull
    coords = np.asarray(hull.exterior.coords)[:-1]
    return coords[::-1] if rng.random() < 0.5 else coords  # either orientation


def test_ground_truth_matches_shapely() -> None:
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(4):
        width, height = rng.uniform(8.0, 14.0, 2)
        obstacles = [random_convex(rng, width, height) for _ in range(8)]
        gt = GroundTruthRasterizer(width, height, obstacles)
        n_frames = 5
        poses = np.column_stack(
            [
                rng.uniform(-0.5, width + 0.5, n_frames),  # some outside, near the walls
                rng.uniform(-0.5, height + 0.5, n_frames),
                rng.uniform(-np.pi, np.pi, n_frames),
            ]
        )
        circles = [
            np.column_stack(
                [
                    poses[f, :2] + rng.uniform(-3.5, 3.5, (n, 2)),
                    rng.choice([0.07, 0.2, 0.35], n),
                ]
            )
            for f, n in enumerate(rng.integers(0, 30, n_frames))
        ]
        grids = gt(poses, circles)
        assert grids.shape == (n_frames, 64, 64) and grids.dtype == np.float32
        for f in range(n_frames):
            occupied, tie = shapely_truth(poses[f], width, height, obstacles, circles[f])
            np.testing.assert_array_equal(grids[f][~tie], occupied[~tie].astype(np.float32))
            checked += int(occupied.sum())
        # The padded (F, C, 3) form gives the same grids.
        padded = np.full((n_frames, max(len(c) for c in circles), 3), np.nan)
        for f, c in enumerate(circles):
            padded[f, : len(c)] = c
        np.testing.assert_array_equal(gt(poses, padded), grids)
    assert checked > 2000  # the cases are not trivially empty


def test_ground_truth_shared_pose_frames() -> None:
    # A window's frames share the ego pose; each must still get only its own circles.
    rng = np.random.default_rng(7)
    gt = GroundTruthRasterizer(10.0, 10.0, [box(4.0, 4.0, 5.0, 6.0), box(6.0, 2.0, 7.0, 2.5)])
    pose = np.array([4.7, 3.9, 0.6])
    poses = np.array([pose, pose, pose, pose + [0.1, 0.0, 0.0], pose])
    circles = [np.column_stack([pose[:2] + rng.uniform(-2, 2, (4, 2)), np.full(4, 0.2)])]
    circles = [circles[0] + [0.3 * f, 0.0, 0.0] for f in range(5)]
    grids = gt(poses, circles)
    for f in range(5):
        np.testing.assert_array_equal(grids[f], gt(poses[f : f + 1], circles[f : f + 1])[0])
    assert not np.array_equal(grids[0], grids[1])


def test_ground_truth_includes_occluded_obstacles() -> None:
    front, hidden = box(3.0, 4.0, 3.5, 6.0), box(4.5, 4.8, 5.0, 5.2)
    pose = np.array([2.02, 5.01, 0.0])
    truth = GroundTruthRasterizer(10.0, 10.0, [front, hidden])(pose[None], [np.zeros((0, 3))])[0]
    segments = np.concatenate([rectangle_segments(10.0, 10.0), polygon_segments([front, hidden])])
    ranges = scan(pose[None], 720, segments, np.zeros((0, 3)))
    seen = scan_grid(ranges, beam_angles(720), 7.0)[0]
    # Cells whose centre lies inside the hidden box: ego x in (2.48, 2.98), y in (-0.21, 0.19).
    centres = cell_centers()
    inside = (
        (centres[..., 0] > 2.48)
        & (centres[..., 0] < 2.98)
        & (centres[..., 1] > -0.21)
        & (centres[..., 1] < 0.19)
    )
    assert inside.sum() == 20
    assert truth[inside].all() and not seen[inside].any()
    assert seen.sum() > 0


def test_ground_truth_empty_arena_centre() -> None:
    gt = GroundTruthRasterizer(10.0, 10.0, [])
    poses = np.array([[5.0, 5.0, 0.0], [5.0, 5.0, 0.8], [4.9, 5.2, -2.0]])
    assert gt(poses, np.zeros((3, 0, 3))).sum() == 0.0


def test_ground_truth_wall_line() -> None:
    gt = GroundTruthRasterizer(10.0, 10.0, [])
    # 1.03 m from the left wall: it sits at ego x = -1.03, in column 32 - 11 = 21 (centre
    # -1.05, 0.02 away); column 22's centre is 0.08 away, and x < -1.1 is outside the arena.
    grid = gt(np.array([[1.03, 5.0, 0.0]]), [np.zeros((0, 3))])[0]
    expected = np.zeros((64, 64), dtype=np.float32)
    expected[:, 21] = 1.0
    np.testing.assert_array_equal(grid, expected)
    # Exactly 1 m away the wall is the border of columns 21 and 22, both centres 0.05 away:
    # a tie, decided by rounding, but nothing else may appear.
    grid = gt(np.array([[1.0, 5.0, 0.0]]), [np.zeros((0, 3))])[0]
    assert grid[:, 21:23].any(axis=1).all()
    assert grid[:, :21].sum() == 0 and grid[:, 23:].sum() == 0


def test_ground_truth_circles_hand_worked() -> None:
    gt = GroundTruthRasterizer(20.0, 20.0, [])
    # A leg of radius 0.07 at ego (0.31, 0.0): dilated radius 0.12 covers the centres
    # (0.25, -0.05), (0.35, -0.05), (0.25, 0.05), (0.35, 0.05), and (0.45, +-0.05) are 0.1487
    # away, (0.25 or 0.35, +-0.15) 0.155 or more.
    grid = gt(np.array([[10.0, 10.0, 0.0]]), [np.array([[10.31, 10.0, 0.07]])])[0]
    assert grid.sum() == 4.0 and grid[31:33, 34:36].all()
    # The same leg seen by a robot facing +y at (10.31, 9.69) lies straight ahead at 0.31 m.
    grid = gt(np.array([[10.31, 9.69, np.pi / 2]]), [np.array([[10.31, 10.0, 0.07]])])[0]
    assert grid.sum() == 4.0 and grid[31:33, 34:36].all()


def test_ground_truth_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="convex"):
        GroundTruthRasterizer(5.0, 5.0, [np.array([[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2.0]])])
    with pytest.raises(ValueError, match="shape"):
        GroundTruthRasterizer(5.0, 5.0, [np.array([[0.0, 0.0], [1.0, 1.0]])])
    gt = GroundTruthRasterizer(5.0, 5.0, [box(1.0, 1.0, 2.0, 2.0)])
    with pytest.raises(ValueError, match="radius"):
        gt(np.zeros((1, 3)), [np.array([[1.0, 1.0, -0.1]])])
    with pytest.raises(ValueError, match="finite"):
        gt(np.array([[np.nan, 0.0, 0.0]]), [np.zeros((0, 3))])
    with pytest.raises(ValueError, match="F=2"):
        gt(np.zeros((2, 3)), [np.zeros((0, 3))])
    # A repeated closing vertex is accepted.
    closed = np.vstack([box(1.0, 1.0, 2.0, 2.0), [[1.0, 1.0]]])
    np.testing.assert_array_equal(
        GroundTruthRasterizer(5.0, 5.0, [closed])(np.ones((1, 3)), [np.zeros((0, 3))]),
        gt(np.ones((1, 3)), [np.zeros((0, 3))]),
    )


def test_ground_truth_for_episode() -> None:
    steps, robots = 3, 2
    poses = np.zeros((steps, robots, 3))
    poses[:, 0] = [5.0, 5.0, 0.0]
    poses[:, 1] = [[6.0, 5.0, 0.0], [6.0, 5.5, 0.0], [5.0, 6.0, 1.0]]
    legs = np.zeros((steps, 1, 2, 3), dtype=np.float32)
    legs[:, 0, 0] = [4.0, 4.0, 0.07]
    legs[:, 0, 1] = [4.0, 4.2, 0.07]
    obstacle = box(6.5, 3.0, 7.0, 4.0)
    ep = EpisodeData(
        scans=np.full((steps, robots, 8), 7.0, dtype=np.float32),
        poses=poses,
        velocities=np.zeros((steps, robots, 2), dtype=np.float32),
        active=np.array([[True, True], [True, True], [True, False]]),
        timestamps=np.arange(steps) * 0.1,
        world=WorldTrack(
            width=10.0,
            height=10.0,
            obstacles=[obstacle],
            human_position=legs[:, :, 0, :2],
            human_radius=np.full(1, 0.3, dtype=np.float32),
            human_legs=legs,
        ),
    )
    gt = GroundTruthRasterizer(10.0, 10.0, [obstacle])
    grids = ground_truth_for_episode(ep, 0, [0, 1, 2])
    leg_circles = legs[0].reshape(-1, 3)
    other = [np.array([[6.0, 5.0, 0.2]]), np.array([[6.0, 5.5, 0.2]]), np.zeros((0, 3))]
    expected = gt(poses[:, 0], [np.concatenate([leg_circles, o]) for o in other])
    np.testing.assert_array_equal(grids, expected)
    assert grids[:, 32, 32].sum() == 0  # the ego robot's own disk is not in its ground truth
    assert grids[0, 32, 41] == 1.0  # the other robot, 1 m ahead
    ref = np.array([5.0, 6.0, 0.0])
    framed = ground_truth_for_episode(ep, 1, [0, 1], ref_pose=ref, rasterizer=gt)
    expected = gt(np.stack([ref, ref]), [np.concatenate([leg_circles, [[5.0, 5.0, 0.2]]])] * 2)
    np.testing.assert_array_equal(framed, expected)
