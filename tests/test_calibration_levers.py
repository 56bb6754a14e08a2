"""The world's calibration levers (issue 8), each against a hand-worked case."""

import numpy as np
import pytest

from coopuq.sim import parallel_env
from coopuq.sim.layouts import AUTHORS_ARENAS, stretch_layout, training_layout


def _pass_by(collision: str, offset: float) -> str:
    """A robot drives at 1 m/s past a standing pedestrian (r = 0.4 m) `offset` metres aside."""
    env = parallel_env("test", num_robots=1, pedestrian_collision=collision)
    scene = {
        "arena": {"width": 10.0, "height": 6.0},
        "robots": [{"start": [1.0, 3.0 + offset, 0.0], "goal": [9.0, 3.0 + offset]}],
        "pedestrians": [{"start": [5.0, 3.0], "radius": 0.4, "speed": 0.5, "goals": [[5.0, 3.0]]}],
    }
    env.reset(seed=0, options={"scene": scene})
    event = None
    while env.agents:
        _, _, _, _, infos = env.step({"robot_0": np.array([1.0, 0.0], np.float32)})
        event = infos["robot_0"]["event"]
    return event


def test_a_pass_inside_the_body_disk_misses_the_legs():
    # legs: centres 0.35 r = 0.14 m from the body centre, radius 0.22 r = 0.088 m; the robot
    # (0.2 m) passing 0.45 m from the centre keeps >= 0.45 - 0.14 - 0.088 = 0.222 m > 0.2 m
    assert _pass_by("body", 0.45) == "collision_human"  # 0.45 < 0.4 + 0.2
    assert _pass_by("legs", 0.45) == "goal"
    # straight through the middle hits the legs too (0.14 + 0.088 + 0.2 > 0)
    assert _pass_by("legs", 0.0) == "collision_human"


def test_pedestrian_goals_stay_within_the_goal_range():
    env = parallel_env("train", pedestrian_goal_range=3.0)
    env.reset(seed=3)
    crowd = env.world.crowd
    for _ in range(300):
        before = crowd.position.copy()
        changes = [len(c) for c in crowd.goal_changes]
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
        for i, c in enumerate(crowd.goal_changes):
            if len(c) > changes[i]:  # a new goal drawn this step, from where it stood
                assert np.hypot(*(crowd.goal[i] - before[i])) <= 3.0 + 0.2
        if not env.agents:
            break


def test_arrival_rule_changes_goals_on_arrival_only():
    env = parallel_env("train", pedestrian_goal_rule="arrival", pedestrian_goal_range=2.0)
    env.reset(seed=4)
    crowd = env.world.crowd
    assert np.all(np.isinf(crowd.next_change))  # no clock
    changed = 0
    for _ in range(200):
        near = np.hypot(*(crowd.goal - crowd.position).T) < 0.3
        counts = [len(c) for c in crowd.goal_changes]
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
        for i, c in enumerate(crowd.goal_changes):
            if len(c) > counts[i]:
                changed += 1
                assert near[i]  # it had arrived
        if not env.agents:
            break
    assert changed > 5


def test_authors_arenas_stretch_the_training_layouts():
    for name, (w, h) in AUTHORS_ARENAS.items():
        small = training_layout(name)
        big = stretch_layout(small, w, h)
        assert (big.width, big.height) == (w, h)
        for a, b in zip(small.obstacles, big.obstacles, strict=True):
            np.testing.assert_allclose(b, a * [w / small.width, h / small.height])


@pytest.mark.parametrize("field, value", [
    ("pedestrian_collision", "capsule"), ("robot_routes", "circle"), ("arena", "huge"),
    ("pedestrian_goal_rule", "never"), ("pedestrian_goal_range", -1.0),
    ("robot_goal_jitter", float("nan")),
])  # fmt: skip
def test_bad_lever_values_are_one_line_errors(field, value):
    with pytest.raises(ValueError, match=field):
        parallel_env("test", **{field: value})
