"""Bad scenario names, environment options, actions and seeds are refused with one line; the
world cannot be changed through an observation (issue 7)."""

import re

import numpy as np
import pytest

from coopuq.paths import config_dir
from coopuq.sim import EnvConfig, load_scenario, parallel_env
from coopuq.sim.robots import RobotConfig, action_velocity, clip_speed
from coopuq.sim.scenarios import scenario_names

SCENARIOS = ["dense_crowd", "rushing", "test", "train", "unseen_layouts"]
OPEN_ROOM = {"arena": {"width": 12, "height": 12}}


def one_line(call, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as info:
        call(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message and message
    return message


# -- scenario names ---------------------------------------------------------------------------


def test_every_shipped_scenario_loads_by_its_plain_name():
    assert scenario_names() == SCENARIOS
    for name in SCENARIOS:
        assert load_scenario(name).scenario == name


@pytest.mark.parametrize(
    "name", ["../x", "../scale/demo", "train/../test", "/etc/passwd", "train.yaml", "tr ain", ""]
)
def test_scenario_names_cannot_leave_the_scenario_directory(tmp_path, name):
    message = one_line(load_scenario, name)
    assert f"a scenario is a plain name (letters, digits, _ and -), got {name!r}" in message
    assert f"known scenarios: {SCENARIOS}" in message


def test_a_yaml_file_outside_the_scenario_directory_is_not_loaded(tmp_path):
    # a relative name that would resolve to this file: it must be refused, not read
    outside = tmp_path / "evil.yaml"
    outside.write_text("scenario: evil\nnum_robots: 1\n")
    relative = "../" * (len((config_dir() / "scenario").resolve().parts) - 1)
    name = f"{relative}{str(tmp_path).lstrip('/')}/evil"
    assert (config_dir() / "scenario" / f"{name}.yaml").resolve() == outside.resolve()
    assert "a scenario is a plain name" in one_line(parallel_env, name)


@pytest.mark.parametrize("name", [None, 5, ["train"]])
def test_scenario_names_that_are_not_strings_are_refused(name):
    assert "a scenario is a plain name" in one_line(load_scenario, name)


def test_unknown_plain_scenario_lists_the_known_ones():
    message = one_line(parallel_env, "nope")
    assert message == f"unknown scenario 'nope'; known scenarios: {SCENARIOS}"


# -- environment options ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"dt": float("nan")}, "dt must be a finite number > 0, got nan"),
        ({"dt": 0}, "dt must be a finite number > 0"),
        ({"max_range": float("inf")}, "max_range must be a finite number > 0"),
        ({"goal_radius": "0.5"}, "goal_radius must be a finite number > 0"),
        ({"comm_radius": -1.0}, "comm_radius must be a number >= 0"),
        ({"comm_radius": float("nan")}, "comm_radius must be a number >= 0"),
        ({"num_robots": 0}, "num_robots must be an integer >= 1"),
        ({"num_robots": True}, "num_robots must be an integer >= 1"),
        ({"num_beams": 2.5}, "num_beams must be an integer >= 1"),
        ({"max_neighbors": -1}, "max_neighbors must be an integer >= 0"),
        ({"num_pedestrians": [1.5, 3]}, "num_pedestrians must be a range"),
        ({"pedestrian_speed": [float("nan"), 1.0]}, "pedestrian_speed must be a range"),
        ({"pedestrian_speed": [1.0, float("inf")]}, "pedestrian_speed must be a range"),
        ({"pedestrian_speed": [2.0, 1.0]}, r"pedestrian_speed must be .* low <= high"),
        ({"goal_interval": 3.0}, "goal_interval must be a range"),
        ({"layouts": ["nowhere"]}, "layouts: unknown layout 'nowhere'"),
        ({"layouts": []}, "layouts must name at least one layout"),
        ({"robot": {"radiuss": 0.3}}, r"unknown robot option\(s\) \['radiuss'\]"),
        ({"robot": {"max_speed": float("inf")}}, "robot.max_speed must be a finite number > 0"),
        ({"robot": 5}, "robot must be a mapping"),
        ({"reward": {"goall": 1.0}}, r"unknown reward option\(s\) \['goall'\]"),
        ({"num_robot": 2}, "unknown environment option"),
    ],
)
def test_bad_environment_options_are_refused_naming_the_option(overrides, match):
    message = one_line(parallel_env, "train", **overrides)
    assert message.startswith("scenario 'train': ")
    assert re.search(match, message), message


def test_the_checks_live_in_the_config_dataclasses():
    with pytest.raises(ValueError, match="dt must be"):
        EnvConfig(dt=-0.1)
    with pytest.raises(ValueError, match="robot.radius must be"):
        RobotConfig(radius=float("nan"))
    assert EnvConfig(comm_radius=float("inf")).comm_radius == float("inf")


def test_sampled_pedestrians_never_overlap_even_when_configured_large():
    # radii up to 0.7 m: the 1 m spacing of the defaults would let them overlap
    env = parallel_env("test", pedestrian_radius=[0.6, 0.7], num_pedestrians=[5, 5])
    for seed in range(3):
        env.reset(seed=seed)
        state = env.world_state()
        humans = state["humans"]
        d = np.hypot(*(humans["position"][:, None] - humans["position"][None]).transpose(2, 0, 1))
        reach = humans["radius"][:, None] + humans["radius"][None]
        assert np.all(np.triu(d >= reach, 1) | np.tri(len(d), dtype=bool))


# -- actions ------------------------------------------------------------------------------


def one_robot():
    env = parallel_env("test", num_robots=1)
    scene = {**OPEN_ROOM, "robots": [{"start": [6.0, 6.0, 0.3], "goal": [11.0, 11.0]}]}
    env.reset(options={"scene": scene})
    return env


def drive(action, steps=12):
    env = one_robot()
    for _ in range(steps):
        env.step({"robot_0": action})
    return env.world_state()["robots"]


@pytest.mark.parametrize(
    "huge, unit", [([1.7e308, 1.7e308], [1.0, 1.0]), ([-1.7e308, 1e308], [-1.7, 1.0])]
)
def test_huge_actions_are_clipped_keeping_their_direction(huge, unit):
    moved, reference = drive(np.array(huge)), drive(np.array(unit))
    assert np.linalg.norm(moved["velocity"][0]) > 0.9  # it drives (the overflow stopped it)
    np.testing.assert_allclose(moved["pose"], reference["pose"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(moved["velocity"], reference["velocity"], rtol=0, atol=1e-12)


def test_huge_actions_are_scaled_into_range_before_the_speed_norm():
    for huge in ([1.7e308, 1.7e308], [1e308, -1e-300], [-5e200, 2.5e200]):
        vx, vy = action_velocity(np.array(huge), "robot_0")
        assert np.isfinite(np.hypot(vx, vy)) and np.hypot(vx, vy) > 1e100
        assert np.arctan2(vy, vx) == pytest.approx(np.arctan2(huge[1], huge[0]), abs=1e-15)
        v = clip_speed(np.array([[vx, vy]]), 1.0)[0]
        assert np.hypot(*v) == pytest.approx(1.0)
    # ordinary actions pass through bit for bit
    assert action_velocity(np.array([0.3, -2.5], np.float32), "a") == (
        float(np.float32(0.3)),
        -2.5,
    )


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.array([1 + 1j, 0]), "must be real numbers .vx, vy., got dtype complex128"),
        (np.array([1 + 0j, 0]), "dtype complex128"),
        ([1j, 0.0], "dtype complex128"),
        (np.array([True, False]), "dtype bool"),
        (np.array(["1", "0"]), "dtype <U1"),
        (["1.0", "0.0"], "dtype <U3"),
        (np.array([None, 1.0]), "dtype object"),
        ([[1.0], [2.0, 3.0]], "got unreadable"),
        ({"vx": 1.0}, "dtype object"),
        ("fast", "dtype <U4"),
        (np.array([np.nan, 0.0]), r"contains NaN or inf: \[nan, 0.0\]"),
        ([0.0, -np.inf], r"contains NaN or inf: \[0.0, -inf\]"),
        (np.array([1e4000, 0], dtype=np.longdouble), "contains NaN or inf"),
        (5.0, r"shape \(2,\) .* got shape \(\)"),
        (np.zeros((1, 2)), r"got shape \(1, 2\)"),
        (np.zeros(0), r"got shape \(0,\)"),
    ],
)
def test_bad_actions_are_refused_naming_the_agent(bad, match):
    env = parallel_env("test")
    env.reset(seed=0)
    state = env.world_state()
    actions = {a: np.zeros(2) for a in env.agents}
    actions["robot_1"] = bad
    message = one_line(env.step, actions)
    assert "robot_1" in message
    assert re.search(match, message), message
    # refused before anything moved
    after = env.world_state()
    assert after["step"] == state["step"] and env.agents == ["robot_0", "robot_1", "robot_2"]
    assert after["robots"]["pose"].tobytes() == state["robots"]["pose"].tobytes()


@pytest.mark.parametrize(
    "action", [[1, 0], np.array([1, 0], np.int8), np.array([1, 0], np.float16), (0.5, 0.5)]
)
def test_real_actions_of_any_real_dtype_are_accepted(action):
    env = one_robot()
    env.step({"robot_0": action})


def test_actions_must_be_a_dict_of_known_agents():
    env = parallel_env("test")
    env.reset(seed=0)
    assert "actions must be a dict" in one_line(env.step, [np.zeros(2)] * 3)
    actions = {a: np.zeros(2) for a in env.agents}
    message = one_line(env.step, {**actions, "robot_9": np.zeros(2)})
    assert "unknown agent(s) ['robot_9']" in message


def test_actions_for_agents_that_are_done_are_ignored():
    env = parallel_env("test", num_robots=2)
    scene = {
        **OPEN_ROOM,
        "robots": [
            {"start": [1.0, 6.0, np.pi], "goal": [8.0, 6.0]},
            {"start": [6.0, 2.0, 0.0], "goal": [6.0, 10.0]},
        ],
    }
    env.reset(options={"scene": scene})
    while "robot_0" in env.agents:  # it drives into the wall behind it
        env.step({"robot_0": [1.0, 0.0], "robot_1": [0.0, 0.0]})
    env.step({"robot_0": [1.0, 0.0], "robot_1": [0.0, 0.0]})
    assert env.agents == ["robot_1"]


# -- observations and seeds -------------------------------------------------------------------


def test_observations_are_read_only_and_the_world_keeps_its_scans():
    env = parallel_env("test")
    obs, _ = env.reset(seed=0)
    for _ in range(2):
        ranges = env.world_state()["lidar"]["ranges"]
        for agent, o in obs.items():
            for key, value in o.items():
                with pytest.raises(ValueError, match="read-only"):
                    value[...] = 0
                assert env.observation_space(agent)[key].contains(value)
        np.testing.assert_array_equal(env.world_state()["lidar"]["ranges"], ranges)
        np.testing.assert_array_equal(obs["robot_0"]["scan"], ranges[0])
        obs, *_ = env.step({a: np.array([0.5, 0.0]) for a in env.agents})


@pytest.mark.parametrize("seed", [-1, 1.5, "abc", True, [1, 2]])
def test_bad_seeds_are_refused(seed):
    env = parallel_env("test")
    assert "seed must be None or an integer >= 0" in one_line(env.reset, seed=seed)
    assert "seed must be None or an integer >= 0" in one_line(parallel_env, "test", seed=seed)


def test_numpy_integer_seeds_are_seeds():
    a, b = parallel_env("test"), parallel_env("test")
    a.reset(seed=np.int64(7))
    b.reset(seed=7)
    assert a.world_state()["humans"]["position"].tobytes() == (
        b.world_state()["humans"]["position"].tobytes()
    )


def test_reset_options_must_be_a_dict():
    env = parallel_env("test")
    assert "reset options must be a dict or None" in one_line(env.reset, options=5)
