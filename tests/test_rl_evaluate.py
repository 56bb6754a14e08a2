"""The learning check: rates over fresh episodes, each robot counted once, reproducible."""

import pytest
import torch

from coopuq.models.policy import Actor
from coopuq.rl.evaluate import RATES, evaluate_policy
from tests.test_rl_train import smoke_setup

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.slow
def test_every_robot_of_every_episode_ends_in_exactly_one_way_and_the_run_repeats():
    setup = smoke_setup()
    env = setup.env  # 15-step episodes
    torch.manual_seed(0)
    actor = Actor(setup.net).eval()
    first = evaluate_policy(actor, setup, None, env, episodes=3, seed=7, num_envs=2)
    assert first["episodes"] == 4  # ceil(3 / 2) episodes from each of 2 envs
    assert first["robots"] == 4 * env.num_robots
    assert sum(first[k] for k in RATES) == pytest.approx(1.0)
    assert evaluate_policy(actor, setup, None, env, episodes=3, seed=7, num_envs=2) == first
