"""The ORCA robot: reciprocal velocity obstacles around the pedestrians' true states.

Every running robot is an ORCA agent (RVO2 through `pyrvo`, the library that moves the
pedestrians) among the other running robots, the pedestrians and the static obstacles and
walls, with a preferred velocity along the NavMesh shortest path (`NavMeshPolicy`'s, the same
waypoints and speeds). It is CrowdNav's ORCA baseline, the reference every crowd-navigation
paper is asked for.

PRIVILEGED, and not in the paper: it reads every pedestrian's exact position, velocity and body
radius and every robot's state straight from the simulator, which no robot sensor gives (the
learned policies see LiDAR scans and forecasts). Read it as an upper reference for what knowing
the crowd buys, not as a method on the same footing as Table II's rows.

What it does not get right, by construction: ORCA assumes every agent takes half of each
avoidance, but pedestrians here ignore robots (`coopuq.sim.pedestrians`), so against a
pedestrian a robot does only half of what is needed; `margin` widens the robot to make up part
of it (CrowdNav's "invisible robot" setting, where ORCA is known to suffer). Robots do avoid
each other reciprocally. The velocity ORCA picks is a command: the robot's acceleration limit
(`RobotConfig.max_accel`) still applies on the way to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pyrvo import RVOSimulator

from coopuq import checks
from coopuq.baselines.navmesh import NavMeshPolicy
from coopuq.geometry import rotate_vectors
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.pedestrians import wall_obstacles


@dataclass(frozen=True)
class OrcaRobotConfig:
    """RVO2 parameters of the robots (the pedestrians have their own: `OrcaConfig`).

    neighbor_dist: m; pedestrians and robots farther away than this are ignored.
    max_neighbors: at most this many of the nearest are avoided at once.
    time_horizon: s; velocities must stay collision-free against pedestrians and robots for
        this long (longer: earlier, wider detours).
    time_horizon_obst: s; the same against static obstacles and walls.
    margin: m; added to the robot radius for ORCA only (CrowdNav's safety space), the buffer
        that makes up for pedestrians not avoiding robots and for the acceleration limit.
    """

    neighbor_dist: float = 5.0
    max_neighbors: int = 10
    time_horizon: float = 3.0
    time_horizon_obst: float = 1.0
    margin: float = 0.1

    def __post_init__(self) -> None:
        checks.number("orca.neighbor_dist", self.neighbor_dist, strict=True)
        checks.integer("orca.max_neighbors", self.max_neighbors, minimum=1)
        checks.number("orca.time_horizon", self.time_horizon, strict=True)
        checks.number("orca.time_horizon_obst", self.time_horizon_obst, strict=True)
        checks.number("orca.margin", self.margin)


class OrcaPolicy:
    """ORCA for every robot of a `CoopNavEnv`: `reset(env)` per episode, then
    `policy(env)` → {running agent: (2,) float32 robot-frame velocity, m/s} each step.

    `rng` is accepted for the common policy interface; ORCA draws nothing.
    """

    def __init__(
        self, config: OrcaRobotConfig | None = None, rng: np.random.Generator | None = None
    ):
        self.config = OrcaRobotConfig() if config is None else config
        if not isinstance(self.config, OrcaRobotConfig):
            raise ValueError(
                f"OrcaPolicy config must be an OrcaRobotConfig, got {type(config).__name__}"
            )
        self._path = NavMeshPolicy(rng=rng)  # the waypoints; no noise, so it draws nothing
        self._sim: RVOSimulator | None = None
        self._agents: list[str] = []
        self._polygons: list[list[tuple[float, float]]] | None = None

    def reset(self, env: CoopNavEnv) -> None:
        """Plan every robot's path and take this episode's obstacles and walls."""
        self._path.reset(env)
        scene = env.scene
        self._polygons = [
            [(float(x), float(y)) for x, y in polygon]
            for polygon in [*scene.obstacles, *wall_obstacles(scene.width, scene.height)]
        ]
        self._sim, self._agents = None, []

    def _simulator(self, env: CoopNavEnv, agents: list[str]) -> RVOSimulator:
        """A fresh RVO2 simulator: obstacles, then `agents` (robots), then the pedestrians.

        Fresh rather than `clear_agents()`: pyrvo's clearAgents frees the agents but leaves
        the k-d tree pointing at them, so the next step reads freed memory (NaN velocities that
        change from run to run). A new one is built only when the running robots change.
        """
        c, robot, crowd = self.config, env.config.robot, env.world.crowd
        sim = RVOSimulator(
            env.config.dt,
            c.neighbor_dist,
            c.max_neighbors,
            c.time_horizon,
            c.time_horizon_obst,
            robot.radius + c.margin,
            robot.max_speed,
        )
        for polygon in self._polygons:
            sim.add_obstacle(polygon)
        sim.process_obstacles()
        for _ in agents:
            sim.add_agent((0.0, 0.0))
        for j in range(len(crowd)):  # a pedestrian's own ORCA solution is never read:
            sim.add_agent(  # it looks for no neighbours
                (0.0, 0.0),
                c.neighbor_dist,
                0,
                c.time_horizon,
                c.time_horizon_obst,
                float(crowd.radius[j]),
                float(crowd.max_speed[j]),
            )
        return sim

    def world_velocities(self, env: CoopNavEnv) -> dict[str, np.ndarray]:
        """{running agent: (2,) world-frame ORCA velocity, m/s} for this step.

        The agents take their state from the world each step: the running robots (actual
        velocity, preferring the NavMesh one) and the pedestrians (true position, velocity and
        radius, assumed to keep their velocity). Only the robots' new velocities are read.
        """
        if self._polygons is None:
            raise RuntimeError("call OrcaPolicy.reset(env) before using the policy")
        w = env.world
        preferred = self._path.world_velocities(env)
        agents = list(preferred)
        if not agents:
            return {}
        if self._sim is None or agents != self._agents:
            self._sim, self._agents = self._simulator(env, agents), agents
        sim, crowd = self._sim, w.crowd
        robots = [env.possible_agents.index(a) for a in agents]
        positions = [*w.robot_pose[robots, :2], *crowd.position]
        velocities = [*w.robot_vel[robots], *crowd.velocity]
        wanted = [*(preferred[a] for a in agents), *crowd.velocity]
        for k, (p, v, pref) in enumerate(zip(positions, velocities, wanted, strict=True)):
            sim.set_agent_position(k, _xy(p))
            sim.set_agent_velocity(k, _xy(v))
            sim.set_agent_pref_velocity(k, _xy(pref))
        sim.do_step()
        return {
            agent: np.array(sim.get_agent_velocity(k).to_tuple(), dtype=np.float64)
            for k, agent in enumerate(agents)
        }

    def __call__(self, env: CoopNavEnv) -> dict[str, np.ndarray]:
        w = env.world
        return {
            agent: rotate_vectors(v, -w.robot_pose[env.possible_agents.index(agent), 2]).astype(
                np.float32
            )
            for agent, v in self.world_velocities(env).items()
        }


def _xy(vector) -> tuple[float, float]:
    return float(vector[0]), float(vector[1])
