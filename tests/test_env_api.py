"""The PettingZoo API, observations, determinism and bad input."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from coopuq.sim import parallel_env


def test_parallel_api():
    parallel_api_test(parallel_env("train", seed=0), num_cycles=200)


def test_parallel_seed():
    parallel_seed_test(lambda: parallel_env("test"), num_cycles=60)


@pytest.mark.parametrize("scenario", ["train", "test", "unseen_layouts", "dense_crowd", "rushing"])
def test_observations_lie_in_their_spaces(scenario):
    env = parallel_env(scenario)
    obs, infos = env.reset(seed=1)
    for _ in range(5):
        for a in env.agents:
            assert env.observation_space(a).contains(obs[a]), a
            assert infos[a]["event"] is None
        obs, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})


def test_observation_content_by_hand():
    env = parallel_env("test", num_robots=3)
    scene = {
        "arena": {"width": 10, "height": 10},
        "robots": [
            {"start": [2.0, 2.0, np.pi / 2], "goal": [2.0, 6.0]},
            {"start": [5.0, 2.0, 0.0], "goal": [8.0, 8.0]},
            {"start": [9.5, 9.5, 0.0], "goal": [1.0, 9.0]},
        ],
    }
    obs, _ = env.reset(options={"scene": scene})
    o = obs["robot_0"]
    # facing +y: the goal 4 m ahead is (4, 0) in the robot frame
    np.testing.assert_allclose(o["goal"], [4.0, 0.0], atol=1e-6)
    # robot_1 is 3 m to the robot's right, heading -π/2 relative; robot_2 (10.6 m) is out of range
    np.testing.assert_allclose(o["neighbors"][0], [0.0, -3.0, -np.pi / 2], atol=1e-6)
    assert o["neighbor_mask"].tolist() == [1, 0]
    # beam k points at -π + kπ/360: beam 360 (forward) sees the far wall 8 m away -> max range 7
    assert o["scan"][360] == pytest.approx(7.0)
    # beam 0 (backward) sees the wall 2 m behind
    assert o["scan"][0] == pytest.approx(2.0, abs=1e-4)


def test_same_seed_same_episode_different_seed_different():
    def run(seed):
        env = parallel_env("train")
        obs, _ = env.reset(seed=seed)
        env.action_space("robot_0").seed(seed)
        scans = []
        for _ in range(30):
            acts = {a: env.action_space("robot_0").sample() for a in env.agents}
            obs, *_ = env.step(acts)
            scans.append(np.concatenate([obs[a]["scan"] for a in sorted(obs)]))
        return np.concatenate(scans), env.world_state()["humans"]["position"]

    a, pa = run(3)
    b, pb = run(3)
    c, _ = run(4)
    assert a.tobytes() == b.tobytes() and pa.tobytes() == pb.tobytes()
    assert a.shape != c.shape or a.tobytes() != c.tobytes()


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.array([np.nan, 0.0]), "robot_0.*NaN"),
        (np.array([np.inf, 0.0]), "robot_0.*NaN or inf"),
        (np.zeros(3), "robot_0.*shape"),
        (np.zeros((2, 1)), "robot_0.*shape"),
    ],
)
def test_bad_actions_name_the_agent(bad, match):
    env = parallel_env("test")
    env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in env.agents}
    acts["robot_0"] = bad
    with pytest.raises(ValueError, match=match):
        env.step(acts)


def test_missing_action_is_an_error():
    env = parallel_env("test")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="robot_2"):
        env.step({"robot_0": np.zeros(2), "robot_1": np.zeros(2)})


def test_speeds_beyond_the_limit_are_clipped():
    env = parallel_env("test", num_robots=1)
    scene = {
        "arena": {"width": 12, "height": 12},
        "robots": [{"start": [2.0, 6.0, 0.0], "goal": [11.0, 11.0]}],
    }
    env.reset(options={"scene": scene})
    env.step({"robot_0": np.array([5.0, 0.0])})
    # the acceleration limit: 2 m/s² for one 0.1 s step
    assert np.linalg.norm(env.world_state()["robots"]["velocity"][0]) == pytest.approx(0.2)
    for _ in range(9):
        env.step({"robot_0": np.array([5.0, 0.0])})
    v = env.world_state()["robots"]["velocity"][0]
    np.testing.assert_allclose(v, [1.0, 0.0], atol=1e-12)  # clipped to 1 m/s, direction kept


def test_unknown_scenario_and_option():
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        parallel_env("nope")
    with pytest.raises(ValueError, match="unknown environment option"):
        parallel_env("train", num_robot=2)
