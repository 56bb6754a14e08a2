"""Scenarios (§V-A of the paper) and the environment configuration they fill in.

A scenario is a YAML file `conf/scenario/<name>.yaml` whose keys are `EnvConfig` fields; the same
files form Hydra's `scenario` group, so the CLI and `coopuq.sim.parallel_env` agree.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coopuq import limits
from coopuq.checks import describe, is_count, real_number, tuples_from_lists
from coopuq.paths import config_dir
from coopuq.sim.layouts import (
    AUTHORS_ARENAS,
    TRAINING_LAYOUTS,
    Layout,
    LayoutGeneratorConfig,
    generate_layout,
    stretch_layout,
    training_layout,
)
from coopuq.sim.navigation import NavGraph
from coopuq.sim.reward import RewardConfig
from coopuq.sim.robots import RobotConfig
from coopuq.sim.scene import PedestrianSpec, Scene, validate_scene
from coopuq.sim.yaml_file import read_yaml

GENERATED = "generated"  # the layout name that asks for a fresh unseen layout per episode


class ScenarioError(ValueError):
    """A scenario asking for what no layout holds (robots too far apart, goals too far)."""


@dataclass(frozen=True)
class EnvConfig:
    """Everything the simulator needs; scenario files override a subset."""

    scenario: str = "train"
    layouts: tuple[str, ...] = ("office", "corner", "hall")
    num_robots: int = 3
    num_pedestrians: tuple[int, int] = (5, 10)  # inclusive range
    pedestrian_radius: tuple[float, float] = (0.3, 0.4)
    pedestrian_speed: tuple[float, float] = (0.8, 1.5)  # per-pedestrian maximum speed
    goal_interval: tuple[float, float] = (3.0, 5.0)  # seconds between pedestrian goal changes
    pedestrian_goal_rule: str = "interval"  # "interval" (paper) or "arrival" (authors' build)
    pedestrian_goal_range: float | None = None  # m; new goals within this distance (None: any)
    pedestrian_collision: str = "body"  # robots hit the body disk, or only the two "legs"
    arena: str = "paper"  # training layouts at the paper's sizes, or "authors" build sizes
    generated_size: tuple[float, float] = (10.0, 15.0)  # m, side range of generated arenas
    robot_goal_distance: tuple[float, float] = (4.0, 14.0)
    robot_spacing: float = 1.0  # m between robot starts
    robot_routes: str = "random"  # goals anywhere, or "crossing": opposite the arena centre
    robot_goal_jitter: float = 2.0  # m; "crossing" goals lie this close to the mirrored start
    dt: float = 0.1
    max_steps: int = 400  # 40 s
    num_beams: int = 720
    max_range: float = 7.0
    comm_radius: float = 7.0
    max_neighbors: int = 2
    goal_radius: float = 0.5
    robot: RobotConfig = field(default_factory=RobotConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        tuples_from_lists(self)
        _check_env_config(self)

    @classmethod
    def from_dict(cls, data: Mapping) -> EnvConfig:
        """Build from plain data; unknown keys raise ValueError naming them."""
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ValueError(f"unknown environment option(s) {unknown}; valid: {sorted(names)}")
        kwargs = {}
        for key, value in data.items():
            if key in _NESTED:
                value = _nested_config(key, value)
            elif isinstance(value, list):
                value = tuple(value)
            kwargs[key] = value
        return cls(**kwargs)


_NESTED = {"robot": RobotConfig, "reward": RewardConfig}
_RANGES = (
    "num_pedestrians",
    "pedestrian_radius",
    "pedestrian_speed",
    "goal_interval",
    "robot_goal_distance",
    "generated_size",
)
_RANGE_BOUNDS = {  # the high ends of the ranges (num_pedestrians: below)
    "pedestrian_radius": limits.LENGTH,
    "pedestrian_speed": limits.SPEED,
    "goal_interval": limits.DURATION,
    "robot_goal_distance": limits.LENGTH,
    "generated_size": limits.LENGTH,
}
_COUNT_BOUNDS = {
    "num_robots": limits.ROBOTS,
    "num_beams": limits.BEAMS,
    "max_steps": limits.TRUNCATION,
    "max_neighbors": limits.ROBOTS,
}
_CHOICES = {
    "pedestrian_goal_rule": ("interval", "arrival"),
    "pedestrian_collision": ("body", "legs"),
    "arena": ("paper", "authors"),
    "robot_routes": ("random", "crossing"),
}


def _nested_config(key: str, value):
    cls = _NESTED[key]
    if isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise ValueError(f"{key} must be a mapping of {cls.__name__} fields, got {value!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(str(k) for k in set(value) - names)
    if unknown:
        raise ValueError(f"unknown {key} option(s) {unknown}; valid: {sorted(names)}")
    return cls(**dict(value))


def _is_range(value, counts: bool) -> bool:
    """[low, high] of two finite numbers (integers if `counts`)."""
    if not (isinstance(value, (tuple, list)) and len(value) == 2):
        return False
    for v in value:
        x = real_number(v)
        if x is None or not np.isfinite(x) or (counts and not is_count(v)):
            return False
    return True


def _at_most(name: str, value: float, most: float) -> None:
    if value > most:
        raise ValueError(f"{name} must be at most {most:g} (coopuq.limits), got {value!r}")


def _check_env_config(cfg: EnvConfig) -> None:
    """Types, ranges and finiteness of every field; raises ValueError naming the field."""
    if not isinstance(cfg.scenario, str):
        raise ValueError(f"scenario must be a name (a string), got {cfg.scenario!r}")
    if not isinstance(cfg.layouts, (tuple, list)) or not cfg.layouts:
        raise ValueError(f"layouts must name at least one layout, got {cfg.layouts!r}")
    valid_layouts = sorted({*TRAINING_LAYOUTS, GENERATED})
    for name in cfg.layouts:
        if not (isinstance(name, str) and name in valid_layouts):
            raise ValueError(f"layouts: unknown layout {name!r}; valid: {valid_layouts}")
    for name in _RANGES:
        value = getattr(cfg, name)
        if not _is_range(value, counts=name == "num_pedestrians"):
            raise ValueError(f"{name} must be a range [low, high] of finite numbers, got {value!r}")
        lo, hi = value
        if lo > hi or lo < 0:
            raise ValueError(
                f"{name} must be a range [low, high] with 0 <= low <= high, got {[lo, hi]}"
            )
    for name, most in _RANGE_BOUNDS.items():
        if getattr(cfg, name)[1] > most:
            raise ValueError(
                f"{name} must be at most {most:g} (coopuq.limits), got {list(getattr(cfg, name))}"
            )
    if cfg.num_pedestrians[1] > limits.PEDESTRIANS:
        raise ValueError(
            f"num_pedestrians must be at most {limits.PEDESTRIANS} (coopuq.limits), "
            f"got {list(cfg.num_pedestrians)}"
        )
    for name, most in _COUNT_BOUNDS.items():
        value = getattr(cfg, name)
        least = 0 if name == "max_neighbors" else 1
        if not (is_count(value) and value >= least):
            raise ValueError(f"{name} must be an integer >= {least}, got {describe(value)}")
        if value > most:
            raise ValueError(
                f"{name} must be at most {most:,} (coopuq.limits), got {describe(value)}"
            )
    for name in ("dt", "max_range", "goal_radius"):
        value = real_number(getattr(cfg, name))
        if value is None or not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {getattr(cfg, name)!r}")
        _at_most(name, value, limits.DT if name == "dt" else limits.LENGTH)
    comm = real_number(cfg.comm_radius)  # inf: everyone hears everyone; 0: nobody
    if comm is None or not comm >= 0:
        raise ValueError(f"comm_radius must be a number >= 0, got {cfg.comm_radius!r}")
    for name, allowed in _CHOICES.items():
        if getattr(cfg, name) not in allowed:
            raise ValueError(f"{name} must be one of {list(allowed)}, got {getattr(cfg, name)!r}")
    goal_range = cfg.pedestrian_goal_range
    if goal_range is not None and not (real_number(goal_range) or 0) > 0:
        raise ValueError(f"pedestrian_goal_range must be a number > 0 or null, got {goal_range!r}")
    if goal_range is not None:
        _at_most("pedestrian_goal_range", real_number(goal_range), limits.LENGTH)
    for name in ("robot_spacing", "robot_goal_jitter"):
        value = real_number(getattr(cfg, name))
        if value is None or not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {getattr(cfg, name)!r}")
        _at_most(name, value, limits.LENGTH)
    for key, cls in _NESTED.items():
        if not isinstance(getattr(cfg, key), cls):
            raise ValueError(f"{key} must be a {cls.__name__}, got {getattr(cfg, key)!r}")


SCENARIO_NAME = re.compile(r"[A-Za-z0-9_-]+")


def scenario_names() -> list[str]:
    """The scenarios in conf/scenario, by name."""
    return sorted(p.stem for p in (config_dir() / "scenario").glob("*.yaml"))


def scenario_path(name: str) -> Path:
    """conf/scenario/<name>.yaml for a plain scenario name; anything else is a ValueError.

    Names are letters, digits, `_` and `-`, so no name reaches a file outside conf/scenario.
    """
    plain = isinstance(name, str) and SCENARIO_NAME.fullmatch(name) is not None
    path = config_dir() / "scenario" / f"{name}.yaml" if plain else None
    if path is None or not path.is_file():
        problem = (
            f"unknown scenario {name!r}"
            if plain
            else f"a scenario is a plain name (letters, digits, _ and -), got {name!r}"
        )
        raise ValueError(f"{problem}; known scenarios: {scenario_names()}")
    return path


def load_scenario(name: str, **overrides) -> EnvConfig:
    """EnvConfig from `conf/scenario/<name>.yaml` with keyword overrides on top."""
    path = scenario_path(name)
    data = read_yaml(path, "scenario file")
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: a scenario file must be a mapping of environment options")
    data = {**data, **overrides}
    data.setdefault("scenario", name)
    try:
        return EnvConfig.from_dict(data)
    except ValueError as err:
        raise ValueError(f"scenario {name!r}: {err}") from None


def pick_layout(cfg: EnvConfig, rng: np.random.Generator) -> Layout:
    name = cfg.layouts[int(rng.integers(len(cfg.layouts)))]
    if name == GENERATED:
        return generate_layout(rng, config=LayoutGeneratorConfig(size_range=cfg.generated_size))
    layout = training_layout(name)
    if cfg.arena == "authors":
        return stretch_layout(layout, *AUTHORS_ARENAS[name])
    return layout


def _spread_points(
    graph: NavGraph,
    rng: np.random.Generator,
    n: int,
    min_gap: float,
    avoid: np.ndarray,
    min_from_centre: float = 0.0,
    what: str = "agents",
) -> np.ndarray:
    """n free points at least `min_gap` from each other and from `avoid` (A, 2), and at least
    `min_from_centre` from the arena's centre; a ScenarioError naming `what` (the options that
    ask for them) when the layout has no room for them."""
    points = list(avoid)
    out = []
    centre = np.array([graph.width, graph.height]) / 2
    for _ in range(200 * max(n, 1)):
        if len(out) == n:
            break
        p = graph.sample_free(rng, 1)[0]
        if np.hypot(*(p - centre)) < min_from_centre:
            continue
        if all(np.hypot(*(p - q)) >= min_gap for q in points):
            points.append(p)
            out.append(p)
    if len(out) < n:
        raise ScenarioError(
            f"cannot place {n} {what} {min_gap:g} m apart in a {graph.width:g} × "
            f"{graph.height:g} m layout; ask for fewer or closer ones"
        )
    return np.array(out).reshape(n, 2)


def _robot_goals(
    graph: NavGraph, rng: np.random.Generator, starts: np.ndarray, cfg: EnvConfig
) -> np.ndarray:
    lo, hi = cfg.robot_goal_distance
    centre = np.array([graph.width, graph.height]) / 2
    goals: list[np.ndarray] = []
    for s in starts:
        for attempt in range(2000):
            if cfg.robot_routes == "crossing":  # CrowdNav's circle crossing, in free space
                r = cfg.robot_goal_jitter * np.sqrt(rng.uniform()) * (1 + attempt / 500)
                a = rng.uniform(-np.pi, np.pi)
                g = 2 * centre - s + r * np.array([np.cos(a), np.sin(a)])
                if not graph.is_free(g[None])[0]:
                    continue
            else:
                g = graph.sample_free(rng, 1)[0]
            d = np.hypot(*(g - s))
            far_enough = lo * (0.5 if attempt > 1000 else 1.0) <= d <= hi
            if far_enough and all(np.hypot(*(g - q)) >= 1.0 for q in goals):
                goals.append(g)
                break
        else:
            raise ScenarioError(
                f"cannot place a robot goal robot_goal_distance={[lo, hi]} m from its start in "
                f"a {graph.width:g} × {graph.height:g} m layout; lower robot_goal_distance"
            )
    return np.array(goals)


def sample_scene(cfg: EnvConfig, rng: np.random.Generator, graphs=None) -> Scene:
    """A random scene for scenario `cfg`: layout, robot starts/goals, pedestrians.

    `graphs(layout, clearance) -> NavGraph` may supply cached planning graphs.
    """
    layout = pick_layout(cfg, rng)

    def graph(clearance: float) -> NavGraph:
        if graphs is not None:
            return graphs(layout, clearance)
        return NavGraph(layout.obstacles, layout.width, layout.height, clearance)

    robot_graph = graph(cfg.robot.radius + 0.3)
    # crossing routes mirror the start through the centre: a start too near it has no far goal
    from_centre = cfg.robot_goal_distance[0] / 2 if cfg.robot_routes == "crossing" else 0.0
    starts = _spread_points(
        robot_graph,
        rng,
        cfg.num_robots,
        cfg.robot_spacing,
        np.zeros((0, 2)),
        from_centre,
        what="robots (num_robots, robot_spacing"
        + (", robot_goal_distance / 2 from the centre)" if from_centre else ")"),
    )
    goals = _robot_goals(robot_graph, rng, starts, cfg)
    headings = rng.uniform(-np.pi, np.pi, cfg.num_robots)
    n_peds = int(rng.integers(cfg.num_pedestrians[0], cfg.num_pedestrians[1] + 1))
    radii = rng.uniform(*cfg.pedestrian_radius, n_peds)
    speeds = rng.uniform(*cfg.pedestrian_speed, n_peds)
    ped_graph = graph(cfg.pedestrian_radius[1])
    # 1 m apart from each other and from the robots, so nobody collides at t = 0 (further when
    # the configured bodies are larger than that allows)
    r_max = cfg.pedestrian_radius[1]
    gap = max(1.0, 2 * r_max, r_max + cfg.robot.radius)
    what = "pedestrians (num_pedestrians, pedestrian_radius)"
    ped_starts = _spread_points(ped_graph, rng, n_peds, gap, starts, what=what)
    peds = tuple(
        PedestrianSpec(start=p, radius=float(r), speed=float(v))
        for p, r, v in zip(ped_starts, radii, speeds, strict=True)
    )
    return validate_scene(
        Scene(
            width=layout.width,
            height=layout.height,
            obstacles=layout.obstacles,
            robot_starts=np.column_stack([starts, headings]),
            robot_goals=goals,
            pedestrians=peds,
            layout=layout.name,
            robot_radius=cfg.robot.radius,
        )
    )
