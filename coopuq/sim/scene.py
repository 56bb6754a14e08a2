"""Scenes: everything that defines one episode's initial state, and their validation.

A scene is sampled from a scenario (`coopuq.sim.scenarios`) or written by hand, as a dict or a
YAML file, to rebuild a situation (for example the paper's Fig. 4 corner):

```yaml
arena: {width: 10.0, height: 10.0}
obstacles:                      # convex polygons, any orientation
  - [[3, 3], [5, 3], [5, 4], [3, 4]]
robots:                         # start pose (x, y, theta) and goal (x, y)
  - {start: [1.0, 1.0, 0.0], goal: [9.0, 9.0]}
pedestrians:                    # goals: visited in order, then the pedestrian stops.
  - {start: [8, 2], radius: 0.35, speed: 1.2, goals: [[2, 8], [8, 8]]}
  - {start: [5, 8], radius: 0.3, speed: 1.0}   # no goals: a new random goal every 3-5 s
```
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from coopuq.checks import describe, real_number
from coopuq.geometry import ensure_ccw, is_convex_polygon, point_segment_distance
from coopuq.sim.navigation import points_in_convex_polygons
from coopuq.sim.yaml_file import read_yaml, shown_path


@dataclass(frozen=True)
class PedestrianSpec:
    """One pedestrian: start (2,), body radius, max speed, optional goal sequence (G, 2)."""

    start: np.ndarray
    radius: float
    speed: float
    goals: np.ndarray | None = None


@dataclass(frozen=True)
class Scene:
    """Arena [0, width] x [0, height], convex CCW obstacles, robots and pedestrians."""

    width: float
    height: float
    obstacles: tuple[np.ndarray, ...]
    robot_starts: np.ndarray  # (N, 3)
    robot_goals: np.ndarray  # (N, 2)
    pedestrians: tuple[PedestrianSpec, ...] = ()
    layout: str = "custom"
    robot_radius: float = 0.2
    meta: dict = field(default_factory=dict)

    @property
    def num_robots(self) -> int:
        return int(self.robot_starts.shape[0])

    def to_dict(self) -> dict:
        """Plain lists, loadable by `scene_from_dict` and writable as YAML."""
        peds = []
        for p in self.pedestrians:
            d = {"start": p.start.tolist(), "radius": float(p.radius), "speed": float(p.speed)}
            if p.goals is not None:
                d["goals"] = p.goals.tolist()
            peds.append(d)
        return {
            "arena": {"width": float(self.width), "height": float(self.height)},
            "layout": self.layout,
            "obstacles": [o.tolist() for o in self.obstacles],
            "robots": [
                {"start": s.tolist(), "goal": g.tolist()}
                for s, g in zip(self.robot_starts, self.robot_goals, strict=True)
            ],
            "pedestrians": peds,
        }


_SCENE_KEYS = ("arena", "obstacles", "robots", "pedestrians", "layout")
_ARENA_KEYS = ("width", "height")
_ROBOT_KEYS = ("start", "goal")
_PEDESTRIAN_KEYS = ("start", "radius", "speed", "goals")
DEFAULT_PEDESTRIAN_RADIUS, DEFAULT_PEDESTRIAN_SPEED = 0.35, 1.2
MAX_ARENA_SIDE = 10_000.0  # metres


def _numeric(value, depth: int) -> bool:
    """Whether `value` is nested lists (or an array) `depth` deep of real numbers."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf" and value.ndim == depth
    if depth == 0:
        return real_number(value) is not None
    return isinstance(value, (list, tuple)) and all(_numeric(v, depth - 1) for v in value)


def _number_hint(value) -> str:
    """YAML 1.1 reads `1e3` (an exponent without a dot) as text: say so when that happened."""
    if not (isinstance(value, str) and "e" in value.lower()):
        return ""
    try:
        float(value)
    except ValueError:
        return ""
    return " (text: YAML reads an exponent without a dot, like 1e3, as text; write 1.0e+3)"


def _number(value, what: str) -> float:
    number = real_number(value)
    if number is None:
        raise ValueError(f"{what} must be a number, got {describe(value)}{_number_hint(value)}")
    if not np.isfinite(number):
        raise ValueError(f"{what} must be a finite number, got {number}")
    return number


def _positive(value, what: str) -> float:
    number = _number(value, what)
    if number <= 0:
        raise ValueError(f"{what} must be positive, got {number:g}")
    return number


def _array(value, shape: tuple[int | None, ...], what: str) -> np.ndarray:
    """A finite float array of exactly `shape` (None: any length >= 1) from nested lists."""
    dims = ", ".join("N" if s is None else str(s) for s in shape)
    if not _numeric(value, len(shape)):
        raise ValueError(
            f"{what} must be a list of numbers of shape ({dims}), got {describe(value)}"
        )
    try:
        arr = np.asarray(value, dtype=np.float64)
    except OverflowError:  # integers beyond the float range
        raise ValueError(f"{what}: contains a number too large for a float") from None
    except ValueError:  # ragged nesting
        raise ValueError(
            f"{what} must be a list of numbers of shape ({dims}), got {describe(value)}"
        ) from None
    if arr.ndim != len(shape) or any(
        s != d if s is not None else d < 1 for s, d in zip(shape, arr.shape, strict=True)
    ):
        raise ValueError(f"{what}: expected shape ({dims}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: contains NaN or inf")
    return arr


def _mapping(value, what: str, allowed: tuple[str, ...], required: tuple[str, ...]) -> Mapping:
    """A mapping with only `allowed` keys and all `required` ones."""
    if not isinstance(value, Mapping):
        raise ValueError(
            f"{what} must be a mapping with keys {list(allowed)}, got {describe(value)}"
        )
    unknown = sorted(str(k) for k in value if k not in allowed)
    if unknown:
        raise ValueError(f"{what}: unknown key(s) {unknown}; valid: {list(allowed)}")
    missing = [k for k in required if k not in value]
    if missing:
        raise ValueError(f"{what}: missing required key(s) {missing}")
    return value


def _list(value, what: str) -> list:
    """A YAML list (absent or null: empty)."""
    if value is None:
        return []
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{what} must be a list, got {describe(value)}")
    return list(value)


def _pedestrian(p, i: int) -> PedestrianSpec:
    what = f"scene.pedestrians[{i}]"
    p = _mapping(p, what, _PEDESTRIAN_KEYS, ("start",))
    goals = p.get("goals")
    return PedestrianSpec(
        start=_array(p["start"], (2,), f"{what}.start"),
        radius=_positive(p.get("radius", DEFAULT_PEDESTRIAN_RADIUS), f"{what}.radius"),
        speed=_positive(p.get("speed", DEFAULT_PEDESTRIAN_SPEED), f"{what}.speed"),
        goals=None if goals is None else _array(goals, (None, 2), f"{what}.goals"),
    )


def scene_from_dict(data: Mapping, robot_radius: float = 0.2) -> Scene:
    """Build and validate a scene from the dict/YAML format above (raises ValueError)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"scene must be a mapping, got {type(data).__name__}")
    _mapping(data, "scene", _SCENE_KEYS, ("arena", "robots"))
    arena = _mapping(data["arena"], "scene.arena", _ARENA_KEYS, _ARENA_KEYS)
    width = _number(arena["width"], "scene.arena.width")
    height = _number(arena["height"], "scene.arena.height")
    obstacles = tuple(
        _array(o, (None, 2), f"scene.obstacles[{i}]")
        for i, o in enumerate(_list(data.get("obstacles"), "scene.obstacles"))
    )
    starts, goals = [], []
    for i, r in enumerate(_list(data["robots"], "scene.robots")):
        r = _mapping(r, f"scene.robots[{i}]", _ROBOT_KEYS, _ROBOT_KEYS)
        starts.append(_array(r["start"], (3,), f"scene.robots[{i}].start"))
        goals.append(_array(r["goal"], (2,), f"scene.robots[{i}].goal"))
    peds = [
        _pedestrian(p, i) for i, p in enumerate(_list(data.get("pedestrians"), "scene.pedestrians"))
    ]
    layout = data.get("layout", "custom")
    if not isinstance(layout, str):
        raise ValueError(f"scene.layout must be a name (a string), got {describe(layout)}")
    scene = Scene(
        width=width,
        height=height,
        obstacles=obstacles,
        robot_starts=np.array(starts, dtype=np.float64).reshape(-1, 3),
        robot_goals=np.array(goals, dtype=np.float64).reshape(-1, 2),
        pedestrians=tuple(peds),
        layout=layout,
        robot_radius=robot_radius,
    )
    return validate_scene(scene)


def load_scene(path: str | Path, robot_radius: float = 0.2) -> Scene:
    """Read a YAML scene file; errors name the file."""
    data = read_yaml(path, "scene file")
    try:
        return scene_from_dict(data, robot_radius=robot_radius)
    except ValueError as err:
        raise ValueError(f"{shown_path(path)}: {err}") from None


def _clearance(points: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """For points (P, 2): (inside any obstacle (P,) bool, distance to the nearest obstacle (P,))."""
    if not scene.obstacles:
        return np.zeros(len(points), bool), np.full(len(points), np.inf)
    inside = points_in_convex_polygons(points, list(scene.obstacles))
    edges = np.concatenate([np.stack([o, np.roll(o, -1, axis=0)], axis=1) for o in scene.obstacles])
    return inside, point_segment_distance(points, edges).min(axis=1)


def _check_disks(points, radii, scene: Scene, labels: list[str]) -> None:
    """Disks must lie inside the arena and must not touch an obstacle; `labels` name each disk."""
    inside, dist = _clearance(points, scene)
    for i, (p, r) in enumerate(zip(points, radii, strict=True)):
        x, y = p
        if not (r <= x <= scene.width - r and r <= y <= scene.height - r):
            raise ValueError(
                f"{labels[i]} at ({x:.2f}, {y:.2f}) is outside the arena "
                f"[0, {scene.width:g}] x [0, {scene.height:g}] (radius {r:g})"
            )
        if inside[i] or dist[i] < r:
            raise ValueError(
                f"{labels[i]} at ({x:.2f}, {y:.2f}) is inside an obstacle "
                f"(clearance {0.0 if inside[i] else dist[i]:.2f} m < radius {r:g} m)"
            )


def _check_fields(scene: Scene) -> None:
    """Types, shapes and finiteness of a Scene built in code (scene_from_dict checked its own)."""
    for name in ("width", "height", "robot_radius"):
        _positive(getattr(scene, name), f"scene {name}")
    if max(scene.width, scene.height) > MAX_ARENA_SIDE:
        raise ValueError(
            f"arena {scene.width:g} x {scene.height:g} m is larger than {MAX_ARENA_SIDE:g} m "
            "a side (observations are float32: millimetres up to there)"
        )
    n = len(scene.robot_starts)
    if np.shape(scene.robot_starts) != (n, 3) or np.shape(scene.robot_goals) != (n, 2):
        raise ValueError(
            f"scene: robot starts must be (N, 3) and goals (N, 2), got "
            f"{np.shape(scene.robot_starts)} and {np.shape(scene.robot_goals)}"
        )
    if not (np.all(np.isfinite(scene.robot_starts)) and np.all(np.isfinite(scene.robot_goals))):
        raise ValueError("scene: robot starts and goals must be finite")
    for i, theta in enumerate(scene.robot_starts[:, 2]):
        if abs(theta) > 2 * np.pi:
            raise ValueError(f"robot {i} start heading must be in [-2π, 2π] rad, got {theta:g}")
    if not isinstance(scene.layout, str):
        raise ValueError(f"scene layout must be a name (a string), got {describe(scene.layout)}")
    for i, p in enumerate(scene.pedestrians):
        _positive(p.radius, f"pedestrian {i} radius")
        _positive(p.speed, f"pedestrian {i} speed")
        if np.shape(p.start) != (2,) or not np.all(np.isfinite(p.start)):
            raise ValueError(f"pedestrian {i} start must be finite (x, y), got {describe(p.start)}")
        if p.goals is not None and (
            np.ndim(p.goals) != 2 or np.shape(p.goals)[1] != 2 or not np.all(np.isfinite(p.goals))
        ):
            raise ValueError(f"pedestrian {i} goals must be finite (G, 2), got {describe(p.goals)}")


def _check_start_overlaps(scene: Scene) -> None:
    """No two bodies may overlap at t = 0 (centres closer than the sum of their radii)."""
    n = scene.num_robots
    labels = [f"robot {i} start" for i in range(n)]
    labels += [f"pedestrian {k} start" for k in range(len(scene.pedestrians))]
    centres = np.concatenate(
        [scene.robot_starts[:, :2], np.array([p.start for p in scene.pedestrians]).reshape(-1, 2)]
    )
    radii = np.concatenate(
        [np.full(n, scene.robot_radius), [float(p.radius) for p in scene.pedestrians]]
    )
    # candidates within the largest possible reach, so a big crowd needs no N x N matrix
    pairs = cKDTree(centres).query_pairs(2 * radii.max(), output_type="ndarray")
    if not len(pairs):
        return
    i, j = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))].T  # first pair in index order
    distance = np.hypot(*(centres[i] - centres[j]).T)
    overlapping = np.flatnonzero(distance < radii[i] + radii[j])
    if len(overlapping):
        k = overlapping[0]
        a, b = i[k], j[k]
        raise ValueError(
            f"{labels[b]} overlaps {labels[a]}: centres {distance[k]:.2f} m apart, "
            f"radii {radii[b]:g} + {radii[a]:g} m"
        )


def validate_scene(scene: Scene) -> Scene:
    """Check a scene; return it with obstacles made counter-clockwise. Raises ValueError."""
    if (
        not (np.isfinite(scene.width) and np.isfinite(scene.height))
        or min(scene.width, scene.height) <= 0
    ):
        raise ValueError(f"arena size must be positive, got {scene.width} x {scene.height}")
    _check_fields(scene)
    ccw = []
    for i, o in enumerate(scene.obstacles):
        if o.ndim != 2 or o.shape[0] < 3 or not is_convex_polygon(o):
            raise ValueError(f"obstacle {i} is not a convex polygon: {describe(o.tolist())}")
        if o.min() < 0 or np.any(o.max(axis=0) > (scene.width, scene.height)):
            raise ValueError(f"obstacle {i} lies outside the arena: {describe(o.tolist())}")
        ccw.append(ensure_ccw(o))
    scene = Scene(**{**scene.__dict__, "obstacles": tuple(ccw)})
    if scene.num_robots == 0:
        raise ValueError("scene has no robots")
    r = np.full(scene.num_robots, scene.robot_radius)
    n = scene.num_robots
    _check_disks(scene.robot_starts[:, :2], r, scene, [f"robot {i} start" for i in range(n)])
    _check_disks(scene.robot_goals, r, scene, [f"robot {i} goal" for i in range(n)])
    gaps = np.linalg.norm(
        scene.robot_starts[:, None, :2] - scene.robot_starts[None, :, :2], axis=-1
    )
    gaps[np.diag_indices(scene.num_robots)] = np.inf
    if gaps.min(initial=np.inf) < 2 * scene.robot_radius:
        i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
        raise ValueError(f"robots {i} and {j} overlap at their starts")
    for i, p in enumerate(scene.pedestrians):
        _check_disks(p.start[None], [p.radius], scene, [f"pedestrian {i} start"])
        if p.goals is not None and len(p.goals):
            labels = [f"pedestrian {i} goal {k}" for k in range(len(p.goals))]
            _check_disks(p.goals, np.full(len(p.goals), p.radius), scene, labels)
    _check_start_overlaps(scene)
    return scene


def scene_summary(scene: Scene) -> str:
    """One line describing a scene, for logs."""
    return (
        f"{scene.layout} {scene.width:g}x{scene.height:g} m, {len(scene.obstacles)} obstacles, "
        f"{scene.num_robots} robots, {len(scene.pedestrians)} pedestrians"
    )


def as_scene(value: Scene | Mapping | str | Path, robot_radius: float) -> Scene:
    """Accept a Scene, a scene dict, or a YAML path (the `options={"scene": ...}` of reset)."""
    if isinstance(value, Scene):
        return validate_scene(value)
    if isinstance(value, (str, Path)):
        return load_scene(value, robot_radius=robot_radius)
    if isinstance(value, Mapping):
        return scene_from_dict(value, robot_radius=robot_radius)
    raise ValueError(
        f"options['scene'] must be a Scene, a dict or a YAML path, got {type(value).__name__}"
    )


def robot_names(n: int) -> list[str]:
    return [f"robot_{i}" for i in range(n)]
