"""Evaluation episodes: whole trajectories, the same episodes for every policy, reproducible."""

import numpy as np
import pytest
import torch

from coopuq.metrics import robot_outcomes
from coopuq.models.policy import Actor
from coopuq.rl.evaluate import RATES, evaluate_policy, evaluation_seed, policy_episodes
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.episode import run_episode
from tests.test_rl_train import smoke_setup

pytestmark = pytest.mark.usefixtures("one_torch_thread")

COMMAND = np.array([0.6, 0.2], np.float32)  # robot frame, m/s


class ConstantActor:
    """Stands in for an Actor: every robot commands COMMAND, whatever it observes."""

    def initial_hidden(self, n):
        return torch.zeros(n, 1)

    def act(self, x, hidden, starts, deterministic=True):
        n = hidden.shape[0]
        return torch.as_tensor(np.tile(COMMAND, (n, 1))), None, hidden


def test_batched_episodes_are_the_baseline_runner_s_episodes_for_the_same_seeds():
    """The reference is `run_episode` (the baselines' runner) on a CoopNavEnv reset with the
    same seeds and the same commands: poses, events, end steps, returns and clearance agree,
    whatever the number of envs the episodes are spread over."""
    setup = smoke_setup()
    env_cfg = setup.env  # 15-step episodes, 2-3 pedestrians
    got = policy_episodes(ConstantActor(), setup, None, env_cfg, episodes=3, seed=5, num_envs=2)
    env = CoopNavEnv(env_cfg)
    for k, ep in enumerate(got):
        ref = run_episode(
            env, lambda e: dict.fromkeys(e.agents, COMMAND), seed=evaluation_seed(5, k)
        )
        assert ep.events == ref.events and ep.end_step == ref.end_step
        np.testing.assert_allclose(ep.poses[..., :2], ref.poses[..., :2], atol=1e-9)
        np.testing.assert_allclose(ep.clearance, ref.clearance, rtol=1e-6)
        np.testing.assert_allclose(ep.velocities, ref.velocities, atol=1e-6)
        assert ep.returns == pytest.approx(ref.returns)
        ours, theirs = robot_outcomes(ep), robot_outcomes(ref)
        for a, b in zip(ours, theirs, strict=True):
            assert (a["agent"], a["event"]) == (b["agent"], b["event"])
            numbers = [k for k in a if k not in ("agent", "event")]
            assert [a[k] for k in numbers] == pytest.approx(
                [b[k] for k in numbers], rel=1e-5, nan_ok=True
            )
    assert (
        policy_episodes(ConstantActor(), setup, None, env_cfg, episodes=3, seed=5, num_envs=3)[
            2
        ].events
        == got[2].events
    )


def test_every_robot_of_every_episode_ends_in_exactly_one_way_and_the_run_repeats():
    setup = smoke_setup()
    env = setup.env
    torch.manual_seed(0)
    actor = Actor(setup.net).eval()
    first = evaluate_policy(actor, setup, None, env, episodes=3, seed=7, num_envs=2)
    assert first["episodes"] == 3
    assert first["robots"] == 3 * env.num_robots
    assert sum(first[k] for k in RATES) == pytest.approx(1.0)
    assert evaluate_policy(actor, setup, None, env, episodes=3, seed=7, num_envs=2) == first
