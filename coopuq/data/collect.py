"""Collecting episodes for the dataset: goal-seeking robots with noise plus exploration.

The paper records while policies train. Until a trained policy exists, every robot alternates
segments (3–8 s) of two behaviours, so the scans cover varied ego motion:

* goal seeking: the NavMesh shortest path to its goal, with Gaussian noise on the velocity;
* exploration: drive to a random visible point 1–4 m away at a random speed.

Robots stay in the world for the whole episode (a contact is recorded, not terminal) and get a
new goal when they reach one, so each episode yields full-length trajectories for every robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopuq import checks, limits
from coopuq.baselines.navmesh import NavMeshPolicy
from coopuq.data.schema import EpisodeData, WorldTrack
from coopuq.geometry import rotate_vectors
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.scenarios import EnvConfig


@dataclass(frozen=True)
class CollectConfig:
    noise: float = 0.15  # m/s, std of the velocity noise while goal seeking
    explore_prob: float = 0.3  # chance that a segment is exploration
    segment: tuple[float, float] = (3.0, 8.0)  # seconds per behaviour segment
    explore_speed: tuple[float, float] = (0.2, 1.0)

    def __post_init__(self):
        checks.tuples_from_lists(self)
        checks.number("dataset.collect.noise", self.noise, maximum=limits.SPEED)
        checks.number("dataset.collect.explore_prob", self.explore_prob, maximum=1.0)
        _range("dataset.collect.segment", self.segment, limits.DURATION, positive=True)
        _range("dataset.collect.explore_speed", self.explore_speed, limits.SPEED, positive=True)


def _range(name: str, value, most: float, positive: bool) -> None:
    """[low, high], two finite numbers with 0 (< if `positive`) low <= high <= `most`."""
    if not (isinstance(value, tuple) and len(value) == 2):
        raise ValueError(f"{name} must be a range [low, high], got {checks.describe(value)}")
    low = checks.number(name, value[0], strict=positive, maximum=most)
    if checks.number(name, value[1], maximum=most) < low:
        raise ValueError(f"{name} must be a range [low, high] with low <= high, got {list(value)}")


class Collector:
    """Drives every robot of an environment with the mixed behaviour above."""

    def __init__(self, env: CoopNavEnv, cfg: CollectConfig, rng: np.random.Generator):
        self.env, self.cfg, self.rng = env, cfg, rng
        self.nav = NavMeshPolicy(noise=cfg.noise, rng=rng)
        self.nav.reset(env)
        n = env.config.num_robots
        self.explore = np.zeros(n, bool)
        self.segment_end = np.zeros(n)
        self.waypoint = env.world.robot_pose[:, :2].copy()
        self.speed = np.ones(n)

    def _new_segment(self, i: int, now: float) -> None:
        cfg = self.cfg
        self.segment_end[i] = now + self.rng.uniform(*cfg.segment)
        self.explore[i] = self.rng.random() < cfg.explore_prob
        if self.explore[i]:
            self._new_waypoint(i)

    def _new_waypoint(self, i: int) -> None:
        graph, pos = self.nav._graph, self.env.world.robot_pose[i, :2]
        for _ in range(30):
            p = pos + self.rng.uniform(1.0, 4.0) * np.array(
                [np.cos(a := self.rng.uniform(-np.pi, np.pi)), np.sin(a)]
            )
            if graph.is_free(p[None])[0] and graph.segments_clear(pos[None], p[None])[0]:
                self.waypoint[i] = p
                self.speed[i] = self.rng.uniform(*self.cfg.explore_speed)
                return
        self.explore[i] = False  # boxed in: seek the goal instead

    def _new_goal(self, i: int) -> None:
        w = self.env.world
        w.robot_goal[i] = self.nav._graph.sample_free(self.rng, 1)[0]
        self.nav._paths[self.env.possible_agents[i]] = self.nav._plan(self.env, i)

    def actions(self) -> np.ndarray:
        """(N, 2) robot-frame commands for this step."""
        w = self.env.world
        for i in np.flatnonzero(w.time >= self.segment_end):
            self._new_segment(i, w.time)
        for i in np.flatnonzero(w.distances_to_goal() < self.env.config.goal_radius):
            self._new_goal(i)
        seek = self.nav(self.env)
        out = np.zeros((len(self.explore), 2))
        for i, agent in enumerate(self.env.possible_agents):
            if not self.explore[i]:
                out[i] = seek[agent]
                continue
            d = self.waypoint[i] - w.robot_pose[i, :2]
            dist = np.hypot(*d)
            if dist < 0.3:
                self._new_waypoint(i)
            v = d / max(dist, 1e-9) * min(self.speed[i], dist / 0.3)
            out[i] = rotate_vectors(v, -w.robot_pose[i, 2])
        return out


def collect_episode(env_cfg: EnvConfig, cfg: CollectConfig, seed: int, steps: int) -> EpisodeData:
    """Simulate one episode of `steps` frames (10 Hz) and record everything the dataset keeps."""
    env = CoopNavEnv(env_cfg)
    env.reset(seed=seed)
    w = env.world
    w.persistent = True
    collector = Collector(env, cfg, np.random.default_rng([seed, 1]))
    n, m = env_cfg.num_robots, len(w.crowd)
    scans = np.empty((steps, n, env_cfg.num_beams), np.float32)
    poses, vels = np.empty((steps, n, 3)), np.empty((steps, n, 2), np.float32)
    hpos, legs = np.empty((steps, m, 2), np.float32), np.empty((steps, m, 2, 3), np.float32)
    events: list[str | None] = [None] * n
    for t in range(steps):
        scans[t], poses[t], vels[t] = w.scans, w.robot_pose, w.robot_vel
        hpos[t], legs[t] = w.crowd.position, w.legs
        if t + 1 < steps:
            for i, e in enumerate(w.step(collector.actions())):
                if e is not None and e != "goal" and events[i] is None:
                    events[i] = e  # the first contact, for the record
    scene = env.scene
    return EpisodeData(
        scans=scans,
        poses=poses,
        velocities=vels,
        active=np.ones((steps, n), bool),
        timestamps=np.arange(steps) * env_cfg.dt,
        robot_radius=env_cfg.robot.radius,
        goals=scene.robot_goals.copy(),
        events=events,
        world=WorldTrack(
            scene.width,
            scene.height,
            [o.copy() for o in scene.obstacles],
            hpos,
            w.crowd.radius.astype(np.float32),
            legs,
        ),
        meta={"seed": seed, "layout": scene.layout, "scenario": env_cfg.scenario, "source": "sim"},
    )
