"""Tests for coopuq.sim.layouts, with shapely as the independent geometric reference."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from shapely.geometry import LineString, MultiPoint, Point, Polygon, box
from shapely.ops import unary_union

from coopuq.sim.layouts import (
    TRAINING_LAYOUTS,
    Layout,
    LayoutGeneratorConfig,
    convex_hull,
    convex_polygon_distance,
    generate_layout,
    is_convex_ccw,
    layout_segments,
    obstacle_polygons,
    point_clearance,
    training_layout,
)

PED_RADIUS = 0.4
ROBOT_RADIUS = 0.2
MIN_GAP = 1.0
MIN_FREE_FRACTION = 0.55
GENERATED_SEEDS = range(50)


def _generated(seed: int) -> Layout:
    return generate_layout(np.random.default_rng(seed))


GENERATED = [_generated(s) for s in GENERATED_SEEDS]
ALL_LAYOUTS = [*TRAINING_LAYOUTS.values(), *GENERATED]
ALL_IDS = [*TRAINING_LAYOUTS, *(f"gen{s}" for s in GENERATED_SEEDS)]


def _free_space(layout: Layout, radius: float = PED_RADIUS):
    """Where the centre of a disk of `radius` may be: shrunk arena minus grown obstacles."""
    arena = box(radius, radius, layout.width - radius, layout.height - radius)
    grown = unary_union([Polygon(p).buffer(radius) for p in layout.obstacles])
    return arena.difference(grown)


def _is_rectangle(p: np.ndarray) -> bool:
    poly = Polygon(p)
    return poly.symmetric_difference(poly.minimum_rotated_rectangle).area < 1e-9


def _shoelace(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# --------------------------------------------------------------------------- invariants


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=ALL_IDS)
def test_obstacles_are_convex_ccw_nondegenerate(layout: Layout) -> None:
    for p in layout.obstacles:
        assert p.dtype == np.float64 and p.ndim == 2 and p.shape[1] == 2 and len(p) >= 3
        poly = Polygon(p)
        assert poly.is_valid
        assert poly.area > 0.05
        assert _shoelace(p) > 0.0  # counter-clockwise
        assert poly.symmetric_difference(poly.convex_hull).area < 1e-9
        assert is_convex_ccw(p)


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=ALL_IDS)
def test_obstacles_inside_arena_and_separated(layout: Layout) -> None:
    arena = box(0.0, 0.0, layout.width, layout.height)
    polys = [Polygon(p) for p in layout.obstacles]
    assert 4 <= len(polys) <= 9
    for poly in polys:
        assert arena.buffer(1e-9).contains(poly)
    for a, b in itertools.combinations(polys, 2):
        assert a.distance(b) >= MIN_GAP - 1e-9


@pytest.mark.parametrize("layout", GENERATED, ids=[f"gen{s}" for s in GENERATED_SEEDS])
def test_generated_obstacles_clear_of_walls(layout: Layout) -> None:
    walls = box(0.0, 0.0, layout.width, layout.height).exterior
    for p in layout.obstacles:
        assert Polygon(p).distance(walls) >= 1.0 - 1e-9
        assert 3 <= len(p) <= 7


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=ALL_IDS)
def test_free_space_connected_and_large(layout: Layout) -> None:
    free = _free_space(layout)
    assert free.geom_type == "Polygon", f"free space splits into {free.geom_type}"
    assert free.area / (layout.width * layout.height) >= MIN_FREE_FRACTION


@pytest.mark.parametrize("layout", ALL_LAYOUTS, ids=ALL_IDS)
def test_room_for_three_robots_and_fifteen_pedestrians(layout: Layout) -> None:
    # Grid points 1 m apart that a pedestrian disk fits on never overlap one another.
    free = _free_space(layout)
    xs = np.arange(0.5, layout.width, 1.0)
    ys = np.arange(0.5, layout.height, 1.0)
    spots = [(x, y) for x in xs for y in ys if free.covers(Point(x, y))]
    assert len(spots) >= 3 + 15


def test_corner_layout_has_wall_slabs() -> None:
    layout = training_layout("corner")
    walls = box(0.0, 0.0, layout.width, layout.height).exterior
    touching = [p for p in layout.obstacles if Polygon(p).distance(walls) == 0.0]
    assert len(touching) >= 3


def test_training_layout_sizes_and_shapes() -> None:
    sizes = {name: (lay.width, lay.height) for name, lay in TRAINING_LAYOUTS.items()}
    assert sizes == {"office": (12.0, 12.0), "corner": (10.0, 10.0), "hall": (15.0, 15.0)}
    for layout in TRAINING_LAYOUTS.values():
        rects = [p for p in layout.obstacles if _is_rectangle(p)]
        assert len(rects) >= len(layout.obstacles) - 1  # mostly rectangles...
        edges = np.concatenate([np.roll(p, -1, axis=0) - p for p in rects])
        assert np.all(np.min(np.abs(edges), axis=1) == 0.0)  # ...and axis-aligned


# --------------------------------------------------------------------------- generator


def test_generate_is_deterministic() -> None:
    a = generate_layout(np.random.default_rng(123))
    b = generate_layout(np.random.default_rng(123))
    assert a == b
    assert len(a.obstacles) == len(b.obstacles)
    for pa, pb in zip(a.obstacles, b.obstacles, strict=True):
        np.testing.assert_array_equal(pa, pb)
    assert generate_layout(np.random.default_rng(124)) != a


def test_generated_layouts_differ_across_seeds() -> None:
    keys = {(lay.width, lay.height, len(lay.obstacles)) for lay in GENERATED}
    assert len(keys) == len(GENERATED)


def test_generated_sizes_in_range() -> None:
    widths = np.array([lay.width for lay in GENERATED])
    heights = np.array([lay.height for lay in GENERATED])
    for v in (widths, heights):
        assert np.all((v >= 10.0) & (v <= 15.0))
        assert v.max() - v.min() > 3.0  # spread over the range, not a constant


def test_generated_shapes_are_diverse() -> None:
    polys = [p for lay in GENERATED for p in lay.obstacles]
    counts = {len(p) for p in polys}
    assert {3, 5, 6} <= counts  # triangles, pentagons, hexagons beyond quadrilaterals
    non_rect = [p for p in polys if not _is_rectangle(p)]
    assert len(non_rect) > len(polys) // 2
    edges = np.concatenate([np.roll(p, -1, axis=0) - p for p in polys])
    slanted = np.minimum(np.abs(edges[:, 0]), np.abs(edges[:, 1])) > 1e-3
    assert slanted.mean() > 0.9  # random orientations, unlike the axis-aligned training set
    diameters = [np.linalg.norm(p[:, None] - p[None], axis=-1).max() for p in polys]
    assert min(diameters) >= 0.5 - 1e-9 and max(diameters) <= 2.5 + 1e-9


def test_generate_respects_config() -> None:
    cfg = LayoutGeneratorConfig(size_range=(11.0, 11.0), n_obstacles=(5, 5))
    layout = generate_layout(np.random.default_rng(7), name="probe", config=cfg)
    assert (layout.name, layout.width, layout.height) == ("probe", 11.0, 11.0)
    assert len(layout.obstacles) == 5


@pytest.mark.parametrize("seed", range(4))
def test_generate_enforces_free_fraction_when_it_binds(seed: int) -> None:
    # Five 2-2.5 m obstacles in 10 x 10 m leave only ~58 % free unless the budget steps in.
    cfg = LayoutGeneratorConfig(
        size_range=(10.0, 10.0),
        n_obstacles=(5, 5),
        obstacle_size=(2.0, 2.5),
        min_free_fraction=0.6,
    )
    layout = generate_layout(np.random.default_rng(seed), config=cfg)
    free = _free_space(layout, cfg.agent_radius)
    assert free.geom_type == "Polygon"
    assert free.area / layout.area >= 0.6 - 1e-9


def test_generator_config_rejects_unsafe_gaps() -> None:
    with pytest.raises(ValueError, match="agent_radius"):
        LayoutGeneratorConfig(min_gap=0.5)


# --------------------------------------------------------------------------- API


def test_unknown_training_layout_lists_valid_names() -> None:
    with pytest.raises(ValueError) as err:
        training_layout("nope")
    for name in ("office", "corner", "hall"):
        assert name in str(err.value)
    assert training_layout("hall") is TRAINING_LAYOUTS["hall"]


@pytest.mark.parametrize("layout", [*TRAINING_LAYOUTS.values(), GENERATED[0]])
def test_dict_round_trip(layout: Layout) -> None:
    d = layout.to_dict()
    assert isinstance(d["obstacles"], list) and isinstance(d["obstacles"][0][0][0], float)
    assert isinstance(d["width"], float)
    again = Layout.from_dict(d)
    assert again == layout
    assert hash(again) == hash(layout)


def test_layout_validation() -> None:
    cw = np.array([[1.0, 1.0], [1.0, 2.0], [2.0, 2.0], [2.0, 1.0]])
    layout = Layout("cw", 5.0, 5.0, (cw,))
    assert _shoelace(layout.obstacles[0]) > 0.0  # reversed to CCW
    assert not layout.obstacles[0].flags.writeable
    with pytest.raises(ValueError, match="convex"):
        Layout("bad", 5.0, 5.0, (np.array([[1, 1], [3, 1], [2, 1.5], [2, 3]]),))
    with pytest.raises(ValueError, match="convex"):
        Layout("flat", 5.0, 5.0, (np.array([[1, 1], [2, 1], [3, 1]]),))
    with pytest.raises(ValueError, match="leaves the arena"):
        Layout("out", 5.0, 5.0, (cw + 3.5,))


def test_layout_segments() -> None:
    for layout in [*TRAINING_LAYOUTS.values(), *GENERATED[:5]]:
        seg = layout_segments(layout)
        n_edges = sum(len(p) for p in layout.obstacles)
        assert seg.shape == (4 + n_edges, 2, 2) and seg.dtype == np.float64
        walls = unary_union([LineString(s) for s in seg[:4]])
        assert walls.equals(box(0, 0, layout.width, layout.height).exterior)
        edges = unary_union([LineString(s) for s in seg[4:]])
        boundaries = unary_union([Polygon(p).exterior for p in obstacle_polygons(layout)])
        assert edges.equals(boundaries)


def test_point_clearance_matches_shapely() -> None:
    layout = training_layout("office")
    pts = np.random.default_rng(0).uniform(-0.5, 12.5, size=(300, 2))
    clearance = point_clearance(layout, pts)
    arena = box(0, 0, layout.width, layout.height)
    blocked = unary_union([Polygon(p) for p in layout.obstacles])
    boundary = unary_union([arena.exterior, blocked.boundary])
    for (x, y), c in zip(pts, clearance, strict=True):
        p = Point(x, y)
        expected = 0.0 if (not arena.covers(p) or blocked.covers(p)) else p.distance(boundary)
        assert c == pytest.approx(expected, abs=1e-9)


def test_polygon_helpers_match_shapely() -> None:
    rng = np.random.default_rng(5)
    for _ in range(50):
        pts = rng.uniform(0, 3, size=(8, 2))
        a = convex_hull(pts)
        b = convex_hull(rng.uniform(0, 3, size=(8, 2)) + rng.uniform(-4, 4, size=2))
        assert Polygon(a).equals(MultiPoint(pts).convex_hull) and _shoelace(a) > 0
        expected = Polygon(a).distance(Polygon(b))
        assert convex_polygon_distance(a, b) == pytest.approx(expected, abs=1e-9)
