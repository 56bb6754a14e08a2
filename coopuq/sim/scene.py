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
import yaml

from coopuq.geometry import point_segment_distance
from coopuq.sim.navigation import ensure_ccw, is_convex_polygon, points_in_convex_polygons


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


def _array(value, shape_tail: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what}: expected numbers, got {value!r}") from err
    if arr.shape[arr.ndim - len(shape_tail) :] != shape_tail or arr.ndim < len(shape_tail):
        raise ValueError(
            f"{what}: expected shape (..., {', '.join(map(str, shape_tail))}), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: contains NaN or inf")
    return arr


def scene_from_dict(data: Mapping, robot_radius: float = 0.2) -> Scene:
    """Build and validate a scene from the dict/YAML format above (raises ValueError)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"scene must be a mapping, got {type(data).__name__}")
    unknown = set(data) - {"arena", "obstacles", "robots", "pedestrians", "layout"}
    if unknown:
        raise ValueError(f"scene: unknown key(s) {sorted(unknown)}")
    for key in ("arena", "robots"):
        if key not in data:
            raise ValueError(f"scene: missing required key {key!r}")
    arena = data["arena"]
    try:
        width, height = float(arena["width"]), float(arena["height"])
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"scene.arena must have numeric width and height, got {arena!r}") from err
    obstacles = tuple(
        _array(o, (2,), f"scene.obstacles[{i}]") for i, o in enumerate(data.get("obstacles") or [])
    )
    robots = data["robots"] or []
    starts, goals = [], []
    for i, r in enumerate(robots):
        if not isinstance(r, Mapping) or "start" not in r or "goal" not in r:
            raise ValueError(f"scene.robots[{i}] needs 'start' [x, y, theta] and 'goal' [x, y]")
        starts.append(_array(r["start"], (3,), f"scene.robots[{i}].start"))
        goals.append(_array(r["goal"], (2,), f"scene.robots[{i}].goal"))
    peds = []
    for i, p in enumerate(data.get("pedestrians") or []):
        if not isinstance(p, Mapping) or "start" not in p:
            raise ValueError(f"scene.pedestrians[{i}] needs 'start' [x, y]")
        g = p.get("goals")
        peds.append(
            PedestrianSpec(
                start=_array(p["start"], (2,), f"scene.pedestrians[{i}].start"),
                radius=float(p.get("radius", 0.35)),
                speed=float(p.get("speed", 1.2)),
                goals=None if g is None else _array(g, (2,), f"scene.pedestrians[{i}].goals"),
            )
        )
    scene = Scene(
        width=width,
        height=height,
        obstacles=obstacles,
        robot_starts=np.array(starts, dtype=np.float64).reshape(-1, 3),
        robot_goals=np.array(goals, dtype=np.float64).reshape(-1, 2),
        pedestrians=tuple(peds),
        layout=str(data.get("layout", "custom")),
        robot_radius=robot_radius,
    )
    return validate_scene(scene)


def load_scene(path: str | Path, robot_radius: float = 0.2) -> Scene:
    """Read a YAML scene file; errors name the file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as err:
        raise ValueError(f"{path}: cannot read scene file ({err.strerror})") from err
    except yaml.YAMLError as err:
        raise ValueError(f"{path}: not valid YAML ({err})") from err
    try:
        return scene_from_dict(data, robot_radius=robot_radius)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err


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


def validate_scene(scene: Scene) -> Scene:
    """Check a scene; return it with obstacles made counter-clockwise. Raises ValueError."""
    if (
        not (np.isfinite(scene.width) and np.isfinite(scene.height))
        or min(scene.width, scene.height) <= 0
    ):
        raise ValueError(f"arena size must be positive, got {scene.width} x {scene.height}")
    ccw = []
    for i, o in enumerate(scene.obstacles):
        if o.ndim != 2 or o.shape[0] < 3 or not is_convex_polygon(o):
            raise ValueError(f"obstacle {i} is not a convex polygon: {o.tolist()}")
        if o.min() < 0 or np.any(o.max(axis=0) > (scene.width, scene.height)):
            raise ValueError(f"obstacle {i} lies outside the arena: {o.tolist()}")
        ccw.append(ensure_ccw(o))
    scene = Scene(**{**scene.__dict__, "obstacles": tuple(ccw)})
    if scene.num_robots == 0:
        raise ValueError("scene has no robots")
    if scene.robot_goals.shape[0] != scene.num_robots:
        raise ValueError("scene: every robot needs exactly one goal")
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
        if not (p.radius > 0 and p.speed > 0):
            raise ValueError(
                f"pedestrian {i}: radius and speed must be positive, "
                f"got radius {p.radius}, speed {p.speed}"
            )
        _check_disks(p.start[None], [p.radius], scene, [f"pedestrian {i} start"])
        if p.goals is not None and len(p.goals):
            labels = [f"pedestrian {i} goal {k}" for k in range(len(p.goals))]
            _check_disks(p.goals, np.full(len(p.goals), p.radius), scene, labels)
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
