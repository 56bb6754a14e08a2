"""Shortest paths among inflated convex obstacles: the simulator's NavMesh stand-in.

Pedestrians (and the NavMesh baseline robot) walk shortest paths on the visibility graph of the
static obstacles inflated by the agent's radius. Inflation over-approximates the Minkowski sum
with a disk by tangent lines, so a path that avoids the inflated polygons keeps at least the
radius from every obstacle. Nodes are the inflated vertices, moved a hair outward so that paths
along an edge are not blocked by rounding. A shortest path only bends around a corner, so an
edge that would arrive at a corner heading into its polygon is never kept; all-pairs distances
and next hops are precomputed at construction, and a query only looks for the nodes that its
start and its goal can head to first.

Polygons are (K, 2) float arrays of vertices in either orientation; the arena is [0, W] x [0, H].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path as _all_pairs_shortest_path

# ensure_ccw, is_convex_polygon and polygon_signed_area are the geometry helpers, named here too
from coopuq.geometry import convex_hull, ensure_ccw, is_convex_polygon  # noqa: F401
from coopuq.geometry import signed_area as polygon_signed_area  # noqa: F401

NODE_OFFSET = 1e-7  # m: nodes sit this far outside their inflated polygon's edges
TOL = 1e-9  # m: penetrations up to this depth count as touching


def _outward_normals(ccw: np.ndarray) -> np.ndarray:
    """(K, 2) unit outward normals of the edges v_i → v_{i+1} of a CCW polygon."""
    e = np.roll(ccw, -1, axis=0) - ccw
    return np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(*e.T)[:, None]


def inflate_convex_polygon(
    vertices: np.ndarray, radius: float, arc_segments: int = 8
) -> np.ndarray:
    """(K', 2) CCW convex polygon containing the polygon's Minkowski sum with a disk.

    Every edge is pushed out by `radius`; at each corner the arc between the adjacent normals is
    split into equal sub-arcs of at most 2π/arc_segments and replaced by its tangent lines, so
    the result is the intersection of supporting half-planes of the exact sum and exceeds it by
    at most radius·(1/cos(π/arc_segments) − 1). A non-convex input is replaced by its hull.
    """
    if radius < 0 or arc_segments < 3:
        raise ValueError(f"need radius >= 0 and arc_segments >= 3, got {radius}, {arc_segments}")
    hull = convex_hull(vertices, tol=0.0)
    if len(hull) < 3:
        raise ValueError(f"degenerate polygon: {np.asarray(vertices).tolist()}")
    if radius == 0:
        return hull
    angle = np.arctan2(*_outward_normals(hull)[:, ::-1].T)  # of edge i's normal
    before = np.roll(angle, 1)  # normal of the edge that ends at vertex i
    turn = np.mod(angle - before, 2.0 * math.pi)  # exterior angle at vertex i, in (0, π)
    pieces = np.maximum(1, np.ceil(turn * arc_segments / (2.0 * math.pi) - 1e-9)).astype(int)
    corner = np.repeat(np.arange(len(hull)), pieces)
    j = np.arange(len(corner)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    sub = (turn / pieces)[corner]
    a = before[corner] + sub * (j + 0.5)
    reach = radius / np.cos(sub / 2.0)
    return hull[corner] + reach[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)


class _Packed(NamedTuple):
    """M convex polygons padded to K vertices, flattened vertex-major (row k·M + m).

    A point p is strictly inside polygon m iff n·p < c for all of its K edge half-planes.
    """

    normals: np.ndarray  # (K·M, 2) unit outward edge normals; 0 for zero-length edges
    offsets: np.ndarray  # (K·M, 1) n·v of the edge's first vertex; 1 for zero-length edges
    vertices: np.ndarray  # (K·M, 2)
    k: int
    m: int


def _pack(polygons: Sequence[np.ndarray]) -> _Packed:
    """Pack polygons of either orientation; padding repeats the first vertex."""
    m = len(polygons)
    k = max((len(p) for p in polygons), default=1)
    v = np.empty((k, m, 2))
    for i, p in enumerate(polygons):
        p = np.asarray(p, dtype=np.float64)
        v[: len(p), i] = p
        v[len(p) :, i] = p[0]
    e = np.roll(v, -1, axis=0) - v
    length = np.hypot(e[..., 0], e[..., 1])
    orient = np.sign(np.sum(v[..., 0] * e[..., 1] - v[..., 1] * e[..., 0], axis=0))  # of area
    ok = length > 0
    scale = np.divide(orient, length, out=np.zeros_like(length), where=ok)
    n = np.stack([e[..., 1], -e[..., 0]], axis=-1) * scale[..., None]
    c = np.where(ok, np.sum(n * v, axis=-1), 1.0)
    return _Packed(n.reshape(-1, 2), c.reshape(-1, 1), v.reshape(-1, 2), k, m)


# Reductions below call the ufuncs directly: the ndarray methods add microseconds per call, and
# `NavGraph.shortest_path` is on the simulator's hot path.
_any, _all = np.logical_or.reduce, np.logical_and.reduce


def _inside(points: np.ndarray, packed: _Packed, tol: float) -> np.ndarray:
    """(P,) bool: points (P, 2) deeper than `tol` inside any packed polygon."""
    s = packed.normals @ points.T - packed.offsets
    return _any(_all((s < -tol).reshape(packed.k, packed.m, len(points)), axis=0), axis=0)


def _blocked(starts: np.ndarray, ends: np.ndarray, packed: _Packed, tol: float) -> np.ndarray:
    """(Q,) bool: segments (Q or 1, 2) → (Q, 2) entering a packed polygon deeper than tol.

    Separating axes: a segment misses a convex polygon's interior iff it lies on the outer side
    of one edge line, or the whole polygon lies on one side of the segment's line (a degenerate
    segment has no line and is a point).
    """
    shape = (packed.k, packed.m, len(ends))
    ns, ne = packed.normals @ starts.T, packed.normals @ ends.T
    outside = _any((np.minimum(ns, ne) >= packed.offsets - tol).reshape(shape), axis=0)
    dx, dy = ends[:, 0] - starts[:, 0], ends[:, 1] - starts[:, 1]
    perp = np.stack([-dy, dx])
    side = (packed.vertices @ perp - (starts[:, 1] * dx - starts[:, 0] * dy)).reshape(shape)
    slack = tol * np.hypot(dx, dy)
    hi, lo = np.maximum.reduce(side, axis=0), np.minimum.reduce(side, axis=0)
    beside = ((hi <= slack) | (lo >= -slack)) & ((dx != 0) | (dy != 0))
    return ~_all(outside | beside, axis=0)


def points_in_convex_polygons(
    points: np.ndarray, polygons: Sequence[np.ndarray], tol: float = TOL
) -> np.ndarray:
    """(P,) bool: which (P, 2) points lie strictly inside (deeper than tol) any convex polygon."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return _inside(pts, _pack(polygons), tol)


def segments_clear(
    starts: np.ndarray, ends: np.ndarray, polygons: Sequence[np.ndarray], tol: float = TOL
) -> np.ndarray:
    """(Q,) bool: which segments (Q, 2) → (Q, 2) avoid the interior of every convex polygon.

    Touching a vertex, running along an edge or ending on the boundary counts as clear, and so
    does grazing the interior by at most `tol`.
    """
    s = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    e = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    return ~_blocked(s, e, _pack(polygons), tol)


def _offset_vertices(ccw: np.ndarray, offset: float) -> np.ndarray:
    """(K, 2) vertices of a CCW polygon moved so that both adjacent edges are `offset` away."""
    n_after = _outward_normals(ccw)
    n_before = np.roll(n_after, 1, axis=0)
    w = (n_before + n_after) / (1.0 + np.sum(n_before * n_after, axis=1))[:, None]
    return ccw + offset * w


def _behind_corner(
    d: np.ndarray, length: np.ndarray, to_prev: np.ndarray, to_next: np.ndarray
) -> np.ndarray:
    """(...,) bool: arriving at a corner along d (..., 2) would head straight into its polygon.

    d = corner − p has length `length`; to_prev, to_next (..., 2) point from the corner to its
    polygon neighbours (counter-clockwise). True when d lies inside the corner's interior cone
    by more than TOL (both neighbours that far on either side of the line): a shortest path
    bends around a corner, so it never passes a corner from p in such a direction.
    """
    scale = 1.0 / (length + 1e-300)
    left = (to_next[..., 0] * d[..., 1] - to_next[..., 1] * d[..., 0]) * scale
    right = (d[..., 0] * to_prev[..., 1] - d[..., 1] * to_prev[..., 0]) * scale
    return (left > TOL) & (right > TOL)


def _edge_intersections(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(X, 2) intersection points of all pairs of non-parallel segments a (E, 2) → b (E, 2)."""
    r = b - a
    denom = r[:, None, 0] * r[None, :, 1] - r[:, None, 1] * r[None, :, 0]
    q = a[None, :, :] - a[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (q[..., 0] * r[None, :, 1] - q[..., 1] * r[None, :, 0]) / denom
        u = (q[..., 0] * r[:, None, 1] - q[..., 1] * r[:, None, 0]) / denom
    ok = (denom != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    i, j = np.nonzero(np.triu(ok, 1))
    return a[i] + t[i, j, None] * r[i]


def _as_point(p: np.ndarray) -> np.ndarray:
    """(2,) float64 view of a point given as any 2-element array-like."""
    return np.asarray(p, dtype=np.float64).reshape(2)


class NavGraph:
    """Visibility graph of obstacles inflated by `clearance`, in the arena [0, W] x [0, H].

    Free space is the box [c, W − c] x [c, H − c] minus the interiors of the inflated polygons
    (boundaries are free). Nodes (N, 2) are the inflated vertices, moved NODE_OFFSET outward,
    that are free; `dist` (N, N) holds node-to-node shortest distances (inf if unreachable).
    """

    def __init__(
        self,
        obstacles: Sequence[np.ndarray],
        width: float,
        height: float,
        clearance: float,
        arc_segments: int = 8,
    ):
        self.width, self.height, self.clearance = float(width), float(height), float(clearance)
        if clearance < 0 or 2 * clearance >= min(width, height):
            raise ValueError(f"clearance {clearance} leaves no room in a {width} x {height} arena")
        self.inflated: list[np.ndarray] = [
            inflate_convex_polygon(o, clearance, arc_segments) for o in obstacles
        ]
        self._lo = np.full(2, self.clearance)
        self._hi = np.array([self.width, self.height]) - self.clearance
        self._packed = _pack(self.inflated)
        self._build_nodes()
        self._build_graph()
        self._build_corners()

    def _build_nodes(self) -> None:
        rings = self.inflated or [np.zeros((0, 2))]
        corners = np.concatenate(rings)
        nodes = np.concatenate([_offset_vertices(r, NODE_OFFSET) for r in self.inflated] or rings)
        to_prev = np.concatenate([np.roll(r, 1, axis=0) - r for r in rings])
        to_next = np.concatenate([np.roll(r, -1, axis=0) - r for r in rings])
        keep = self.is_free(nodes)
        self.nodes: np.ndarray = nodes[keep]
        self._corner, self._to_prev, self._to_next = corners[keep], to_prev[keep], to_next[keep]

    def _build_graph(self) -> None:
        n = len(self.nodes)
        d = self.nodes[None, :, :] - self.nodes[:, None, :]
        length = np.hypot(d[..., 0], d[..., 1])
        c = self._corner[:, None, :] - self._corner[None, :, :]  # c[i, j] = corner i − corner j
        useless = _behind_corner(c, length, self._to_prev[:, None], self._to_next[:, None])
        useless |= _behind_corner(-c, length, self._to_prev[None], self._to_next[None])
        i, j = np.nonzero(np.triu(~useless, 1))
        clear = ~_blocked(self.nodes[i], self.nodes[j], self._packed, TOL)
        i, j = i[clear], j[clear]
        graph = csr_matrix((length[i, j], (i, j)), shape=(n, n))
        if n:
            dist, pred = _all_pairs_shortest_path(
                graph, method="D", directed=False, return_predecessors=True
            )
        else:
            dist, pred = np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int32)
        self.dist: np.ndarray = dist
        # pred[j, i] is i's predecessor on the way from j, i.e. the next hop from i towards j.
        self._next_hop = np.ascontiguousarray(pred.T)

    def _build_corners(self) -> None:
        """Edges of the free space's boundary and the free points where two of them meet."""
        (x0, y0), (x1, y1) = self._lo, self._hi
        box = np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
        rings = [*self.inflated, box]
        self._edge_a = np.concatenate(rings)
        self._edge_b = np.concatenate([np.roll(r, -1, axis=0) for r in rings])
        corners = np.concatenate([self._edge_a, _edge_intersections(self._edge_a, self._edge_b)])
        self._corners = corners[self.is_free(corners)]

    def is_free(self, points: np.ndarray) -> np.ndarray:
        """(P,) bool: which (P, 2) points lie in the free arena and in no inflated polygon."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        in_box = _all((pts >= self._lo - TOL) & (pts <= self._hi + TOL), axis=1)
        return in_box & ~_inside(pts, self._packed, TOL)

    def segments_clear(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(Q,) bool: `segments_clear(starts, ends, self.inflated)` without re-packing them."""
        s = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
        e = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
        return ~_blocked(s, e, self._packed, TOL)

    def sample_free(self, rng: np.random.Generator, n: int = 1) -> np.ndarray:
        """(n, 2) points uniform over free space, by rejection from the free arena's box."""
        found: list[np.ndarray] = []
        count = 0
        for _ in range(1000):
            if count >= n:
                break
            batch = rng.uniform(self._lo, self._hi, size=(max(16, 2 * n), 2))
            batch = batch[self.is_free(batch)]
            found.append(batch)
            count += len(batch)
        if count < n:
            raise RuntimeError("free space is too small to sample")
        return np.concatenate(found)[:n]

    def nearest_free(self, point: np.ndarray) -> np.ndarray:
        """(2,) the free point nearest to a point (itself when it is free).

        The nearest free point lies on the free space's boundary: either the projection onto
        an inflated or arena edge, or a corner where two of those edges meet.
        """
        p = _as_point(point)
        if self.is_free(p[None])[0]:
            return p.copy()
        a, r = self._edge_a, self._edge_b - self._edge_a
        t = np.clip(((p - a) * r).sum(axis=1) / (r * r).sum(axis=1), 0.0, 1.0)
        proj = a + t[:, None] * r
        cand = np.concatenate([proj[self.is_free(proj)], self._corners])
        if not len(cand):
            raise ValueError("the navigation graph has no free space")
        return cand[np.argmin(np.hypot(*(cand - p).T))].copy()

    def _first_hops(self, ends: np.ndarray, length: np.ndarray) -> list[np.ndarray]:
        """Per free point of ends (2, 2), the nodes a shortest path from it may head to first.

        length (2, N): distances from the points to the nodes. A first hop must be in sight and
        not behind its own corner as seen from the point.
        """
        d = self._corner[None] - ends[:, None]
        owner, idx = np.nonzero(~_behind_corner(d, length, self._to_prev, self._to_next))
        seen = ~_blocked(ends[owner], self.nodes[idx], self._packed, TOL)
        owner, idx = owner[seen], idx[seen]
        return [idx[owner == 0], idx[owner == 1]]

    def _plan(self, start: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray | None, float]:
        """(P, 2) waypoints after start (None if unreachable) and the polyline's length."""
        ends = np.stack([_as_point(start), _as_point(goal)])
        start, goal = ends
        free = self.is_free(ends)
        if not free[1]:
            raise ValueError(
                f"goal ({goal[0]:.3f}, {goal[1]:.3f}) is not in free space (inside an obstacle "
                f"inflated by {self.clearance} m or outside the arena's margin)"
            )
        head, length = [], 0.0
        if not free[0]:
            projected = self.nearest_free(start)
            head, length = [projected], float(np.hypot(*(projected - start)))
            ends[0] = start = projected
        if not _blocked(ends[:1], ends[1:], self._packed, TOL)[0]:
            return np.array([*head, goal]), length + float(np.hypot(*(goal - start)))
        d = self.nodes[None] - ends[:, None]
        reach = np.hypot(d[..., 0], d[..., 1])
        si, gi = self._first_hops(ends, reach)
        total = reach[0, si][:, None] + self.dist[np.ix_(si, gi)] + reach[1, gi][None, :]
        if total.size == 0 or not np.isfinite(best := total.min()):
            return None, math.inf
        a, b = np.unravel_index(np.argmin(total), total.shape)
        i, j = int(si[a]), int(gi[b])
        route = [i]
        while i != j:
            i = int(self._next_hop[i, j])
            route.append(i)
        return np.array([*head, *self.nodes[route], goal]), length + float(best)

    def shortest_path(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(P, 2) waypoints after `start`, ending exactly at `goal` ([goal] if it is in sight).

        A start outside free space is first projected with `nearest_free`, and that point is the
        first waypoint. Raises ValueError if the goal is not free or cannot be reached.
        """
        path, _ = self._plan(start, goal)
        if path is None:
            s, g = _as_point(start), _as_point(goal)
            raise ValueError(
                f"goal ({g[0]:.3f}, {g[1]:.3f}) is not reachable from ({s[0]:.3f}, {s[1]:.3f})"
            )
        return path

    def path_length(self, start: np.ndarray, goal: np.ndarray) -> float:
        """Length of the polyline start → shortest_path(start, goal); inf if unreachable."""
        return self._plan(start, goal)[1]
