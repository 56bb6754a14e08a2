"""One lockstep step of E environments × R robots as stacked arrays: `StepBatch`.

`coopuq.rl.vector_env.VectorEnv` returns one per `reset()` and `step()`. Every field is a numpy
array with leading dims (E, R) (env_done: (E,)); rows of robots not observed are zero in the
observation fields (scans, poses, velocity, goal, neighbors, neighbor_mask), while rewards,
terminated, truncated and events describe the transition that led here, so a robot that
terminated this step has its reward and event beside observed False.

Neighbours (docs/conventions.md, shared_rl.md): the other observed robots within
`EnvConfig.comm_radius`, nearest first, at most K (`coopuq.perception.neighbours`, the rule the
env and every window use); per neighbour 8 values in the ego frame: relative position x, y,
cos Δθ, sin Δθ, its velocity (2), its goal position (2).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from coopuq.geometry import relative_pose
from coopuq.perception.neighbours import nearest_neighbours
from coopuq.sim.events import EVENTS

__all__ = ["EVENT_CODES", "NEIGHBOR_FEATURES", "NO_EVENT", "StepBatch", "neighbor_features"]

EVENT_CODES = {name: code for code, name in enumerate(EVENTS)}  # events: index into EVENTS
NO_EVENT = -1
NEIGHBOR_FEATURES = 8


@dataclass
class StepBatch:
    """What E environments report after a reset or a step (see module docstring).

    scans (E, R, B) f32 ranges; poses (E, R, 3) f64 world poses (`env.world.robot_pose`);
    velocity (E, R, 2) f32 own velocity and goal (E, R, 2) f32 goal position, both in the robot
    frame; neighbors (E, R, K, 8) f32 and neighbor_mask (E, R, K) f32 1/0; observed (E, R): in
    the world at this step, or truncated this step (its final observation, to bootstrap the
    value from); active (E, R): will act on this observation (observed and not truncated);
    rewards (E, R) f64, terminated, truncated (E, R) bool and events (E, R) int8 (index into
    `coopuq.sim.events.EVENTS`, −1 none) of the transition that led here (zero on a reset);
    episode_start (E, R): this observation is the first of an episode; env_done (E,): every
    robot of the env is done, so the next `step()` resets it. For evaluation, never masked:
    position (E, R, 2) f64 world position (a robot removed at its event stays where it
    ended) and clearance (E, R) f32 m to the nearest pedestrian (`World.pedestrian_clearance`).
    """

    scans: np.ndarray
    poses: np.ndarray
    velocity: np.ndarray
    goal: np.ndarray
    neighbors: np.ndarray
    neighbor_mask: np.ndarray
    observed: np.ndarray
    active: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    events: np.ndarray
    episode_start: np.ndarray
    env_done: np.ndarray
    position: np.ndarray
    clearance: np.ndarray

    @property
    def num_envs(self) -> int:
        return self.observed.shape[0]

    @property
    def num_robots(self) -> int:
        return self.observed.shape[1]

    @classmethod
    def concatenate(cls, parts: list[StepBatch]) -> StepBatch:
        """The blocks of several workers, in env order, as one batch."""
        if len(parts) == 1:
            return parts[0]
        return cls(
            **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)}
        )


def to_frame(vectors: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """World vectors (..., 2) rotated into frames of heading θ (...) → (..., 2)."""
    c, s = np.cos(heading), np.sin(heading)
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([c * x + s * y, -s * x + c * y], axis=-1)


def neighbor_features(
    poses: np.ndarray,
    world_velocity: np.ndarray,
    world_goal: np.ndarray,
    observed: np.ndarray,
    comm_radius: float,
    max_neighbors: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Each robot's neighbours as the policy sees them, batched over environments.

    poses (E, N, 3) world poses, world_velocity (E, N, 2), world_goal (E, N, 2) goal positions,
    observed (E, N) bool (who is in the world and shares). Returns features (E, N, K, 8)
    float32 (x, y, cos Δθ, sin Δθ, velocity x, y, goal x, y, all in the ego frame; zero in
    padding slots and for unobserved egos) and mask (E, N, K) float32 1/0.
    """
    order, picked = nearest_neighbours(poses[..., :2], observed, comm_radius, max_neighbors)
    picked &= observed[..., None]
    e, n, k = order.shape
    envs = np.arange(e)[:, None, None]
    ego = poses[:, :, None, :]  # (E, N, 1, 3) against the neighbour's (E, N, K, ·)
    nbr_pose = poses[envs, order]
    rel = relative_pose(nbr_pose, np.broadcast_to(ego, nbr_pose.shape))
    heading = ego[..., 2]
    velocity = to_frame(world_velocity[envs, order], heading)
    goal = to_frame(world_goal[envs, order] - ego[..., :2], heading)
    features = np.concatenate(
        [rel[..., :2], np.cos(rel[..., 2:]), np.sin(rel[..., 2:]), velocity, goal], axis=-1
    )
    features = np.where(picked[..., None], features, 0.0).astype(np.float32)
    return features, picked.astype(np.float32)


class BlockRecorder:
    """The raw per-env arrays of one block of n environments, filled env by env, then turned
    into a `StepBatch` with the frame conversions and neighbour features batched over the
    block (what a worker sends back)."""

    def __init__(self, count: int, num_robots: int, num_beams: int):
        n, r = count, num_robots
        self.scans = np.zeros((n, r, num_beams), np.float32)
        self.poses = np.zeros((n, r, 3), np.float64)
        self.world_velocity = np.zeros((n, r, 2), np.float64)
        self.world_goal = np.zeros((n, r, 2), np.float64)
        self.observed = np.zeros((n, r), bool)
        self.clearance = np.zeros((n, r), np.float32)
        self.rewards = np.zeros((n, r), np.float64)
        self.terminated = np.zeros((n, r), bool)
        self.truncated = np.zeros((n, r), bool)
        self.events = np.full((n, r), NO_EVENT, np.int8)
        self.episode_start = np.zeros((n, r), bool)
        self.env_done = np.zeros(n, bool)

    def record_world(self, j: int, world, observed: np.ndarray) -> None:
        """Env j's world after its reset or step; observed (R,) bool."""
        self.scans[j] = world.scans
        self.poses[j] = world.robot_pose
        self.world_velocity[j] = world.robot_vel
        self.world_goal[j] = world.robot_goal
        self.observed[j] = observed
        self.clearance[j] = world.pedestrian_clearance()

    def record_reset(self, j: int, world) -> None:
        self.record_world(j, world, np.ones(self.observed.shape[1], bool))
        self.rewards[j], self.terminated[j], self.truncated[j] = 0.0, False, False
        self.events[j] = NO_EVENT
        self.episode_start[j], self.env_done[j] = True, False

    def record_step(self, j: int, env, rewards, terms, truncs, infos) -> None:
        """Env j (a `CoopNavEnv`) after its `step`: the dicts of the robots that were running."""
        r, world, names = self.observed.shape[1], env.world, env.possible_agents
        reward, term, trunc = np.zeros(r), np.zeros(r, bool), np.zeros(r, bool)
        events = np.full(r, NO_EVENT, np.int8)
        for agent, value in rewards.items():
            i = names.index(agent)
            reward[i], term[i], trunc[i] = value, terms[agent], truncs[agent]
            event = infos[agent]["event"]
            events[i] = NO_EVENT if event is None else EVENT_CODES[event]
        # the env marks truncated robots inactive after their (final) observation
        self.record_world(j, world, world.active | trunc)
        self.rewards[j], self.terminated[j], self.truncated[j] = reward, term, trunc
        self.events[j] = events
        self.episode_start[j] = False
        self.env_done[j] = not env.agents

    def batch(self, comm_radius: float, max_neighbors: int) -> StepBatch:
        seen = self.observed
        heading = self.poses[..., 2]
        neighbors, mask = neighbor_features(
            self.poses, self.world_velocity, self.world_goal, seen, comm_radius, max_neighbors
        )
        velocity = to_frame(self.world_velocity, heading)
        goal = to_frame(self.world_goal - self.poses[..., :2], heading)
        keep = seen[..., None]
        return StepBatch(
            scans=np.where(keep, self.scans, np.float32(0.0)),
            poses=np.where(keep, self.poses, 0.0),
            velocity=np.where(keep, velocity, 0.0).astype(np.float32),
            goal=np.where(keep, goal, 0.0).astype(np.float32),
            neighbors=neighbors,
            neighbor_mask=mask,
            observed=seen.copy(),
            active=seen & ~self.truncated,
            rewards=self.rewards.copy(),
            terminated=self.terminated.copy(),
            truncated=self.truncated.copy(),
            events=self.events.copy(),
            episode_start=self.episode_start.copy(),
            env_done=self.env_done.copy(),
            position=self.poses[..., :2].copy(),
            clearance=self.clearance.copy(),
        )
