"""The PettingZoo ParallelEnv: three robots navigating among pedestrians.

Observation of each robot (a gymnasium `Dict`):
  scan (B,)             LiDAR ranges in metres, max_range where nothing is hit
  pose (3,)             own world pose x, y, θ
  velocity (2,)         own velocity in the robot frame (forward, left)
  goal (2,)             goal position in the robot frame
  neighbors (K, 3)      poses (x, y, Δθ) of up to K other robots within `comm_radius`, in the
                        robot frame, nearest first, zero-padded (the rule every window uses:
                        `coopuq.perception.neighbours`)
  neighbor_mask (K,)    1 for a real neighbour, 0 for padding
Observations are read-only views (the scans are the world's own). Action: desired velocity
(vx, vy) in the robot frame, m/s, two real numbers; speeds above the limit are clipped to it (the
direction is kept, however large). NaN, inf, complex, bool, text and wrong shapes are refused with
a ValueError naming the agent, before anything moves. `infos[agent]["event"]` is goal,
collision_obstacle, collision_human, collision_robot, timeout, or None while running. A robot is
done at its goal (closer than `goal_radius`, 0.5 m) or at a collision and then leaves the world;
every robot still running is truncated at `max_steps` (40 s).
"""

from __future__ import annotations

import functools
import math
from collections import OrderedDict
from collections.abc import Mapping

import numba
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from coopuq.checks import describe, is_count
from coopuq.perception.neighbours import nearest_neighbours
from coopuq.sim.events import TIMEOUT
from coopuq.sim.navigation import NavGraph
from coopuq.sim.reward import step_reward
from coopuq.sim.robots import validate_actions
from coopuq.sim.scenarios import EnvConfig, sample_scene
from coopuq.sim.scene import Scene, as_scene, robot_names
from coopuq.sim.world import World

_GRAPH_CACHE: OrderedDict = OrderedDict()
_GRAPH_CACHE_SIZE = 64


def cached_graph(obstacles, width: float, height: float, clearance: float) -> NavGraph:
    """Visibility graphs are costly to build and layouts repeat: keep the recent ones.

    Clearances are rounded up to 5 cm so pedestrians of similar size share one graph.
    """
    clearance = float(np.ceil(clearance * 20 - 1e-9) / 20)
    key = (width, height, clearance, b"".join(np.ascontiguousarray(o).tobytes() for o in obstacles))
    graph = _GRAPH_CACHE.get(key)
    if graph is None:
        graph = NavGraph(obstacles, width, height, clearance)
        _GRAPH_CACHE[key] = graph
        if len(_GRAPH_CACHE) > _GRAPH_CACHE_SIZE:
            _GRAPH_CACHE.popitem(last=False)
    else:
        _GRAPH_CACHE.move_to_end(key)
    return graph


def _check_seed(seed):
    """None or a non-negative integer (numpy's own error is several lines long)."""
    if seed is not None and not (is_count(seed) and seed >= 0):
        raise ValueError(f"seed must be None or an integer >= 0, got {describe(seed)}")
    return seed


class CoopNavEnv(ParallelEnv):
    metadata = {
        "name": "coopuq_nav_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(self, config: EnvConfig, render_mode: str | None = None, seed: int | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config, self.render_mode = config, render_mode
        self.possible_agents = robot_names(config.num_robots)
        self._agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._seed = _check_seed(seed)
        self._rng = np.random.default_rng(seed)
        self.world: World | None = None

    # -- spaces -----------------------------------------------------------------------------
    @functools.cache  # noqa: B019 - one env, a handful of agents
    def observation_space(self, agent: str) -> spaces.Dict:
        c, k = self.config, self.config.max_neighbors
        inf = np.float32(np.inf)
        return spaces.Dict(
            {
                "scan": spaces.Box(0.0, c.max_range, (c.num_beams,), np.float32),
                "pose": spaces.Box(-inf, inf, (3,), np.float32),
                "velocity": spaces.Box(-inf, inf, (2,), np.float32),
                "goal": spaces.Box(-inf, inf, (2,), np.float32),
                "neighbors": spaces.Box(-inf, inf, (k, 3), np.float32),
                "neighbor_mask": spaces.MultiBinary(k),
            }
        )

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        v = self.config.robot.max_speed
        return spaces.Box(-v, v, (2,), np.float32)

    # -- episode ----------------------------------------------------------------------------
    def _graph_for(self, scene: Scene):
        return lambda clearance: cached_graph(scene.obstacles, scene.width, scene.height, clearance)

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(_check_seed(seed))
        options = {} if options is None else options
        if not isinstance(options, Mapping):  # other keys are ignored, as PettingZoo expects
            raise ValueError(f"reset options must be a dict or None, got {describe(options)}")
        if options.get("scene") is not None:
            scene = as_scene(options["scene"], robot_radius=self.config.robot.radius)
            if scene.num_robots != self.config.num_robots:
                raise ValueError(
                    f"scene has {scene.num_robots} robots but the environment was "
                    f"made for num_robots={self.config.num_robots}"
                )
        else:
            scene = sample_scene(
                self.config,
                self._rng,
                lambda layout, c: cached_graph(layout.obstacles, layout.width, layout.height, c),
            )
        self.scene = scene
        self.world = World(scene, self.config, self._rng, self._graph_for(scene))
        self.agents = list(self.possible_agents)
        every = self._observe_all()
        obs = {a: every[i] for i, a in enumerate(self.possible_agents)}
        dist = self.world.distances_to_goal()
        infos = {a: self._info(None, dist[i]) for i, a in enumerate(self.possible_agents)}
        return obs, infos

    def step(self, actions: dict):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        running = list(self.agents)
        if not running:
            raise RuntimeError("the episode is over; call reset()")
        index = self._agent_index
        act = np.zeros((len(self.possible_agents), 2))
        act[[index[a] for a in running]] = validate_actions(actions, running, index)
        before = self.world.distances_to_goal()
        events = self.world.step(act)
        after = self.world.distances_to_goal()
        timeout = self.world.steps >= self.config.max_steps
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        every = self._observe_all()
        for a in running:
            i = index[a]
            obs[a] = every[i]
            rewards[a] = float(step_reward(events[i], before[i], after[i], self.config.reward))
            terms[a] = events[i] is not None
            truncs[a] = timeout and not terms[a]
            if truncs[a]:
                self.world.events[i] = TIMEOUT
                self.world.active[i] = False
            event = events[i] if terms[a] else (TIMEOUT if truncs[a] else None)
            infos[a] = self._info(event, after[i])
        self.agents = [a for a in running if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    # -- observations -------------------------------------------------------------------------
    def _observe_all(self) -> list[dict]:
        """Every robot's observation at once (vectorised over robots)."""
        w, c = self.world, self.config
        order, picked = nearest_neighbours(
            w.robot_pose[:, :2], w.active, c.comm_radius, c.max_neighbors
        )
        pose32, vel32, goal32, neighbors = _ego_frames(
            w.robot_pose, w.robot_vel, w.robot_goal, order, picked
        )
        mask = picked.astype(np.int8)
        # read-only: an observation is a view, and writing into one must not reach the world
        # (the scans are the world's own, read-only arrays)
        for array in (pose32, vel32, goal32, neighbors, mask):
            array.flags.writeable = False
        return [
            {
                "scan": w.scans[i],
                "pose": pose32[i],
                "velocity": vel32[i],
                "goal": goal32[i],
                "neighbors": neighbors[i],
                "neighbor_mask": mask[i],
            }
            for i in range(len(w.active))
        ]

    def _info(self, event: str | None, distance_to_goal: float) -> dict:
        return {
            "event": event,
            "distance_to_goal": float(distance_to_goal),
            "time": self.world.time,
        }

    # -- snapshots and rendering ----------------------------------------------------------------
    def world_state(self) -> dict:
        if self.world is None:
            raise RuntimeError("call reset() before world_state()")
        return self.world.state(self.possible_agents)

    def render(self):
        if self.render_mode is None:
            return None
        from coopuq.sim.render import render_frame

        return render_frame(self.world_state())

    def close(self) -> None:
        self.world = None


@numba.njit(cache=True)
def _ego_frames(
    pose: np.ndarray, velocity: np.ndarray, goal: np.ndarray, order: np.ndarray, picked: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """float32 (pose (N, 3), velocity (N, 2), goal (N, 2), neighbours (N, K, 3)) of robot poses
    (N, 3), world velocities (N, 2) and goals (N, 2): velocity and goal in each robot's frame,
    and in slot s of robot i the pose of robot order[i, s] in i's frame
    (`coopuq.geometry.relative_pose`) where picked[i, s], else zeros. The same operations as
    those numpy helpers, in loops over the few robots (their per-call cost was the step's
    largest part); tests/test_sim_kernels.py checks the bits."""
    n, k = order.shape
    pose32 = np.empty((n, 3), np.float32)
    vel32 = np.empty((n, 2), np.float32)
    goal32 = np.empty((n, 2), np.float32)
    neighbors = np.zeros((n, k, 3), np.float32)
    for i in range(n):
        c, s = math.cos(pose[i, 2]), math.sin(pose[i, 2])
        for a in range(3):
            pose32[i, a] = pose[i, a]
        vx, vy = velocity[i, 0], velocity[i, 1]
        vel32[i, 0] = c * vx + s * vy
        vel32[i, 1] = -s * vx + c * vy
        dx, dy = goal[i, 0] - pose[i, 0], goal[i, 1] - pose[i, 1]
        goal32[i, 0] = c * dx + s * dy
        goal32[i, 1] = -s * dx + c * dy
        for slot in range(k):
            if picked[i, slot]:
                j = order[i, slot]
                dx, dy = pose[j, 0] - pose[i, 0], pose[j, 1] - pose[i, 1]
                neighbors[i, slot, 0] = c * dx + s * dy
                neighbors[i, slot, 1] = -s * dx + c * dy
                neighbors[i, slot, 2] = (pose[j, 2] - pose[i, 2] + math.pi) % (
                    2.0 * math.pi
                ) - math.pi
    return pose32, vel32, goal32, neighbors


def parallel_env(
    scenario: str = "train", seed: int | None = None, render_mode: str | None = None, **overrides
) -> CoopNavEnv:
    """A PettingZoo ParallelEnv for `scenario` (conf/scenario/*.yaml) with EnvConfig overrides."""
    from coopuq.sim.scenarios import load_scenario

    return CoopNavEnv(load_scenario(scenario, **overrides), render_mode=render_mode, seed=seed)
