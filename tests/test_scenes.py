"""Scripted scenes: the YAML format and invalid scenes named by their problem."""

import os
import re
from pathlib import Path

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
        (
            {"pedestrians": [{"start": [8, 8], "radius": -1, "speed": 1}]},
            r"pedestrians\[0\].radius must be positive",
        ),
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


# -- bad input is refused with one line naming the field (issue 7) ----------------------------

ROBOT = {"start": [1.0, 1.0, 0.0], "goal": [9.0, 9.0]}


def refused(scene) -> str:
    """The one-line message a bad scene is refused with."""
    with pytest.raises(ValueError) as info:
        scene_from_dict(scene)
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("field", ["speed", "radius"])
@pytest.mark.parametrize("value", [np.inf, -np.inf, np.nan, 0.0, -1.0])
def test_pedestrian_speed_and_radius_must_be_finite_and_positive(field, value):
    peds = [{"start": [8, 2]}, {"start": [8, 6], field: value}]
    message = refused(with_(pedestrians=peds))
    assert f"scene.pedestrians[1].{field}" in message


@pytest.mark.parametrize(
    "peds, robots, match",
    [
        ([{"start": [1.2, 1.0], "radius": 0.3}], [ROBOT], "pedestrian 0 start overlaps robot 0"),
        ([{"start": [1.0, 1.0], "radius": 0.3}], [ROBOT], "pedestrian 0 start overlaps robot 0"),
        (
            [{"start": [8, 2]}, {"start": [8, 8]}, {"start": [8.5, 8.2], "radius": 0.3}],
            [ROBOT],
            "pedestrian 2 start overlaps pedestrian 1 start",
        ),
        (
            [{"start": [8, 8]}],
            [ROBOT, {"start": [8.2, 7.6, 0.0], "goal": [1.0, 9.0]}],
            "pedestrian 0 start overlaps robot 1 start",
        ),
    ],
)
def test_bodies_overlapping_at_their_starts_are_refused(peds, robots, match):
    assert match in refused(with_(pedestrians=peds, robots=robots))


def test_bodies_that_only_touch_are_accepted():
    # radii 0.2 + 0.3 and centres exactly 0.5 m apart
    scene = scene_from_dict(with_(pedestrians=[{"start": [1.5, 1.0], "radius": 0.3}]))
    assert len(scene.pedestrians) == 1


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"pedestrians": 5}, "scene.pedestrians must be a list"),
        ({"pedestrians": "abc"}, "scene.pedestrians must be a list"),
        ({"pedestrians": {"start": [8, 2]}}, "scene.pedestrians must be a list"),
        ({"robots": 3}, "scene.robots must be a list"),
        ({"obstacles": 1.5}, "scene.obstacles must be a list"),
        ({"arena": 10}, "scene.arena must be a mapping"),
        ({"arena": {"width": 10}}, r"scene.arena: missing required key\(s\) \['height'\]"),
        ({"arena": {"width": 10, "height": 10, "depth": 3}}, r"scene.arena: unknown key.*depth"),
        ({"arena": {"width": True, "height": 10}}, "scene.arena.width must be a number"),
        ({"arena": {"width": "10", "height": 10}}, "scene.arena.width must be a number"),
        ({"arena": {"width": np.inf, "height": 10}}, "scene.arena.width must be a finite"),
        ({"arena": {"width": 10**400, "height": 10}}, "scene.arena.width must be a number"),
        ({"arena": {"width": 1e300, "height": 1e300}}, "larger than 10000 m"),
        ({"robots": [{"start": [1, 1, 0], "goal": [9, 9], "speed": 1}]}, r"robots\[0\]: unknown"),
        ({"robots": [{"start": [1, 1, 0]}]}, r"robots\[0\]: missing required key\(s\) \['goal'\]"),
        ({"robots": ["robot"]}, r"scene.robots\[0\] must be a mapping"),
        ({"robots": [{"start": [[1, 1, 0], [2, 2, 0]], "goal": [9, 9]}]}, r"robots\[0\].start"),
        ({"robots": [{"start": [1, True, 0], "goal": [9, 9]}]}, r"robots\[0\].start must be"),
        ({"robots": [{"start": ["1", "1", "0"], "goal": [9, 9]}]}, r"robots\[0\].start must be"),
        ({"robots": [{"start": [1, 1, 1 + 2j], "goal": [9, 9]}]}, r"robots\[0\].start must be"),
        ({"robots": [{"start": [1, 1, None], "goal": [9, 9]}]}, r"robots\[0\].start must be"),
        ({"robots": [{"start": [1, 1, 1e300], "goal": [9, 9]}]}, r"robot 0 start heading"),
        ({"robots": [{"start": [1, 1, 0], "goal": [9, np.inf]}]}, r"robots\[0\].goal.*NaN or inf"),
        ({"pedestrians": [{"start": [8, 2], "speeed": 2}]}, r"pedestrians\[0\]: unknown.*speeed"),
        ({"pedestrians": [{"radius": 0.3}]}, r"pedestrians\[0\]: missing.*start"),
        ({"pedestrians": [{"start": [8, 2], "speed": "fast"}]}, r"pedestrians\[0\].speed must be"),
        ({"pedestrians": [{"start": [8, 2], "speed": "1e3"}]}, "write 1.0e"),
        ({"pedestrians": [{"start": [8, 2], "goals": [8, 8]}]}, r"pedestrians\[0\].goals"),
        ({"pedestrians": [{"start": [8, 2], "goals": []}]}, r"pedestrians\[0\].goals"),
        ({"pedestrians": [{"start": [8, 2], "goals": [[8, 8], [1]]}]}, r"pedestrians\[0\].goals"),
        ({"obstacles": [[[3, 3], [5, 3], [5, np.nan]]]}, r"obstacles\[0\].*NaN"),
        ({"obstacles": [[3, 3, 5, 3]]}, r"scene.obstacles\[0\] must be"),
        ({"layout": ["office"]}, "scene.layout must be a name"),
    ],
)
def test_wrong_types_and_shapes_are_refused_naming_the_field(changes, match):
    assert re.search(match, refused(with_(**changes)))


def test_keys_that_are_not_names_are_refused():
    assert "scene: unknown key(s) ['1']" in refused({**BASE, 1: "x"})


def test_refused_values_are_quoted_short_and_on_one_line():
    message = refused(with_(layout=np.zeros((50, 50))))
    assert "shape (50, 50)" in message and len(message) < 200
    message = refused(with_(pedestrians="line one\nline two" * 20))
    assert len(message) < 200


def test_a_scene_that_is_not_a_mapping_is_refused():
    for bad in (None, [], "arena", 5):
        with pytest.raises(ValueError, match="scene must be a mapping"):
            scene_from_dict(bad)


@pytest.mark.parametrize(
    "content, match",
    [
        (
            b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe",
            "not a scene file: byte 0 .0x89. is not UTF-8",
        ),
        (
            b"arena: {width: 10\n",
            "not valid YAML: expected .* but got '<stream end>' .line 2",
        ),
        (b"arena: \x00", "not valid YAML: unacceptable character"),
        (b"", "scene must be a mapping, got NoneType"),
        (b"- 1\n- 2\n", "scene must be a mapping, got list"),
        (b"[" * 2000 + b"]" * 2000, "brackets nested more than 32 levels deep"),
        (b"- " * 1000 + b"x", "nested too deeply to read"),
    ],
)
def test_unreadable_scene_files_give_one_line_naming_the_file(tmp_path, content, match):
    path = tmp_path / "scene.yaml"
    path.write_bytes(content)
    with pytest.raises(ValueError) as info:
        load_scene(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    assert re.search(match, message), message


def test_a_directory_or_a_fifo_is_not_a_scene_file(tmp_path):
    with pytest.raises(ValueError, match=f"{tmp_path}: not a scene file .not a regular file."):
        load_scene(tmp_path)
    fifo = tmp_path / "scene.yaml"
    os.mkfifo(fifo)  # reading it would block forever
    with pytest.raises(ValueError, match="scene.yaml: not a scene file .not a regular file."):
        load_scene(fifo)


@pytest.mark.parametrize(
    "name, shown",
    [("a\x00b", "'a\\x00b': cannot read"), ("two\nlines", "'two\\nlines': cannot read")],
)
def test_odd_scene_paths_are_quoted_on_one_line(name, shown):
    with pytest.raises(ValueError) as info:
        load_scene(name)
    assert str(info.value).startswith(shown) and "\n" not in str(info.value)


def test_scene_files_cannot_construct_python_objects(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "evil.yaml"
    path.write_text(f"arena: !!python/object/apply:os.system ['touch {marker}']\nrobots: []\n")
    with pytest.raises(ValueError, match="evil.yaml: not valid YAML: could not determine"):
        load_scene(path)
    assert not marker.exists()


def test_scene_loading_uses_only_safe_yaml():
    import coopuq.sim.scenarios as scenarios
    import coopuq.sim.scene as scene
    import coopuq.sim.yaml_file as yaml_file

    for module in (scene, scenarios, yaml_file):
        source = Path(module.__file__).read_text()
        assert "yaml.load(" not in source and "yaml.unsafe_load" not in source
        assert "yaml.full_load" not in source and "Loader=" not in source


def test_unreachable_scripted_pedestrian_goal_is_refused_at_reset():
    # goal 1 lies in a pocket closed by four walls: the pedestrian could never get there
    pocket = [
        [[4, 4], [6, 4], [6, 4.5], [4, 4.5]],
        [[4, 5.5], [6, 5.5], [6, 6], [4, 6]],
        [[3.5, 4], [4, 4], [4, 6], [3.5, 6]],
        [[6, 4], [6.5, 4], [6.5, 6], [6, 6]],
    ]
    env = parallel_env("test", num_robots=1)
    scene = with_(
        obstacles=pocket,
        pedestrians=[{"start": [8, 8], "radius": 0.3, "goals": [[1, 8], [5, 5]]}],
    )
    with pytest.raises(ValueError, match="pedestrian 0 goal 1 at .5.00, 5.00. cannot be reached"):
        env.reset(options={"scene": scene})
    scene["pedestrians"][0]["goals"] = [[5, 5]]
    with pytest.raises(ValueError, match="pedestrian 0 goal 0 .* from its start"):
        env.reset(options={"scene": scene})


@pytest.mark.parametrize("goals", [None, [[8.0, 9.685]]])
def test_pedestrian_in_a_corridor_too_narrow_to_plan_in_is_refused_at_reset(goals):
    # 0.63 m wide: the 0.62 m pedestrian fits, but its planner keeps 0.35 m from each side
    # (the radius rounded up to 5 cm), so it could never pick a goal or a path
    pedestrian = {"start": [3.0, 9.685], "radius": 0.31}
    if goals:
        pedestrian["goals"] = goals
    scene = {
        "arena": {"width": 10, "height": 10},
        "obstacles": [[[0, 0], [10, 0], [10, 9.37], [0, 9.37]]],
        "robots": [{"start": [1.0, 9.685, 0.0], "goal": [5.0, 9.685]}],
        "pedestrians": [pedestrian],
    }
    env = parallel_env("test", num_robots=1)
    with pytest.raises(ValueError, match=r"pedestrian 0 at \(3.00, 9.69\) has no room to walk"):
        env.reset(options={"scene": scene})


def test_a_large_crowd_is_checked_for_overlaps_without_an_n_by_n_matrix():
    import tracemalloc

    grid = np.stack(np.meshgrid(np.arange(70), np.arange(70)), -1).reshape(-1, 2) * 2.0 + 1.0
    peds = [{"start": p.tolist(), "radius": 0.3} for p in grid]  # 4,900 pedestrians, 2 m apart
    scene = {
        "arena": {"width": 150, "height": 150},
        "robots": [{"start": [145.0, 145.0, 0.0], "goal": [148.0, 148.0]}],
        "pedestrians": peds,
    }
    tracemalloc.start()
    try:
        assert len(scene_from_dict(scene).pedestrians) == 4900
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50e6  # one 4,901² float64 matrix alone is 190 MB
    peds[4899]["start"] = [137.5, 139.0]  # now 0.5 m from pedestrian 4898 at (137, 139)
    assert "pedestrian 4899 start overlaps pedestrian 4898 start" in refused(scene)
