"""Scripted scenes: the YAML format and invalid scenes named by their problem."""

import numpy as np
import pytest
import yaml

from coopuq.sim import load_scene, parallel_env, scene_from_dict

BASE = {
    "arena": {"width": 10.0, "height": 10.0},
    "obstacles": [[[3, 3], [5, 3], [5, 4], [3, 4]]],
    "robots": [{"start": [1.0, 1.0, 0.0], "goal": [9.0, 9.0]}],
    "pedestrians": [{"start": [8, 2], "radius": 0.35, "speed": 1.2, "goals": [[2, 8]]}],
}


def with_(**changes):
    d = {k: v for k, v in BASE.items()}
    d.update(changes)
    return d


def test_valid_scene_round_trips_through_yaml(tmp_path):
    path = tmp_path / "corner.yaml"
    path.write_text(yaml.safe_dump(BASE))
    scene = load_scene(path)
    assert scene.num_robots == 1 and len(scene.pedestrians) == 1
    again = scene_from_dict(yaml.safe_load(yaml.safe_dump(scene.to_dict())))
    np.testing.assert_array_equal(again.obstacles[0], scene.obstacles[0])


def test_clockwise_obstacle_is_accepted_and_made_ccw():
    scene = scene_from_dict(with_(obstacles=[[[3, 3], [3, 4], [5, 4], [5, 3]]]))
    o = scene.obstacles[0]
    area = 0.5 * np.sum(o[:, 0] * np.roll(o[:, 1], -1) - np.roll(o[:, 0], -1) * o[:, 1])
    assert area > 0


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"obstacles": [[[0, 0], [4, 0], [4, 4], [2, 1], [0, 4]]]}, "obstacle 0 is not a convex"),
        ({"obstacles": [[[1, 1], [2, 2]]]}, "obstacle 0 is not a convex"),
        ({"obstacles": [[[8, 8], [12, 8], [12, 9], [8, 9]]]}, "obstacle 0 lies outside the arena"),
        (
            {"robots": [{"start": [4.0, 3.5, 0.0], "goal": [9.0, 9.0]}]},
            "robot 0 start .*inside an obstacle",
        ),
        (
            {"robots": [{"start": [3.0, 2.9, 0.0], "goal": [9.0, 9.0]}]},
            "robot 0 start .*inside an obstacle",
        ),
        (
            {"robots": [{"start": [1.0, 1.0, 0.0], "goal": [11.0, 5.0]}]},
            "robot 0 goal .*outside the arena",
        ),
        (
            {"robots": [{"start": [1.0, 1.0, 0.0], "goal": [4.0, 3.5]}]},
            "robot 0 goal .*inside an obstacle",
        ),
        (
            {
                "robots": [
                    {"start": [1.0, 1.0, 0.0], "goal": [9, 9]},
                    {"start": [1.2, 1.0, 0.0], "goal": [9, 1]},
                ]
            },
            "robots 0 and 1 overlap",
        ),
        (
            {"pedestrians": [{"start": [4.0, 3.5], "radius": 0.3, "speed": 1}]},
            "pedestrian 0 start .*inside",
        ),
        (
            {"pedestrians": [{"start": [8, 8], "radius": 0.3, "speed": 1, "goals": [[20, 1]]}]},
            "pedestrian 0 goal 0 .*outside",
        ),
        ({"pedestrians": [{"start": [8, 8], "radius": -1, "speed": 1}]}, "radius and speed"),
        ({"robots": [{"start": [1.0, 1.0], "goal": [9.0, 9.0]}]}, r"robots\[0\].start"),
        ({"robots": [{"start": [1.0, np.nan, 0.0], "goal": [9.0, 9.0]}]}, "NaN"),
        ({"arena": {"width": -1, "height": 3}}, "arena size"),
        ({"walls": []}, "unknown key"),
    ],
)
def test_invalid_scenes_raise_value_error_naming_the_problem(changes, match):
    with pytest.raises(ValueError, match=match):
        scene_from_dict(with_(**changes))


def test_bad_yaml_file_names_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("arena: {width: 10, height: 10}\nrobots: [{start: [1, 1, 0], goal: [20, 1]}]\n")
    with pytest.raises(ValueError, match="bad.yaml: robot 0 goal"):
        load_scene(path)
    with pytest.raises(ValueError, match="missing.yaml: cannot read"):
        load_scene(tmp_path / "missing.yaml")


def test_env_reset_with_scene_file_and_wrong_robot_count(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(BASE))
    env = parallel_env("test", num_robots=1)
    obs, _ = env.reset(options={"scene": str(path)})
    assert list(obs) == ["robot_0"]
    env3 = parallel_env("test")
    with pytest.raises(ValueError, match="scene has 1 robots"):
        env3.reset(options={"scene": BASE})


def test_scripted_pedestrian_follows_its_goals_around_the_obstacle():
    env = parallel_env("test", num_robots=1)
    scene = with_(
        pedestrians=[{"start": [4, 1.5], "radius": 0.3, "speed": 1.0, "goals": [[4, 5.5], [8, 8]]}],
        robots=[{"start": [1.0, 9.0, 0.0], "goal": [9.0, 1.0]}],
    )
    env.reset(options={"scene": scene})
    reached_first = False
    for _ in range(250):
        env.step({"robot_0": np.zeros(2)})
        p = env.world_state()["humans"]["position"][0]
        reached_first |= bool(np.hypot(*(p - [4, 5.5])) < 0.3)
    assert reached_first
    assert np.hypot(*(p - [8, 8])) < 0.2  # the last goal, where it stops
