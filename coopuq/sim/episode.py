"""Running an episode with a policy and recording what happened."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from coopuq.sim.env import CoopNavEnv


@dataclass
class EpisodeRecord:
    """Per-robot trajectories (T+1, N, ·), events and returns of one episode."""

    agents: list[str]
    dt: float
    poses: np.ndarray  # (T+1, N, 3)
    velocities: np.ndarray  # (T+1, N, 2) world frame
    active: np.ndarray  # (T+1, N) bool, before each step's removal
    events: dict[str, str]
    end_step: dict[str, int]
    returns: dict[str, float]
    # (T+1, N) m to the nearest pedestrian (World.pedestrian_clearance); None: not recorded
    clearance: np.ndarray | None = None
    log: list[tuple[float, str, str]] = field(default_factory=list)  # (time, agent, event)
    states: list[dict] = field(default_factory=list)  # world snapshots when recorded


def run_episode(
    env: CoopNavEnv,
    policy: Callable[[CoopNavEnv], dict],
    seed: int | None = None,
    options: dict | None = None,
    record_states: bool = False,
    reset_policy: Callable[[CoopNavEnv], None] | None = None,
) -> EpisodeRecord:
    """Reset `env` (seed, options), act with `policy(env)` until every robot is done."""
    env.reset(seed=seed, options=options)
    if reset_policy is not None:
        reset_policy(env)
    w = env.world
    poses, vels, active = [w.robot_pose.copy()], [w.robot_vel.copy()], [w.active.copy()]
    clearance = [w.pedestrian_clearance()]
    states = [env.world_state()] if record_states else []
    returns = dict.fromkeys(env.possible_agents, 0.0)
    events: dict[str, str] = {}
    end_step: dict[str, int] = {}
    log = []
    while env.agents:
        _, rewards, terms, truncs, infos = env.step(policy(env))
        for a, r in rewards.items():
            returns[a] += r
            if terms[a] or truncs[a]:
                events[a] = infos[a]["event"]
                end_step[a] = w.steps
                log.append((w.time, a, infos[a]["event"]))
        poses.append(w.robot_pose.copy())
        vels.append(w.robot_vel.copy())
        active.append(w.active.copy())
        clearance.append(w.pedestrian_clearance())
        if record_states:
            states.append(env.world_state())
    return EpisodeRecord(
        list(env.possible_agents),
        env.config.dt,
        np.array(poses),
        np.array(vels),
        np.array(active),
        events,
        end_step,
        returns,
        np.array(clearance),
        log,
        states,
    )
