"""A decision every k world steps (coopuq.rl.decisions) against the env stepped by hand: the
summed reward with eq. 14's time penalty paid once per decision, truncation inside a
decision, the reset that is a decision of its own, Δt in the cost, and the one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from coopuq.jobs.config import compose
from coopuq.jobs.policy import setup_for
from coopuq.rl.config import predictor_device
from coopuq.rl.decisions import DecisionStepper, decision_env
from coopuq.rl.observations import ObservationConfig, PolicyObservations
from coopuq.rl.vector_env import VectorEnv, env_seed
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.scenarios import load_scenario

SMALL = {"num_pedestrians": [2, 3], "max_steps": 5}


def actions_towards_goal(goal: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(goal, axis=-1, keepdims=True)
    return 0.7 * goal / np.maximum(norm, 1e-9)


def test_the_time_penalty_is_paid_once_per_decision():
    env = load_scenario("train")
    assert decision_env(env, 1) is env
    two = decision_env(env, 2)
    assert two.reward.time_penalty == pytest.approx(env.reward.time_penalty / 2)
    assert two.reward.progress_scale == env.reward.progress_scale and two.dt == env.dt


def test_a_decision_is_k_world_steps_of_the_same_action_against_the_env_stepped_by_hand():
    env = decision_env(load_scenario("train", **SMALL), 2)
    pushed = []
    with VectorEnv(env, 1, seed=3) as venv:
        batch = venv.reset()
        stepper = DecisionStepper(venv, 2, lambda b, moved: pushed.append(moved.copy()))
        action = actions_towards_goal(batch.goal)
        first = stepper.step(action, batch)
        hand = CoopNavEnv(env, seed=env_seed(3, 0))
        hand.reset()
        names = hand.possible_agents
        total = dict.fromkeys(names, 0.0)
        for _ in range(2):  # the same action (robot frame) held for both world steps
            _, rewards, *_ = hand.step({a: action[0, names.index(a)] for a in hand.agents})
            for a, r in rewards.items():
                total[a] += r
        assert hand.world.steps == 2 and len(pushed) == 2
        np.testing.assert_allclose(first.poses[0], hand.world.robot_pose)
        np.testing.assert_array_equal(first.scans[0], hand.world.scans)
        np.testing.assert_allclose(first.rewards[0], [total[a] for a in names])
        # eq. 14 over the decision: f·Δd with one r_time of -0.1 (no event in 0.2 s here)
        assert not first.terminated.any()
        d0 = np.linalg.norm(batch.goal[0], axis=-1)
        d2 = np.linalg.norm(first.goal[0], axis=-1)
        np.testing.assert_allclose(first.rewards[0], 5.0 * (d0 - d2) - 0.1, atol=1e-5)

        second = stepper.step(actions_towards_goal(first.goal), first)  # world steps 3, 4
        third = stepper.step(actions_towards_goal(second.goal), second)  # step 5: timeout
        world = venv.local_env(0).world
        assert world.steps == 5, "the env is held after its timeout, not stepped again"
        assert third.truncated[0].all() and third.env_done[0]
        assert third.observed[0].all() and not third.active[0].any()  # the final observation
        np.testing.assert_allclose(third.poses[0], world.robot_pose)
        pushed.clear()
        fourth = stepper.step(np.zeros((1, 3, 2)), third)
        assert fourth.episode_start[0].all() and venv.local_env(0).world.steps == 0, (
            "the reset is the whole decision: no old action moves the new episode"
        )
        assert [m.tolist() for m in pushed] == [[True]]  # one env: nothing left to step


def test_k1_is_one_vector_env_step():
    env = load_scenario("train", **SMALL)
    with VectorEnv(env, 2, seed=1) as a, VectorEnv(env, 2, seed=1) as b:
        batch_a, batch_b = a.reset(), b.reset()
        stepper = DecisionStepper(b, 1, lambda *_: None)
        for _ in range(7):  # through a timeout and an auto-reset
            action = actions_towards_goal(batch_a.goal)
            acted = batch_a.active
            batch_a = a.step(action)
            batch_b = stepper.step(action, batch_b)
            np.testing.assert_array_equal(batch_b.poses, batch_a.poses)
            np.testing.assert_array_equal(batch_b.rewards, np.where(acted, batch_a.rewards, 0))
            np.testing.assert_array_equal(batch_b.truncated, acted & batch_a.truncated)


def test_the_cost_and_its_limit_count_the_decision_time():
    cfg = compose(["job=policy", "out_dir=/tmp/x", "scale=smoke", "rl.decision_interval=2"])
    assert setup_for(cfg).cost.dt == pytest.approx(0.2)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("rl.decision_interval=0", "rl.decision_interval must be a positive integer"),
        ("rl.decision_interval=11", "rl.decision_interval must be at most 10 world steps"),
        ("rl.decision_interval=two", "rl.decision_interval"),
        ("rl.teacher.name=expert", "rl.teacher.name"),
        ("rl.teacher.rounds=0", "rl.teacher.rounds must be a positive integer"),
        ("rl.teacher.action_std=5", "rl.teacher.action_std must be at most 2 m/s"),
        ("net.share_encoder=maybe", "net.share_encoder"),
        ("policy.runtime=onnx", "policy.runtime"),
        ("rl.predictor_env_steps=0", "rl.predictor_env_steps must be a positive integer"),
    ],
)
def test_bad_new_options_are_refused_in_one_line(override, message):
    with pytest.raises(ValueError, match=message) as err:
        compose(["job=policy", "out_dir=/tmp/x", override])
    assert "\n" not in str(err.value)


def test_a_rollout_that_chunks_do_not_divide_is_refused_before_any_work():
    cfg = compose(["job=policy", "out_dir=/tmp/x", "rl.rollout=50", "algo.chunk=20"])
    with pytest.raises(ValueError, match=r"^rl.rollout=50 must be a multiple of algo.chunk=20"):
        setup_for(cfg)


def test_the_predictor_budget_is_the_budget_of_methods_with_the_predictor_in_the_loop_only():
    base = ["job=policy", "out_dir=/tmp/x", "rl.total_env_steps=900", "rl.predictor_env_steps=300"]
    perception = setup_for(compose([*base, "policy=perception", "fusion=none"]))
    coopuq = setup_for(compose([*base, "policy=coopuq", "fusion=early"]))
    assert (perception.rl.total_env_steps, coopuq.rl.total_env_steps) == (900, 300)
    unset = setup_for(
        compose(
            [
                "job=policy",
                "out_dir=/tmp/x",
                "rl.total_env_steps=900",
                "rl.predictor_env_steps=null",
                "policy=coopuq",
            ]
        )
    )
    assert unset.rl.total_env_steps == 900


def test_a_delay_that_is_not_a_whole_number_of_decisions_is_refused():
    env = load_scenario("train")
    with pytest.raises(ValueError, match="multiple of rl.decision_interval") as err:
        PolicyObservations(ObservationConfig(delay=3), env, 1, decision_interval=2)
    assert "\n" not in str(err.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA device")
def test_a_cuda_predictor_without_cuda_is_one_line_and_auto_falls_back_to_the_cpu():
    with pytest.raises(ValueError, match="rl.accelerator=cuda, but this PyTorch sees no CUDA"):
        predictor_device("cuda")
    assert predictor_device("auto") == torch.device("cpu")
