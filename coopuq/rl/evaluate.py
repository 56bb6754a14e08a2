"""A policy's success on fresh episodes: SR, CR (obstacle, NPC, robot) and TR per robot.

`evaluate_policy` runs `episodes` episodes of a world (the `test` scenario by default in the
job) with the deterministic (mean) action, in E environments seeded from `seed` (keep it apart
from the training seeds: training uses SeedSequence([rl.seed, iteration])). Each environment
contributes its first ceil(episodes / E) episodes, so the set of episodes depends only on
(seed, E, episodes). Table II's full evaluation (NT, PL, AA, 3 seeds, OOD worlds) is the
navigation job's; this is the learning check of policy training.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.policy import Actor
from coopuq.rl.observations import PolicyObservations
from coopuq.rl.train import flat
from coopuq.rl.vector_env import VectorEnv
from coopuq.sim.events import (
    COLLISION_HUMAN,
    COLLISION_OBSTACLE,
    COLLISION_ROBOT,
    EVENTS,
    GOAL,
    TIMEOUT,
)
from coopuq.sim.scenarios import EnvConfig

RATES = {
    "SR": GOAL,
    "CR_obs": COLLISION_OBSTACLE,
    "CR_npc": COLLISION_HUMAN,
    "CR_robot": COLLISION_ROBOT,
    "TR": TIMEOUT,
}


def evaluate_policy(
    actor: Actor,
    setup,
    predictor: CooperativePredictor | None,
    env: EnvConfig,
    episodes: int = 100,
    seed: int = 10_000,
    num_envs: int = 10,
) -> dict:
    """Rates over every robot of `episodes` episodes (see module docstring)."""
    num_envs = min(num_envs, episodes)
    per_env = math.ceil(episodes / num_envs)
    r_n = env.num_robots
    venv = VectorEnv(env, num_envs, seed=seed)
    observer = PolicyObservations(
        setup.observation, env, num_envs, setup.fusion, predictor, seed=seed
    )
    finished = np.zeros(num_envs, np.int64)  # episodes each env has completed
    events: list[int] = []
    try:
        batch = venv.reset()
        observer.push(batch)
        obs = observer.build()
        hidden = actor.initial_hidden(num_envs * r_n)
        while (finished < per_env).any():
            x = flat(obs)
            starts = torch.as_tensor(batch.episode_start.reshape(-1))
            with torch.no_grad():
                action, _, hidden = actor.act(x, hidden, starts, deterministic=True)
            acted = batch.active
            batch = venv.step(action.reshape(num_envs, r_n, -1).numpy())
            observer.push(batch)
            obs = observer.build()
            ended = acted & (batch.terminated | batch.truncated)
            counting = finished < per_env
            for e, r in zip(*np.nonzero(ended & counting[:, None]), strict=True):
                events.append(int(batch.events[e, r]))
            finished += batch.env_done & counting
    finally:
        venv.close()
    codes = np.array(events)
    out = {name: float(np.mean(codes == EVENTS.index(ev))) for name, ev in RATES.items()}
    return {**out, "episodes": int(per_env * num_envs), "robots": len(events), "seed": seed}
