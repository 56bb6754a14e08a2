"""A trained policy on fresh episodes: whole trajectories, batched over environments.

`policy_episodes` runs the episodes k = 0 … N − 1 of a world with the deterministic (mean)
action, episode k reset with `evaluation_seed(seed, k)` whatever the policy (the navigation
job resets its baselines' episodes with the same seeds, so every method meets the same
situations), spread over E lockstep environments (env e runs the episodes k ≡ e mod E) with
one batched actor and predictor forward per step. Each episode comes back as an `EpisodeRecord`
(coopuq.sim.episode), the record the baselines' `run_episode` gives, so one set of metrics
scores every method. Keep `seed` apart from the training seeds (training resets envs from
SeedSequence([rl.seed, e]) generators; the default evaluation seed is 10,000).

`evaluate_policy` is job=policy's learning check on those episodes: SR, CR, TR.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.policy import Actor
from coopuq.rl.decisions import DecisionStepper, decision_env
from coopuq.rl.observations import PolicyObservations
from coopuq.rl.step_batch import StepBatch
from coopuq.rl.train import flat
from coopuq.rl.vector_env import VectorEnv, env_seed
from coopuq.sim.episode import EpisodeRecord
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


def evaluation_seed(seed: int, episode: int) -> int:
    """The reset seed of evaluation episode `episode` (32 bits of SeedSequence([seed, k]))."""
    return env_seed(seed, episode)


class _Trace:
    """One env's episode in the making: the rows an EpisodeRecord holds."""

    def __init__(self, index: int, agents: list[str], dt: float):
        self.index, self.agents, self.dt = index, agents, dt
        self.poses, self.velocities, self.active, self.clearance = [], [], [], []
        self.events: dict[str, str] = {}
        self.end_step: dict[str, int] = {}
        self.returns = dict.fromkeys(agents, 0.0)
        self.log: list[tuple[float, str, str]] = []

    def add(self, batch: StepBatch, e: int, acted: np.ndarray | None) -> None:
        """The state after a reset (acted None) or after a step of env e."""
        heading = batch.poses[e, :, 2]
        c, s = np.cos(heading), np.sin(heading)
        v = batch.velocity[e].astype(np.float64)
        world_v = np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], -1)
        pose = np.concatenate([batch.position[e], heading[:, None]], -1)
        steps = len(self.poses)
        if acted is not None:
            ended = acted & (batch.terminated[e] | batch.truncated[e])
            for r in np.flatnonzero(acted):
                self.returns[self.agents[r]] += float(batch.rewards[e, r])
            for r in np.flatnonzero(ended):
                name = EVENTS[int(batch.events[e, r])]
                self.events[self.agents[r]] = name
                self.end_step[self.agents[r]] = steps
                self.log.append((round(steps * self.dt, 10), self.agents[r], name))
        self.poses.append(pose)
        self.velocities.append(world_v)
        self.active.append(batch.active[e].copy())
        self.clearance.append(batch.clearance[e].astype(np.float64))

    def record(self) -> EpisodeRecord:
        return EpisodeRecord(
            list(self.agents),
            self.dt,
            np.array(self.poses),
            np.array(self.velocities),
            np.array(self.active),
            self.events,
            self.end_step,
            self.returns,
            np.array(self.clearance),
            self.log,
        )


def policy_episodes(
    actor: Actor,
    setup,
    predictor: CooperativePredictor | None,
    env: EnvConfig,
    episodes: int,
    seed: int = 10_000,
    num_envs: int = 10,
    workers: int = 0,
    on_episode: Callable[[EpisodeRecord], None] | None = None,
    on_world_step: Callable[[object, np.ndarray, bool], None] | None = None,
) -> list[EpisodeRecord]:
    """The `episodes` evaluation episodes of `env` with `actor` (see module docstring), in
    episode order; `on_episode` is called as each one ends (a progress bar). `on_world_step`
    (env 0's CoopNavEnv, its robots' commands (N, 2), whether an episode starts) sees every
    world step of env 0 before it moves: a live viewer; it needs workers=0 and one env."""
    if on_world_step is not None and (workers != 0 or num_envs != 1):
        raise ValueError("a live view of a trained policy needs num_envs=1 and workers=0")
    num_envs = max(1, min(num_envs, episodes))
    queues = [
        [evaluation_seed(seed, k) for k in range(e, episodes, num_envs)] for e in range(num_envs)
    ]
    todo = [list(range(e, episodes, num_envs)) for e in range(num_envs)]
    r_n, agents = env.num_robots, [f"robot_{i}" for i in range(env.num_robots)]
    k = setup.rl.decision_interval
    env = decision_env(env, k)
    venv = VectorEnv(env, num_envs, seed=seed, workers=workers, episode_seeds=queues)
    observer = PolicyObservations(
        setup.observation, env, num_envs, setup.fusion, predictor, seed=seed, decision_interval=k
    )
    done: dict[int, EpisodeRecord] = {}
    traces: list[_Trace | None] = [None] * num_envs

    def world_step(batch: StepBatch, stepped: np.ndarray, running: np.ndarray) -> None:
        """Every world step of the envs that moved: the trajectories are kept at 10 Hz."""
        for e in np.flatnonzero(stepped):
            trace = traces[e]
            if trace is None or batch.episode_start[e, 0]:
                continue
            trace.add(batch, e, running[e])
            if batch.env_done[e]:
                done[trace.index] = trace.record()
                traces[e] = None
                if on_episode is not None:
                    on_episode(done[trace.index])

    shown = {"commands": None, "steps": 0}

    def show(batch: StepBatch, stepped: np.ndarray, running: np.ndarray) -> None:
        """Keep the trajectories; the world between two world steps of one decision goes to
        the viewer (the world a decision starts from is shown as it is made)."""
        world_step(batch, stepped, running)
        shown["steps"] += 1
        if shown["steps"] < k and stepped[0] and not batch.env_done[0]:
            on_world_step(venv.local_env(0), shown["commands"], False)

    stepper = DecisionStepper(venv, k, observer.push, world_step if on_world_step is None else show)
    try:
        batch = venv.reset()
        observer.push(batch)
        hidden = actor.initial_hidden(num_envs * r_n)
        while len(done) < episodes:
            for e in np.flatnonzero(batch.episode_start[:, 0]):
                traces[e] = _Trace(todo[e].pop(0), agents, env.dt) if todo[e] else None
                if traces[e] is not None:
                    traces[e].add(batch, e, None)
            x = flat(observer.build())
            starts = torch.as_tensor(batch.episode_start.reshape(-1))
            with torch.no_grad():
                action, _, hidden = actor.act(x, hidden, starts, deterministic=True)
            action = action.reshape(num_envs, r_n, -1).numpy()
            if on_world_step is not None:
                shown["commands"], shown["steps"] = action[0, :, :2], 0
                on_world_step(venv.local_env(0), shown["commands"], bool(starts[0]))
            batch = stepper.step(action, batch)
    finally:
        venv.close()
    return [done[k] for k in range(episodes)]


def evaluate_policy(
    actor: Actor,
    setup,
    predictor: CooperativePredictor | None,
    env: EnvConfig,
    episodes: int = 100,
    seed: int = 10_000,
    num_envs: int = 10,
) -> dict:
    """SR, CR_obs, CR_npc, CR_robot and TR over every robot of the `episodes` evaluation
    episodes (`policy_episodes`)."""
    records = policy_episodes(actor, setup, predictor, env, episodes, seed, num_envs)
    events = [ep.events[a] for ep in records for a in ep.agents]
    out = {name: float(np.mean([e == ev for e in events])) for name, ev in RATES.items()}
    return {**out, "episodes": len(records), "robots": len(events), "seed": seed}


def record_episode(
    actor: Actor,
    setup,
    predictor: CooperativePredictor | None,
    env: EnvConfig,
    seed: int = 10_000,
    episode: int = 0,
    ego: int = 0,
) -> tuple[list[dict], np.ndarray | None, np.ndarray | None]:
    """Evaluation episode `episode` (the same one `policy_episodes` runs) with every world
    snapshot (`CoopNavEnv.world_state()`, T + 1) and robot `ego`'s forecast and uncertainty
    map at the last horizon step as the policy saw them at each snapshot ((T + 1, S, S), zero
    once the ego has left; None without a predictor): the frames of Fig. 5."""
    k = setup.rl.decision_interval
    env = decision_env(env, k)
    venv = VectorEnv(env, 1, seed=seed, episode_seeds=[[evaluation_seed(seed, episode)]])
    observer = PolicyObservations(
        setup.observation, env, 1, setup.fusion, predictor, seed=seed, decision_interval=k
    )
    world = venv.local_env(0)
    states, forecast, uncertainty = [], [], []

    def snapshot(obs: dict) -> None:
        states.append(world.world_state())
        if "pred" in obs:  # the forecast of the last decision, held until the next one
            forecast.append(obs["pred"][0, ego, -1].cpu().numpy())
            uncertainty.append(obs["unc"][0, ego, -1].cpu().numpy())

    try:
        batch = venv.reset()
        observer.push(batch)
        hidden = actor.initial_hidden(env.num_robots)
        obs = observer.build()
        snapshot(obs)
        stepper = DecisionStepper(venv, k, observer.push, lambda *_: snapshot(obs))
        while not batch.env_done[0]:
            starts = torch.as_tensor(batch.episode_start.reshape(-1))
            with torch.no_grad():
                action, _, hidden = actor.act(flat(obs), hidden, starts, deterministic=True)
            batch = stepper.step(action.reshape(1, env.num_robots, -1).numpy(), batch)
            obs = observer.build()
            if "pred" in obs and forecast:  # the last world step shows the new forecast
                forecast[-1] = obs["pred"][0, ego, -1].cpu().numpy()
                uncertainty[-1] = obs["unc"][0, ego, -1].cpu().numpy()
    finally:
        venv.close()
    if not forecast:
        return states, None, None
    return states, np.stack(forecast), np.stack(uncertainty)
