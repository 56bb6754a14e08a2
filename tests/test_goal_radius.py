"""The goal radius is the scenario's (EnvConfig.goal_radius), one value for the event and eq. 13."""

import numpy as np
import pytest

from coopuq.sim import parallel_env
from coopuq.sim.events import GOAL
from coopuq.sim.reward import RewardConfig

SCENE = {
    "arena": {"width": 10.0, "height": 10.0},
    "robots": [{"start": [2.0, 2.0, 0.0], "goal": [8.0, 2.0]}],
}


def drive_to_goal(goal_radius: float) -> list[tuple[float, float, str | None]]:
    """(distance to goal, reward, event) of each step of a robot driving straight at its goal."""
    env = parallel_env("test", num_robots=1, goal_radius=goal_radius)
    env.reset(seed=0, options={"scene": SCENE})
    steps = []
    while env.agents:
        _, rew, _, _, infos = env.step({"robot_0": np.array([1.0, 0.0], np.float32)})
        info = infos["robot_0"]
        steps.append((info["distance_to_goal"], rew["robot_0"], info["event"]))
    return steps


@pytest.mark.parametrize("goal_radius", [0.3, 0.5, 1.5])
def test_goal_event_and_goal_reward_fire_together_at_the_scenario_radius(goal_radius):
    steps = drive_to_goal(goal_radius)
    *before, (last_distance, last_reward, last_event) = steps
    assert last_event == GOAL and last_distance < goal_radius
    assert last_reward == RewardConfig().goal
    for distance, reward, event in before:
        assert event is None and distance >= goal_radius
        assert reward != RewardConfig().goal and abs(reward) < 1.0  # eq. 14 progress only


def test_a_larger_radius_ends_the_drive_earlier_by_the_extra_distance():
    near, far = drive_to_goal(0.5), drive_to_goal(1.5)
    # 1 m further from the goal at 1 m/s and 10 Hz: ten steps sooner (one of slack for rounding)
    assert 9 <= len(near) - len(far) <= 11


def test_the_reward_has_no_radius_of_its_own():
    with pytest.raises(TypeError):
        RewardConfig(goal_radius=0.5)
    with pytest.raises(ValueError, match=r"unknown reward option\(s\) \['goal_radius'\]"):
        parallel_env("test", reward={"goal_radius": 1.5})
