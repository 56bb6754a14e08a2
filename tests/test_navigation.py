"""Tests for coopuq.sim.navigation against independent references.

shapely supplies the geometric predicates (buffers, containment, interior intersections,
distances), networkx the shortest paths on reference visibility graphs, and a square obstacle
gives path lengths worked out by hand.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, MultiPoint, Point, Polygon, box
from shapely.ops import unary_union

from coopuq.sim.navigation import (
    NavGraph,
    ensure_ccw,
    inflate_convex_polygon,
    is_convex_polygon,
    points_in_convex_polygons,
    polygon_signed_area,
    segments_clear,
)

SQUARE = np.array([[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]])
UNIT = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
INTERIOR = "T********"  # DE-9IM: the interiors of the two geometries meet


def random_convex(rng: np.random.Generator, center, size: float) -> np.ndarray:
    """(K, 2) convex polygon: the hull of random points, in a random orientation."""
    pts = np.asarray(center) + rng.uniform(-size, size, size=(int(rng.integers(3, 9)), 2))
    hull = np.asarray(MultiPoint(pts).convex_hull.exterior.coords)[:-1]
    return hull[::-1].copy() if rng.random() < 0.5 else hull


def random_layout(rng: np.random.Generator, n: int, width: float = 10.0, height: float = 8.0):
    """n convex obstacles with at least 0.2 m between any two (their inflations may overlap)."""
    out: list[np.ndarray] = []
    while len(out) < n:
        p = random_convex(rng, rng.uniform([0.8, 0.8], [width - 0.8, height - 0.8]), 1.0)
        if all(Polygon(p).distance(Polygon(q)) > 0.2 for q in out):
            out.append(p)
    return out


def _clear_lines(a: np.ndarray, b: np.ndarray, polygons) -> np.ndarray:
    """(L,) bool: segments a (L, 2) → b (L, 2) whose interiors miss every polygon's interior."""
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    return ~shapely.relate_pattern(lines[:, None], np.asarray(polygons)[None, :], INTERIOR).any(1)


class ReferenceGraph:
    """Visibility graph of nodes (N, 2) among shapely polygons, with networkx Dijkstra."""

    def __init__(self, nodes: np.ndarray, polygons, lo, hi):
        self.nodes, self.polygons = nodes, list(polygons)
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.graph = nx.Graph()
        self.graph.add_nodes_from(range(len(nodes)))
        i, j = np.triu_indices(len(nodes), 1)
        ok = _clear_lines(nodes[i], nodes[j], self.polygons)
        for a, b in zip(i[ok], j[ok], strict=True):
            self.graph.add_edge(int(a), int(b), weight=float(np.hypot(*(nodes[a] - nodes[b]))))

    def is_free(self, p) -> bool:
        in_box = bool(np.all(p >= self.lo) and np.all(p <= self.hi))
        return in_box and not any(q.contains_properly(Point(p)) for q in self.polygons)

    def length(self, start, goal) -> float:
        g = self.graph.copy()
        for name, p in (("s", start), ("g", goal)):
            ok = _clear_lines(np.broadcast_to(p, self.nodes.shape), self.nodes, self.polygons)
            for k in np.flatnonzero(ok):
                g.add_edge(name, int(k), weight=float(np.hypot(*(self.nodes[k] - p))))
        if _clear_lines(start[None], goal[None], self.polygons)[0]:
            g.add_edge("s", "g", weight=float(np.hypot(*(goal - start))))
        try:
            return nx.dijkstra_path_length(g, "s", "g")
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            return math.inf


def same_nodes_reference(graph: NavGraph, shrink: float = 0.0) -> ReferenceGraph:
    """The graph's own nodes and inflated polygons (shrunk a hair to plan from their edges)."""
    c = graph.clearance
    hi = (graph.width - c, graph.height - c)
    polys = [Polygon(p).buffer(-shrink, join_style="mitre") for p in graph.inflated]
    return ReferenceGraph(graph.nodes, polys, (c, c), hi)


def buffered_reference(obstacles, width, height, radius) -> ReferenceGraph:
    """Around shapely buffers (32 segments per circle), with their own, slightly grown nodes."""
    polys = [Polygon(o).buffer(radius, quad_segs=8) for o in obstacles]
    rings = [
        np.asarray(Polygon(o).buffer(radius + 1e-6, quad_segs=8).exterior.coords)[:-1]
        for o in obstacles
    ]
    nodes = np.concatenate(rings)
    lo, hi = (radius, radius), (width - radius, height - radius)
    ref = ReferenceGraph(np.zeros((0, 2)), polys, lo, hi)
    return ReferenceGraph(nodes[[ref.is_free(p) for p in nodes]], polys, lo, hi)


def polyline_length(start, path) -> float:
    pts = np.vstack([start, path])
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


def assert_safe(graph: NavGraph, obstacles, start, path, tol: float = 1e-6) -> None:
    """Every leg keeps the clearance from every original obstacle and stays in the free arena."""
    c, w, h = graph.clearance, graph.width, graph.height
    assert np.all(path >= c - 1e-9) and np.all(path <= np.array([w, h]) - c + 1e-9)
    pts = np.vstack([start, path])
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        leg = LineString([a, b]) if np.any(a != b) else Point(a)
        for o in obstacles:
            assert leg.distance(Polygon(o)) >= c - tol


# --------------------------------------------------------------------------- polygons


def test_signed_area_and_orientation():
    assert polygon_signed_area(UNIT) == pytest.approx(1.0)
    assert polygon_signed_area(UNIT[::-1]) == pytest.approx(-1.0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        p = random_convex(rng, (0.0, 0.0), 2.0) + 1e4  # far from the origin
        assert abs(polygon_signed_area(p)) == pytest.approx(Polygon(p).area, rel=1e-9)
        ccw = ensure_ccw(p)
        assert ccw.dtype == np.float64 and polygon_signed_area(ccw) > 0
        assert Polygon(ccw).equals(Polygon(p))
    cw = UNIT[::-1].astype(np.int64)
    out = ensure_ccw(cw)
    assert out.dtype == np.float64 and polygon_signed_area(out) > 0
    same = ensure_ccw(UNIT)
    assert np.array_equal(same, UNIT) and same is not UNIT


@pytest.mark.parametrize(
    "vertices, expected",
    [
        (UNIT, True),
        (UNIT[::-1], True),  # clockwise
        ([[0, 0], [2, 0], [1, 3]], True),
        (np.vstack([UNIT, UNIT[:1]]), True),  # closing copy of the first vertex
        ([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], False),  # L shape
        ([[0, 0], [2, 1], [0, 2], [0.5, 1]], False),  # arrow head
        ([[0, 0], [1, 1], [1, 0], [0, 1]], False),  # bow-tie
        ([[0, 0], [0.5, 0], [1, 0], [1, 1], [0, 1]], False),  # collinear vertex on an edge
        ([[0, 0], [1, 1], [2, 2]], False),  # all collinear
        ([[0, 0], [1, 0], [1, 0]], False),  # two distinct vertices
        ([[1, 1], [1, 1], [1, 1], [1, 1]], False),
        ([[0, 0], [1, 0]], False),
    ],
)
def test_is_convex_polygon_hand_cases(vertices, expected):
    assert is_convex_polygon(np.asarray(vertices, dtype=float)) is expected


def test_pentagram_is_not_convex():
    k = np.arange(5) * 4 * np.pi / 5  # every other vertex of a pentagon: all turns alike
    star = np.stack([np.cos(k), np.sin(k)], axis=1)
    assert not is_convex_polygon(star)
    pentagon = star[[0, 3, 1, 4, 2]]
    assert is_convex_polygon(pentagon)


@pytest.mark.parametrize("arc_segments", [4, 8, 16])
def test_inflation_contains_the_buffer_and_is_tight(arc_segments):
    rng = np.random.default_rng(arc_segments)
    for _ in range(15):
        poly = random_convex(rng, (0.0, 0.0), 1.5)
        radius = float(rng.uniform(0.05, 0.8))
        out = inflate_convex_polygon(poly, radius, arc_segments)
        assert is_convex_polygon(out) and polygon_signed_area(out) > 0
        exact = Polygon(poly).buffer(radius, quad_segs=64)  # inscribed in the exact sum
        assert exact.difference(Polygon(out)).area <= 1e-9
        bound = radius * (1 / math.cos(math.pi / arc_segments) - 1)
        chord = radius * (1 - math.cos(math.pi / 256))  # the buffer's own shortfall
        assert shapely.hausdorff_distance(Polygon(out), exact) <= bound + chord + 1e-9


def test_inflation_of_a_square_by_hand():
    out = inflate_convex_polygon(SQUARE, 0.5, arc_segments=4)
    assert Polygon(out).equals(box(3.5, 3.5, 6.5, 6.5))
    t = math.tan(math.pi / 8)
    octagon = inflate_convex_polygon(SQUARE[::-1], 0.5, arc_segments=8)
    assert len(octagon) == 8
    assert Polygon(octagon).area == pytest.approx(9.0 - 2 * (0.5 - 0.5 * t) ** 2)
    assert np.array_equal(inflate_convex_polygon(SQUARE, 0.0), SQUARE)


def test_inflation_rejects_bad_input():
    with pytest.raises(ValueError):
        inflate_convex_polygon(UNIT, -0.1)
    with pytest.raises(ValueError):
        inflate_convex_polygon([[0, 0], [1, 1], [2, 2]], 0.1)


# --------------------------------------------------------------------------- predicates


def test_points_in_polygons_match_shapely():
    rng = np.random.default_rng(1)
    polys = [random_convex(rng, rng.uniform(1, 4, 2), 1.2) for _ in range(5)]
    pts = rng.uniform(-0.5, 5.5, size=(3000, 2))
    ref = shapely.contains_properly(
        np.array([Polygon(p) for p in polys])[None, :], shapely.points(pts)[:, None]
    ).any(axis=1)
    got = points_in_convex_polygons(pts, polys)
    assert got.shape == (3000,) and got.dtype == bool
    assert np.array_equal(got, ref)
    assert 100 < ref.sum() < 2900


def test_points_on_the_boundary_are_not_inside():
    edges_mid = (UNIT + np.roll(UNIT, -1, axis=0)) / 2
    probes = np.vstack([UNIT, edges_mid, [[0.5, 0.5], [0.5, 1e-6], [0.5, -1e-6]]])
    for poly in (UNIT, UNIT[::-1]):
        got = points_in_convex_polygons(probes, [poly])
        assert got.tolist() == [False] * 8 + [True, True, False]
    assert not points_in_convex_polygons(probes, []).any()


def test_segments_clear_match_shapely():
    rng = np.random.default_rng(2)
    polys = [random_convex(rng, rng.uniform(1, 4, 2), 1.0) for _ in range(4)]
    starts = rng.uniform(-0.5, 5.5, size=(2000, 2))
    ends = starts + rng.normal(0.0, 1.5, size=(2000, 2))
    lines = shapely.linestrings(np.stack([starts, ends], axis=1))
    shp = np.array([Polygon(p) for p in polys])
    ref = ~shapely.relate_pattern(lines[:, None], shp[None, :], INTERIOR).any(axis=1)
    got = segments_clear(starts, ends, polys)
    assert got.shape == (2000,) and np.array_equal(got, ref)
    graph = NavGraph(polys, 20.0, 20.0, 0.0)  # the same polygons, as the graph's margins
    assert np.array_equal(graph.segments_clear(starts, ends), ref)
    assert 100 < ref.sum() < 1900


@pytest.mark.parametrize(
    "a, b, clear",
    [
        ((0, 0), (1, 0), True),  # along an edge
        ((-1, 0), (2, 0), True),  # along an edge, beyond both ends
        ((0, 2), (2, 0), True),  # through the corner (1, 1) only
        ((0.5, -1), (0.5, 0), True),  # ends on the boundary
        ((2, 2), (3, 3), True),  # far away
        ((1.5, 0.5), (1.5, 0.5), True),  # a point outside
        ((1, 0.5), (1, 0.5), True),  # a point on the boundary
        ((0.5, 0), (0.5, 0.5), False),  # from the boundary inwards
        ((0.2, 0.2), (0.8, 0.8), False),  # inside
        ((-1, 0.5), (2, 0.5), False),  # crossing
        ((0, 0), (1, 1), False),  # diagonal, corner to corner
        ((0.5, 0.5), (0.5, 0.5), False),  # a point inside
        ((-1, 1e-12), (2, 1e-12), True),  # grazing by less than the tolerance
        ((-1, 1e-6), (2, 1e-6), False),
    ],
)
def test_segments_clear_hand_cases(a, b, clear):
    exact = abs(a[1]) not in (1e-12, 1e-6)  # the grazing cases depend on the tolerance
    for poly in (UNIT, UNIT[::-1]):
        for tol in (1e-9, 0.0) if exact else (1e-9,):
            got = segments_clear(np.array([a], float), np.array([b], float), [poly], tol=tol)
            assert got.tolist() == [clear]


def test_segment_along_a_rotated_edge_is_clear():
    rng = np.random.default_rng(3)
    for _ in range(50):
        poly = random_convex(rng, rng.uniform(-100, 100, 2), 3.0)
        a, b = poly[0], poly[1]
        assert segments_clear(a[None], b[None], [poly])[0]
        assert segments_clear(a[None], (2 * b - a)[None], [poly])[0]
        assert not segments_clear(a[None], poly[2:3], [poly])[0] or len(poly) == 3


# --------------------------------------------------------------------------- navigation graph


@pytest.mark.parametrize("arc_segments", [4, 8])
def test_path_around_a_square_by_hand(arc_segments):
    graph = NavGraph([SQUARE], 10.0, 10.0, 0.5, arc_segments=arc_segments)
    start, goal = np.array([1.0, 5.0]), np.array([9.0, 5.0])
    path = graph.shortest_path(start, goal)
    # the two corners of the inflated square on the far side of y = 5 (either side: a tie)
    if arc_segments == 4:  # inflated to the square [3.5, 6.5]^2
        corners = np.array([[3.5, 6.5], [6.5, 6.5]])
        expected = 2 * math.hypot(2.5, 1.5) + 3.0
    else:  # an octagon: tangent cuts at 45 degrees end 0.5 * tan(22.5 deg) past the corners
        s = 0.5 * math.tan(math.pi / 8)
        corners = np.array([[4 - s, 6.5], [6 + s, 6.5]])
        expected = 2 * math.hypot(3 - s, 1.5) + 2 + 2 * s
    if path[0, 1] < 5:
        corners[:, 1] = 10 - corners[:, 1]
    assert path.shape == (3, 2)
    np.testing.assert_allclose(path[:2], corners, atol=1e-6)
    assert np.array_equal(path[-1], goal)
    assert graph.path_length(start, goal) == pytest.approx(expected, abs=1e-6)
    assert polyline_length(start, path) == pytest.approx(expected, abs=1e-6)
    assert_safe(graph, [SQUARE], start, path)


def test_goal_in_sight_is_the_only_waypoint():
    graph = NavGraph([SQUARE], 10.0, 10.0, 0.5)
    path = graph.shortest_path([1.0, 1.0], [9.0, 1.0])
    assert np.array_equal(path, [[9.0, 1.0]])
    assert graph.path_length([1.0, 1.0], [9.0, 1.0]) == pytest.approx(8.0)
    # along the inflated edge x = 3.5, touching it all the way
    assert np.array_equal(graph.shortest_path([3.5, 4.5], [3.5, 5.5]), [[3.5, 5.5]])
    empty = NavGraph([], 10.0, 10.0, 0.3)
    assert len(empty.nodes) == 0
    assert np.array_equal(empty.shortest_path([1, 1], [5, 5]), [[5.0, 5.0]])


@pytest.mark.parametrize("seed", range(6))
def test_random_layouts_match_reference_graphs(seed):
    rng = np.random.default_rng(100 + seed)
    width, height, radius = 10.0, 8.0, float(rng.uniform(0.2, 0.45))
    obstacles = random_layout(rng, 4, width, height)
    graph = NavGraph(obstacles, width, height, radius)
    same = same_nodes_reference(graph)
    # shapely's buffers are inscribed in the exact disk sums, which the inflation contains and
    # exceeds by at most a factor 1/cos(pi/8) in radius: smaller buffers give shorter paths,
    # buffers grown past the inflation give longer ones
    lower = buffered_reference(obstacles, width, height, radius)
    grown = radius / math.cos(math.pi / 8) / math.cos(math.pi / 32) + 1e-6
    upper = buffered_reference(obstacles, width, height, grown)
    checked = bounded = bent = 0
    for start, goal in graph.sample_free(rng, 24).reshape(12, 2, 2):
        length = graph.path_length(start, goal)
        assert length == pytest.approx(same.length(start, goal), abs=1e-6)
        if math.isinf(length):
            continue
        path = graph.shortest_path(start, goal)
        bent += len(path) > 1
        assert np.array_equal(path[-1], goal)
        assert polyline_length(start, path) == pytest.approx(length, abs=1e-9)
        assert_safe(graph, obstacles, start, path)
        legs = np.vstack([start, path[:-1]]), path
        assert segments_clear(*legs, graph.inflated).all() and graph.segments_clear(*legs).all()
        assert length >= lower.length(start, goal) - 1e-4
        if upper.is_free(start) and upper.is_free(goal):
            assert length <= upper.length(start, goal) + 1e-6
            bounded += 1
        checked += 1
    assert checked >= 6 and bounded >= 3 and bent >= 2


@pytest.mark.parametrize("seed", range(3))
def test_random_starts_inside_margins(seed):
    rng = np.random.default_rng(200 + seed)
    obstacles = random_layout(rng, 4)
    graph = NavGraph(obstacles, 10.0, 8.0, 0.4)
    # from an edge of the margin, the exact predicates of an unshrunk reference see every
    # segment as grazing the interior by rounding
    same = same_nodes_reference(graph, shrink=1e-8)
    margins = unary_union([Polygon(p) for p in graph.inflated]).difference(
        unary_union([Polygon(o) for o in obstacles])
    )
    pts = rng.uniform(0.0, [10.0, 8.0], size=(400, 2))
    starts = pts[shapely.contains_xy(margins, pts[:, 0], pts[:, 1])][:8]
    goals = graph.sample_free(rng, len(starts))
    assert len(starts) == 8
    for start, goal in zip(starts, goals, strict=True):
        projected = graph.nearest_free(start)
        if math.isinf(same.length(projected, goal)):
            continue
        path = graph.shortest_path(start, goal)
        assert np.array_equal(path[0], projected)
        expected = math.hypot(*(projected - start)) + same.length(projected, goal)
        assert graph.path_length(start, goal) == pytest.approx(expected, abs=1e-6)
        assert_safe(graph, obstacles, path[0], path[1:])


def test_layout_with_overlapping_margins_and_walls():
    # two boxes 0.2 m apart and a third against the wall: their 0.3 m margins close both gaps
    obstacles = [
        np.array(b)
        for b in (
            [[3, 2], [4, 2], [4, 6], [3, 6]],
            [[4.2, 2], [5.2, 2], [5.2, 6], [4.2, 6]],
            [[7, 0], [8, 0], [8, 3], [7, 3]],
        )
    ]
    graph = NavGraph(obstacles, 10.0, 8.0, 0.3)
    start, goal = np.array([1.0, 4.0]), np.array([9.0, 1.0])
    path = graph.shortest_path(start, goal)
    assert_safe(graph, obstacles, start, path)
    ref = same_nodes_reference(graph).length(start, goal)
    assert graph.path_length(start, goal) == pytest.approx(ref, abs=1e-6)


def test_goal_not_in_free_space_raises():
    graph = NavGraph([SQUARE], 10.0, 10.0, 0.5)
    for goal in ([5.0, 5.0], [3.7, 5.0], [0.2, 5.0], [11.0, 5.0]):
        with pytest.raises(ValueError, match=r"goal \(.*\) is not in free space"):
            graph.shortest_path([1.0, 1.0], goal)
        with pytest.raises(ValueError, match="goal"):
            graph.path_length([1.0, 1.0], goal)


def test_unreachable_goal():
    wall = np.array([[4.0, 0.0], [5.0, 0.0], [5.0, 4.0], [4.0, 4.0]])
    graph = NavGraph([wall], 10.0, 4.0, 0.3)
    assert math.isinf(graph.path_length([1.0, 2.0], [8.0, 2.0]))
    with pytest.raises(ValueError, match="not reachable"):
        graph.shortest_path([1.0, 2.0], [8.0, 2.0])


def test_start_inside_a_margin_is_projected_first():
    graph = NavGraph([SQUARE], 10.0, 10.0, 0.5)
    start, goal = np.array([3.6, 5.0]), np.array([9.0, 5.0])
    assert not graph.is_free(start[None])[0]
    path = graph.shortest_path(start, goal)
    np.testing.assert_allclose(path[0], [3.5, 5.0], atol=1e-12)
    assert np.array_equal(path[0], graph.nearest_free(start))
    rest = graph.path_length(path[0], goal)
    assert graph.path_length(start, goal) == pytest.approx(0.1 + rest, abs=1e-12)
    np.testing.assert_allclose(path[1:], graph.shortest_path(path[0], goal), atol=0)
    assert_safe(graph, [SQUARE], path[0], path[1:])
    # a start that sits on the margin's edge or just outside needs no projection
    for x in (3.5, 3.5 - 5e-8, 3.5 + 5e-10):
        p = graph.shortest_path([x, 5.0], goal)
        assert len(p) == 4 and np.array_equal(p[-1], goal)
        assert graph.path_length([x, 5.0], goal) == pytest.approx(rest, abs=1e-6)


def test_nearest_free_matches_shapely():
    rng = np.random.default_rng(7)
    width, height, radius = 10.0, 8.0, 0.4
    obstacles = random_layout(rng, 5, width, height)
    obstacles.append(np.array([[4.2, 7.6], [5.8, 7.6], [5.8, 8.0], [4.2, 8.0]]))  # on the wall
    graph = NavGraph(obstacles, width, height, radius)
    free = box(radius, radius, width - radius, height - radius).difference(
        unary_union([Polygon(p) for p in graph.inflated])
    )
    pts = rng.uniform(-0.5, [width + 0.5, height + 0.5], size=(300, 2))
    for p in pts:
        q = graph.nearest_free(p)
        assert q.shape == (2,) and graph.is_free(q[None])[0]
        assert math.hypot(*(q - p)) == pytest.approx(free.distance(Point(p)), abs=1e-9)
    inside = pts[~graph.is_free(pts)]
    assert len(inside) > 30


def test_nearest_free_at_the_meeting_of_two_margins():
    a = np.array([[3.0, 3.0], [4.0, 3.0], [4.0, 5.0], [3.0, 5.0]])
    b = np.array([[4.2, 3.0], [5.2, 3.0], [5.2, 4.6], [4.2, 4.6]])
    graph = NavGraph([a, b], 10.0, 8.0, 0.3, arc_segments=4)
    # margins [2.7, 4.3] x [2.7, 5.3] and [3.9, 5.5] x [2.7, 4.9]: the right edge of the first
    # meets the top edge of the second at (4.3, 4.9), the free point nearest to (4.1, 4.8)
    np.testing.assert_allclose(graph.nearest_free([4.1, 4.8]), [4.3, 4.9], atol=1e-12)
    free = box(0.3, 0.3, 9.7, 7.7).difference(unary_union([Polygon(p) for p in graph.inflated]))
    for p in ([4.1, 4.0], [4.0, 3.0], [3.0, 5.0]):
        q = graph.nearest_free(p)
        assert math.hypot(*(q - p)) == pytest.approx(free.distance(Point(p)), abs=1e-12)


def test_sample_free_is_uniform_free_and_seeded():
    rng_layout = np.random.default_rng(11)
    obstacles = random_layout(rng_layout, 5)
    graph = NavGraph(obstacles, 10.0, 8.0, 0.35)
    a = graph.sample_free(np.random.default_rng(5), 4000)
    b = graph.sample_free(np.random.default_rng(5), 4000)
    assert a.shape == (4000, 2) and np.array_equal(a, b)
    assert graph.is_free(a).all()
    assert graph.sample_free(np.random.default_rng(5)).shape == (1, 2)
    free = box(0.35, 0.35, 9.65, 7.65).difference(unary_union([Polygon(p) for p in graph.inflated]))
    left = box(0.0, 0.0, 5.0, 8.0)
    share = free.intersection(left).area / free.area
    assert np.mean(a[:, 0] < 5.0) == pytest.approx(share, abs=0.03)


def test_construction_is_deterministic():
    obstacles = random_layout(np.random.default_rng(12), 6)
    g1, g2 = NavGraph(obstacles, 10.0, 8.0, 0.3), NavGraph(obstacles, 10.0, 8.0, 0.3)
    assert np.array_equal(g1.nodes, g2.nodes) and np.array_equal(g1.dist, g2.dist)
    pts = g1.sample_free(np.random.default_rng(0), 20)
    for s, t in pts.reshape(10, 2, 2):
        if math.isfinite(g1.path_length(s, t)):
            assert np.array_equal(g1.shortest_path(s, t), g2.shortest_path(s, t))


def test_bad_clearance_raises():
    with pytest.raises(ValueError):
        NavGraph([SQUARE], 10.0, 10.0, 5.0)
    with pytest.raises(ValueError):
        NavGraph([SQUARE], 10.0, 10.0, -0.1)
