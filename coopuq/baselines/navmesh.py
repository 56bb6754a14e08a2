"""The NavMesh baseline: follow the shortest path on the static map, ignore everyone else.

Like the paper's NavMesh planner it knows the static map completely (so it rarely touches an
obstacle) and cannot anticipate pedestrians. It is also the goal-seeking policy of the main job
and, with `noise` > 0, the data-collection policy.
"""

from __future__ import annotations

import numpy as np

from coopuq.geometry import rotate_vectors
from coopuq.sim.env import CoopNavEnv, cached_graph
from coopuq.sim.navigation import segments_clear

WAYPOINT_TOLERANCE = 0.3  # m


class NavMeshPolicy:
    """Shortest-path following for every robot of a `CoopNavEnv`.

    margin: extra clearance beyond the robot radius; replan_every: steps between checks that the
    next waypoint is in sight; noise: std of Gaussian noise on the commanded velocity (m/s).
    """

    def __init__(
        self,
        margin: float = 0.15,
        replan_every: int = 10,
        noise: float = 0.0,
        rng: np.random.Generator | None = None,
    ):
        self.margin, self.replan_every, self.noise = margin, replan_every, noise
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._paths: dict[str, np.ndarray] = {}
        self._steps = 0

    def reset(self, env: CoopNavEnv) -> None:
        scene, cfg = env.scene, env.config
        self._graph = cached_graph(
            scene.obstacles, scene.width, scene.height, cfg.robot.radius + self.margin
        )
        self._paths = {a: self._plan(env, i) for i, a in enumerate(env.possible_agents)}
        self._steps = 0

    def _plan(self, env: CoopNavEnv, i: int) -> np.ndarray:
        w = env.world
        goal = w.robot_goal[i]
        if not self._graph.is_free(goal[None])[0]:
            goal = self._graph.nearest_free(goal)
        path = self._graph.shortest_path(w.robot_pose[i, :2], goal)
        return np.vstack([path, w.robot_goal[i][None]])

    def world_velocities(self, env: CoopNavEnv) -> dict[str, np.ndarray]:
        """{running agent: (2,) world-frame velocity, m/s} along its path, without noise: full
        speed towards the next waypoint, slowing down within 0.3 s of it. Counts one step (the
        replanning clock): call it once per step, or call the policy instead."""
        w, vmax = env.world, env.config.robot.max_speed
        self._steps += 1
        velocities = {}
        for agent in env.agents:
            i = env.possible_agents.index(agent)
            pos = w.robot_pose[i, :2]
            path = self._paths[agent]
            while len(path) > 1 and np.hypot(*(path[0] - pos)) < WAYPOINT_TOLERANCE:
                path = path[1:]
            if (
                self._steps % self.replan_every == 0
                and not segments_clear(pos[None], path[:1], self._graph.inflated)[0]
            ):
                path = self._plan(env, i)
            self._paths[agent] = path
            d = path[0] - pos
            dist = np.hypot(*d)
            velocities[agent] = d / max(dist, 1e-9) * min(vmax, dist / 0.3)
        return velocities

    def __call__(self, env: CoopNavEnv) -> dict[str, np.ndarray]:
        w = env.world
        actions = {}
        for agent, v in self.world_velocities(env).items():
            if self.noise > 0:
                v = v + self.rng.normal(0.0, self.noise, 2)
            heading = w.robot_pose[env.possible_agents.index(agent), 2]
            actions[agent] = rotate_vectors(v, -heading).astype(np.float32)
        return actions
