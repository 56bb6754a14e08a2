"""Tests for coopuq.sim.lidar against shapely and hand-worked geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Point

from coopuq.sim.lidar import (
    DEFAULT_NUM_BEAMS,
    MAX_RANGE,
    beam_angles,
    polygon_segments,
    raycast,
    rectangle_segments,
    scan,
)

NO_SEGMENTS = np.zeros((0, 2, 2))
NO_CIRCLES = np.zeros((0, 3))
F32_TOL = 2e-6  # a few float32 ulps at 7 m


# -- references ------------------------------------------------------------------------------
def shapely_ranges(
    origins: np.ndarray,
    angles: np.ndarray,
    segments: np.ndarray,
    circles: np.ndarray,
    max_range: float,
) -> np.ndarray:
    """(R, B) float64: each ray, a LineString of length max_range, intersected with every
    segment and every buffered circle boundary (circles containing the origin dropped)."""
    seg_geoms = list(shapely.linestrings(segments)) if len(segments) else []
    rings = [Point(x, y).buffer(r, quad_segs=256).exterior for x, y, r in circles]
    out = np.full(angles.shape, max_range)
    for i, origin in enumerate(origins):
        keep = np.hypot(*(circles[:, :2] - origin).T) >= circles[:, 2]
        geoms = np.array(seg_geoms + [g for g, k in zip(rings, keep, strict=True) if k])
        if len(geoms) == 0:
            continue
        ends = origin + max_range * np.column_stack([np.cos(angles[i]), np.sin(angles[i])])
        rays = shapely.linestrings(np.stack([np.broadcast_to(origin, ends.shape), ends], axis=1))
        hits = shapely.intersection(rays[:, None], geoms[None, :])
        dist = shapely.distance(shapely.points(origin), hits)
        out[i] = np.minimum(np.nanmin(np.where(np.isnan(dist), np.inf, dist), axis=1), max_range)
    return out


def grazing(origins: np.ndarray, angles: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """(R, B) bool: beams passing within 1e-4 m of a circle's tangent, where the buffered
    polygon and the true circle may disagree by more than the comparison tolerance."""
    d = circles[None, None, :, :2] - origins[:, None, None, :]
    ux, uy = np.cos(angles)[..., None], np.sin(angles)[..., None]
    offset = np.abs(ux * d[..., 1] - uy * d[..., 0])
    ahead = ux * d[..., 0] + uy * d[..., 1] > 0
    return (ahead & (np.abs(offset - circles[None, None, :, 2]) < 1e-4)).any(axis=2)


def circle_ranges(
    origin: np.ndarray, angles: np.ndarray, centre: np.ndarray, r: float, max_range: float
) -> np.ndarray:
    """(B,) closed-form distance from origin along angles (B,) to a circle outside it."""
    d = np.asarray(centre) - origin
    b = np.cos(angles) * d[0] + np.sin(angles) * d[1]
    disc = b * b - (d @ d - r * r)
    hit = (b > 0) & (disc >= 0)
    return np.where(hit, b - np.sqrt(np.where(hit, disc, 0.0)), max_range)


def random_scene(
    seed: int, num_segments: int = 25, num_circles: int = 15
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(origins (3, 2), segments (S, 2, 2), circles (C + 3, 3)) in a 10 m square; each origin
    carries its own 0.2 m disk, which must stay invisible to it."""
    rng = np.random.default_rng(seed)
    origins = rng.uniform(0.0, 10.0, (3, 2))
    starts = rng.uniform(0.0, 10.0, (num_segments, 2))
    segments = np.stack([starts, starts + rng.uniform(-3.0, 3.0, (num_segments, 2))], axis=1)
    circles = np.column_stack(
        [rng.uniform(0.0, 10.0, (num_circles, 2)), rng.uniform(0.05, 0.6, num_circles)]
    )
    own = np.column_stack([origins, np.full(3, 0.2)])
    return origins, segments, np.concatenate([circles, own])


def uniform_rows(seed: int, num_beams: int) -> np.ndarray:
    """(3, B) world angles theta + beam_angles(B) for random, possibly large, headings."""
    theta = np.random.default_rng(seed + 100).uniform(-10.0, 10.0, 3)
    return theta[:, None] + beam_angles(num_beams)[None, :]


# -- comparison with shapely -----------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_segments_match_shapely_uniform_rows(seed: int) -> None:
    origins, segments, _ = random_scene(seed)
    angles = uniform_rows(seed, 360)
    got = raycast(origins, angles, segments, NO_CIRCLES, MAX_RANGE)
    want = shapely_ranges(origins, angles, segments, NO_CIRCLES, MAX_RANGE)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    assert (got < MAX_RANGE).mean() > 0.3  # the scene is not empty


@pytest.mark.parametrize("seed", range(3))
def test_scene_matches_shapely_uniform_rows(seed: int) -> None:
    origins, segments, circles = random_scene(seed)
    angles = uniform_rows(seed, 360)
    got = raycast(origins, angles, segments, circles, MAX_RANGE)
    want = shapely_ranges(origins, angles, segments, circles, MAX_RANGE)
    ok = ~grazing(origins, angles, circles)
    assert ok.mean() > 0.99
    np.testing.assert_allclose(got[ok], want[ok], rtol=0, atol=1e-3)


@pytest.mark.parametrize("seed", range(3))
def test_scene_matches_shapely_random_rows(seed: int) -> None:
    origins, segments, circles = random_scene(seed)
    angles = np.random.default_rng(seed).uniform(-4 * np.pi, 4 * np.pi, (3, 300))
    got = raycast(origins, angles, segments, circles, MAX_RANGE)
    want = shapely_ranges(origins, angles, segments, circles, MAX_RANGE)
    ok = ~grazing(origins, angles, circles)
    assert ok.mean() > 0.99
    np.testing.assert_allclose(got[ok], want[ok], rtol=0, atol=1e-3)


@pytest.mark.parametrize("seed", range(10))
def test_fast_path_and_fallback_agree(seed: int) -> None:
    origins, segments, circles = random_scene(seed, num_segments=40, num_circles=25)
    angles = uniform_rows(seed, DEFAULT_NUM_BEAMS)
    fast = raycast(origins, angles, segments, circles, MAX_RANGE)
    # A shuffled row is not uniformly spaced, so it takes the brute-force path.
    perm = np.random.default_rng(seed).permutation(DEFAULT_NUM_BEAMS)
    brute = raycast(origins, angles[:, perm], segments, circles, MAX_RANGE)
    np.testing.assert_allclose(brute, fast[:, perm], rtol=0, atol=F32_TOL)
    reverse = raycast(origins, angles[:, ::-1], segments, circles, MAX_RANGE)
    np.testing.assert_allclose(reverse, fast[:, ::-1], rtol=0, atol=F32_TOL)
    # Noise below the uniformity tolerance keeps the fast path; above it, the fallback.
    for noise in (1e-12, 1e-6):
        jitter = np.random.default_rng(seed).uniform(-noise, noise, angles.shape)
        shaken = raycast(origins, angles + jitter, segments, circles, MAX_RANGE)
        close = np.abs(shaken - fast) <= F32_TOL + 10 * noise * MAX_RANGE
        assert close.mean() > 0.995


def test_partial_fan_matches_shapely() -> None:
    origins, segments, circles = random_scene(7)
    angles = np.linspace(0.3, 0.3 + np.pi / 2, 91)[None, :] + np.array([[0.0], [2.0], [-3.0]])
    got = raycast(origins, angles, segments, circles, MAX_RANGE)
    want = shapely_ranges(origins, angles, segments, circles, MAX_RANGE)
    ok = ~grazing(origins, angles, circles)
    np.testing.assert_allclose(got[ok], want[ok], rtol=0, atol=1e-3)


# -- hand-worked cases -----------------------------------------------------------------------
def test_room_centre_wall_distances() -> None:
    walls = rectangle_segments(10.0, 10.0)
    ranges = scan(np.array([[5.0, 5.0, 0.0]]), DEFAULT_NUM_BEAMS, walls, NO_CIRCLES, 8.0)[0]
    b = DEFAULT_NUM_BEAMS
    # Robot-frame -pi (= pi), -pi/2, 0, pi/2, then pi/4 towards the corner.
    for k in (0, b // 4, b // 2, 3 * b // 4):
        assert ranges[k] == pytest.approx(5.0, abs=1e-6)
    assert ranges[b // 2 + b // 8] == pytest.approx(5.0 * math.sqrt(2.0), abs=1e-6)
    assert ranges[b // 8] == pytest.approx(5.0 * math.sqrt(2.0), abs=1e-6)


def test_room_off_centre_rotated_robot() -> None:
    walls = rectangle_segments(10.0, 10.0)
    b = 8
    ranges = scan(np.array([[2.0, 3.0, np.pi / 2]]), b, walls, NO_CIRCLES, 20.0)[0]
    # Facing +y: behind is -y, right is +x, ahead +y, left -x, ahead-left is 3 pi / 4.
    np.testing.assert_allclose(ranges[[0, 2, 4, 6]], [3.0, 8.0, 7.0, 2.0], atol=1e-6)
    assert ranges[5] == pytest.approx(2.0 * math.sqrt(2.0), abs=1e-6)


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.9, 7 * np.pi + 0.1])
def test_circle_straight_ahead(theta: float) -> None:
    d, r = 3.0, 0.25
    pose = np.array([[1.0, 1.0, theta]])
    circles = np.array([[1.0 + d * math.cos(theta), 1.0 + d * math.sin(theta), r]])
    ranges = scan(pose, DEFAULT_NUM_BEAMS, NO_SEGMENTS, circles, MAX_RANGE)[0]
    assert ranges[DEFAULT_NUM_BEAMS // 2] == pytest.approx(d - r, abs=1e-6)
    one_beam = raycast(pose[:, :2], np.array([[theta]]), NO_SEGMENTS, circles, MAX_RANGE)
    assert one_beam[0, 0] == pytest.approx(d - r, abs=1e-6)


def test_tangent_miss_and_graze() -> None:
    d, r, eps = 3.0, 0.25, 1e-6
    ahead = DEFAULT_NUM_BEAMS // 2  # robot-frame angle 0
    pose = np.array([[0.0, 0.0, 0.0]])
    miss = np.array([[d, r + eps, r]])
    graze = np.array([[d, r - eps, r]])
    for circles, want in ((miss, MAX_RANGE), (graze, d - math.sqrt(r * r - (r - eps) ** 2))):
        fast = scan(pose, DEFAULT_NUM_BEAMS, NO_SEGMENTS, circles, MAX_RANGE)[0]
        brute = raycast(pose[:, :2], np.zeros((1, 1)), NO_SEGMENTS, circles, MAX_RANGE)[0]
        assert fast[ahead] == pytest.approx(want, abs=1e-6)
        assert brute[0] == pytest.approx(want, abs=1e-6)
        assert fast[ahead + 1] < MAX_RANGE  # the next beam, 0.5 degrees up, does hit
        assert fast[ahead - 1] == MAX_RANGE


def test_circle_containing_origin_is_ignored() -> None:
    wall = np.array([[[4.0, -5.0], [4.0, 5.0]]])
    circles = np.array([[0.0, 0.0, 0.2], [0.05, 0.0, 0.5]])  # own disk, and a larger one
    ranges = scan(np.zeros((1, 3)), 720, wall, circles, MAX_RANGE)[0]
    assert ranges[360] == pytest.approx(4.0, abs=1e-6)
    assert ranges[0] == MAX_RANGE


def test_beyond_max_range_reads_exactly_max_range() -> None:
    circles = np.array([[10.0, 0.0, 0.5], [0.0, 7.3, 0.2]])
    wall = np.array([[[-7.5, -1.0], [-7.5, 1.0]]])
    ranges = scan(np.zeros((1, 3)), 720, wall, circles, MAX_RANGE)
    assert ranges.dtype == np.float32
    assert np.all(ranges == np.float32(MAX_RANGE))


def test_segment_behind_is_not_hit() -> None:
    wall = np.array([[[-2.0, -1.0], [-2.0, 1.0]]])
    ranges = raycast(np.zeros((1, 2)), np.array([[0.0, np.pi]]), wall, NO_CIRCLES, MAX_RANGE)
    assert ranges[0, 0] == MAX_RANGE
    assert ranges[0, 1] == pytest.approx(2.0, abs=1e-6)


@pytest.mark.parametrize("theta", [0.0, 1.3, -2.2, 7 * np.pi + 0.1])
def test_wrap_around_at_pi(theta: float) -> None:
    """Objects straddling the robot-frame -pi / pi beam, seen across the wrap."""
    b = DEFAULT_NUM_BEAMS
    origin = np.array([2.0, 3.0])
    back = np.array([-math.cos(theta), -math.sin(theta)])  # robot-frame angle -pi
    side = np.array([-back[1], back[0]])
    centre = origin + 3.0 * back
    circle = np.array([[*centre, 0.3]])
    wall = np.array([[origin + 4.0 * back - side, origin + 4.0 * back + side]])
    pose = np.array([[*origin, theta]])
    world = theta + beam_angles(b)
    perm = np.random.default_rng(0).permutation(b)

    ranges = scan(pose, b, NO_SEGMENTS, circle, MAX_RANGE)[0]
    want = circle_ranges(origin, world, centre, 0.3, MAX_RANGE)
    np.testing.assert_allclose(ranges, want, atol=1e-6)
    assert ranges[0] == pytest.approx(2.7, abs=1e-6)
    assert ranges[1] < MAX_RANGE and ranges[b - 1] < MAX_RANGE and ranges[b // 2] == MAX_RANGE

    ranges = scan(pose, b, wall, NO_CIRCLES, MAX_RANGE)[0]
    off = beam_angles(b) + np.pi  # angle between each beam and the robot-frame -pi direction
    hit = (np.cos(off) > 0) & (np.abs(4.0 * np.tan(off)) <= 1.0)
    want = np.where(hit, 4.0 / np.cos(off), MAX_RANGE)
    np.testing.assert_allclose(ranges, want, atol=1e-6)
    assert ranges[1] == pytest.approx(ranges[b - 1], abs=1e-6)
    brute = raycast(origin[None], world[None, perm], wall, NO_CIRCLES, MAX_RANGE)[0]
    np.testing.assert_allclose(brute, ranges[perm], atol=F32_TOL)


def test_parallel_beam_misses_segment() -> None:
    segments = np.array([[[2.0, 0.0], [4.0, 0.0]], [[2.0, 1.0], [4.0, 1.0]]])
    ranges = raycast(np.zeros((1, 2)), np.zeros((1, 1)), segments, NO_CIRCLES, MAX_RANGE)
    assert ranges[0, 0] == MAX_RANGE


def test_origin_on_segment_reads_zero_across_it() -> None:
    segment = np.array([[[0.0, 0.0], [2.0, 0.0]]])
    origin, angles = np.array([[1.0, 0.0]]), np.array([[np.pi / 2, -1.0]])
    ranges = raycast(origin, angles, segment, NO_CIRCLES, MAX_RANGE)
    assert np.all(ranges == 0.0) and not np.signbit(ranges).any()


def test_beam_angles_convention() -> None:
    for b in (1, 4, 360, 720, 1081):
        k = np.arange(b)
        np.testing.assert_allclose(beam_angles(b), -np.pi + k * 2 * np.pi / b, rtol=0, atol=1e-14)
    a = beam_angles()
    assert a.shape == (720,) and a.dtype == np.float64
    assert (a[0], a[180], a[360], a[540]) == (-np.pi, -np.pi / 2, 0.0, np.pi / 2)
    assert np.all(np.diff(a) > 0) and a[-1] < np.pi


def test_output_dtype_shape_and_empty_inputs() -> None:
    origins, segments, circles = random_scene(0)
    angles = uniform_rows(0, 64)
    ranges = raycast(origins, angles, segments, circles, MAX_RANGE)
    assert ranges.shape == (3, 64) and ranges.dtype == np.float32
    assert np.all((ranges >= 0) & (ranges <= MAX_RANGE))
    empty = raycast(origins, angles, NO_SEGMENTS, NO_CIRCLES, MAX_RANGE)
    assert np.all(empty == np.float32(MAX_RANGE))
    assert raycast(origins, angles, [], [], MAX_RANGE).shape == (3, 64)
    assert raycast(np.zeros((0, 2)), np.zeros((0, 64)), segments, circles, 7.0).shape == (0, 64)
    assert raycast(origins, np.zeros((3, 0)), segments, circles, 7.0).shape == (3, 0)


def test_scan_matches_raycast_and_is_deterministic() -> None:
    origins, segments, circles = random_scene(3)
    poses = np.column_stack([origins, [0.1, 2.0, -3.0]])
    local = np.random.default_rng(1).uniform(-np.pi, np.pi, 50)
    for beams, local_angles in ((720, beam_angles(720)), (local, local)):
        got = scan(poses, beams, segments, circles, MAX_RANGE)
        world = poses[:, 2:3] + local_angles[None, :]
        np.testing.assert_array_equal(got, raycast(origins, world, segments, circles, 7.0))
        np.testing.assert_array_equal(got, scan(poses, beams, segments, circles, MAX_RANGE))


def test_polygon_and_rectangle_segments() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    tri = np.array([[2.0, 2.0], [3.0, 2.0], [2.5, 3.0], [2.0, 2.0]])  # explicitly closed
    segs = polygon_segments([square, tri])
    assert segs.shape == (7, 2, 2) and segs.dtype == np.float64
    np.testing.assert_array_equal(segs[3], [[0.0, 1.0], [0.0, 0.0]])
    np.testing.assert_array_equal(segs[6], [[2.5, 3.0], [2.0, 2.0]])
    np.testing.assert_array_equal(segs[1:4, 0], segs[0:3, 1])
    assert polygon_segments([]).shape == (0, 2, 2)
    walls = rectangle_segments(12.0, 8.0)
    assert walls.shape == (4, 2, 2)
    corners = {tuple(p) for p in walls.reshape(-1, 2)}
    assert corners == {(0.0, 0.0), (12.0, 0.0), (12.0, 8.0), (0.0, 8.0)}


# -- bad input -------------------------------------------------------------------------------
GOOD = {
    "origins": np.zeros((2, 2)),
    "angles": np.zeros((2, 8)),
    "segments": np.zeros((1, 2, 2)),
    "circles": np.array([[1.0, 1.0, 0.1]]),
    "max_range": 7.0,
}


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("origins", np.zeros((2, 3))),
        ("origins", np.zeros(2)),
        ("angles", np.zeros((3, 8))),
        ("angles", np.zeros(8)),
        ("segments", np.zeros((1, 4))),
        ("segments", np.zeros((2, 3, 2))),
        ("circles", np.zeros((2, 2))),
        ("origins", np.array([[0.0, np.nan], [0.0, 0.0]])),
        ("angles", np.full((2, 8), np.inf)),
        ("angles", np.where(np.arange(8) == 3, np.nan, np.arange(8.0))[None].repeat(2, 0)),
        ("segments", np.array([[[0.0, 0.0], [np.inf, 1.0]]])),
        ("circles", np.array([[1.0, np.nan, 0.1]])),
        ("circles", np.array([[1.0, 1.0, -0.1]])),
        ("max_range", 0.0),
        ("max_range", float("nan")),
    ],
)
def test_raycast_rejects_bad_input(name: str, value: object) -> None:
    kwargs = {**GOOD, name: value}
    with pytest.raises(ValueError, match=name):
        raycast(**kwargs)


def test_shape_errors_report_the_shape() -> None:
    with pytest.raises(ValueError, match=r"origins.*\(2, 3\)"):
        raycast(**{**GOOD, "origins": np.zeros((2, 3))})
    with pytest.raises(ValueError, match=r"circles.*\(2, 2\)"):
        raycast(**{**GOOD, "circles": np.zeros((2, 2))})


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"poses": np.zeros((2, 2))}, "poses"),
        ({"poses": np.array([[0.0, 0.0, np.nan]])}, "poses"),
        ({"num_beams_or_angles": 0}, "num_beams"),
        ({"num_beams_or_angles": np.zeros((2, 4))}, "num_beams_or_angles"),
        ({"segments": np.zeros((3, 2))}, "segments"),
    ],
)
def test_scan_rejects_bad_input(kwargs: dict, name: str) -> None:
    args = {"poses": np.zeros((1, 3)), "num_beams_or_angles": 8, "segments": NO_SEGMENTS}
    args = {**args, "circles": NO_CIRCLES, **kwargs}
    with pytest.raises(ValueError, match=name):
        scan(**args)


def test_polygon_helpers_reject_bad_input() -> None:
    with pytest.raises(ValueError, match=r"polygons\[1\]"):
        polygon_segments([np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), np.zeros((2, 2))])
    with pytest.raises(ValueError, match="width"):
        rectangle_segments(-1.0, 2.0)
    with pytest.raises(ValueError, match="num_beams"):
        beam_angles(0)
