"""Each terminal event from a scripted scene, with hand-worked times and rewards."""

import numpy as np
import pytest

from coopuq.sim import parallel_env

ARENA = {"width": 10.0, "height": 10.0}
SQUARE = [[5.0, 4.0], [6.0, 4.0], [6.0, 6.0], [5.0, 6.0]]


def make(num_robots=1, **kw):
    return parallel_env("test", num_robots=num_robots, **kw)


def rollout(env, scene, action_fn, max_steps=500):
    obs, infos = env.reset(seed=0, options={"scene": scene})
    history = []
    for _ in range(max_steps):
        if not env.agents:
            break
        actions = {a: np.asarray(action_fn(a, obs[a]), np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(actions)
        history.append((rew, term, trunc, infos))
    return history


def final(history, agent):
    for rew, term, trunc, infos in history:
        if agent in rew and (term[agent] or trunc[agent]):
            return rew[agent], infos[agent]
    raise AssertionError(f"{agent} never finished")


def test_collision_with_obstacle_ends_episode_with_minus_10():
    env = make()
    scene = {
        "arena": ARENA,
        "obstacles": [SQUARE],
        "robots": [{"start": [2.0, 5.0, 0.0], "goal": [8.0, 5.0]}],
    }
    hist = rollout(env, scene, lambda a, o: (1.0, 0.0))
    reward, info = final(hist, "robot_0")
    assert info["event"] == "collision_obstacle" and reward == -10.0
    # 0.5 s to reach 1 m/s (0.25 m), then 2.55 m more at 1 m/s: contact at ~3.05 s
    assert 2.9 <= info["time"] <= 3.2
    assert env.agents == []


def test_driving_into_the_wall_is_an_obstacle_collision():
    env = make()
    scene = {"arena": ARENA, "robots": [{"start": [1.0, 5.0, np.pi], "goal": [8.0, 5.0]}]}
    reward, info = final(rollout(env, scene, lambda a, o: (1.0, 0.0)), "robot_0")
    assert info["event"] == "collision_obstacle" and reward == -10.0
    assert info["time"] <= 1.2


def test_pedestrian_walking_into_a_standing_robot_is_a_human_collision():
    env = make()
    scene = {
        "arena": ARENA,
        "robots": [{"start": [4.0, 5.0, 0.0], "goal": [4.0, 1.0]}],
        "pedestrians": [{"start": [8.0, 5.0], "radius": 0.3, "speed": 1.0, "goals": [[1.0, 5.0]]}],
    }
    reward, info = final(rollout(env, scene, lambda a, o: (0.0, 0.0)), "robot_0")
    assert info["event"] == "collision_human" and reward == -20.0
    # the pedestrian covers 4 - 0.5 = 3.5 m at <= 1 m/s
    assert 3.4 <= info["time"] <= 5.0


def test_two_robots_head_on_both_collide_with_minus_15():
    env = make(num_robots=2)
    scene = {
        "arena": ARENA,
        "robots": [
            {"start": [3.0, 5.0, 0.0], "goal": [9.0, 5.0]},
            {"start": [7.0, 5.0, np.pi], "goal": [1.0, 5.0]},
        ],
    }
    hist = rollout(env, scene, lambda a, o: (1.0, 0.0))
    for agent in ("robot_0", "robot_1"):
        reward, info = final(hist, agent)
        assert info["event"] == "collision_robot" and reward == -15.0


def test_goal_reached_gives_plus_10_and_progress_reward_is_positive():
    env = make()
    scene = {"arena": ARENA, "robots": [{"start": [2.0, 2.0, 0.0], "goal": [5.0, 2.0]}]}
    hist = rollout(env, scene, lambda a, o: (1.0, 0.0))
    # hand-worked eq. 14: step 1 moves 0.02 m (0.2 m/s after a 2 m/s² step): 5*0.02 - 0.1 = 0
    # step 2 moves 0.04 m: 5*0.04 - 0.1 = 0.1
    assert hist[0][0]["robot_0"] == pytest.approx(0.0, abs=1e-9)
    assert hist[1][0]["robot_0"] == pytest.approx(0.1, abs=1e-9)
    reward, info = final(hist, "robot_0")
    assert info["event"] == "goal" and reward == 10.0
    # goal when d < 0.5: 2.5 m = 0.25 m accelerating + 2.25 m at 1 m/s -> 2.75 s
    assert info["time"] == pytest.approx(2.8, abs=0.11)


def test_moving_away_from_the_goal_is_penalised():
    env = make()
    scene = {"arena": ARENA, "robots": [{"start": [5.0, 5.0, 0.0], "goal": [8.0, 5.0]}]}
    hist = rollout(env, scene, lambda a, o: (-1.0, 0.0), max_steps=3)
    assert hist[0][0]["robot_0"] == pytest.approx(5 * -0.02 - 0.1, abs=1e-9)


def test_standing_still_times_out_at_exactly_40_s():
    env = make()
    scene = {"arena": ARENA, "robots": [{"start": [2.0, 2.0, 0.0], "goal": [8.0, 8.0]}]}
    hist = rollout(env, scene, lambda a, o: (0.0, 0.0), max_steps=1000)
    assert len(hist) == 400
    rew, term, trunc, infos = hist[-1]
    assert trunc["robot_0"] and not term["robot_0"]
    assert infos["robot_0"]["event"] == "timeout" and infos["robot_0"]["time"] == 40.0
    assert all(h[3]["robot_0"]["event"] is None for h in hist[:-1])


def test_done_robot_leaves_the_world_and_others_continue():
    env = make(num_robots=2)
    scene = {
        "arena": ARENA,
        "robots": [
            {"start": [1.0, 5.0, np.pi], "goal": [8.0, 5.0]},
            {"start": [5.0, 2.0, 0.0], "goal": [5.0, 8.0]},
        ],
    }
    env.reset(seed=0, options={"scene": scene})
    for _ in range(15):
        env.step(
            {
                a: np.array([1.0, 0.0] if a == "robot_0" else [0.0, 0.0], np.float32)
                for a in env.agents
            }
        )
    assert env.agents == ["robot_1"]
    state = env.world_state()
    assert state["robots"]["active"].tolist() == [False, True]
    assert state["robots"]["event"] == ["collision_obstacle", None]
