"""The ORCA robot baseline against hand-worked scenes, and beside NavMesh on the test scenario."""

import numpy as np
import pytest

from coopuq.baselines.navmesh import NavMeshPolicy
from coopuq.baselines.orca import OrcaPolicy, OrcaRobotConfig
from coopuq.jobs.episodes import POLICIES, EpisodesConfig
from coopuq.metrics import summarize
from coopuq.sim import parallel_env
from coopuq.sim.episode import run_episode

ARENA = {"width": 10.0, "height": 10.0}


def episode(policy, scene=None, num_robots=1, seed=0, **overrides):
    env = parallel_env("test", num_robots=num_robots, **overrides)
    options = None if scene is None else {"scene": scene}
    return run_episode(env, policy, seed=seed, options=options, reset_policy=policy.reset)


def test_alone_in_an_open_arena_it_drives_straight_to_the_goal_at_full_speed():
    scene = {"arena": ARENA, "robots": [{"start": [2.0, 5.0, 0.0], "goal": [8.0, 5.0]}]}
    ep = episode(OrcaPolicy(), scene)
    assert ep.events == {"robot_0": "goal"}
    assert np.abs(ep.poses[:, 0, 1] - 5.0).max() < 1e-5  # never leaves the line y = 5
    speed = np.hypot(*ep.velocities[:, 0].T)
    assert speed.max() == pytest.approx(1.0, abs=1e-5)  # robot.max_speed
    # 0.5 s to reach 1 m/s at 2 m/s² (0.25 m), then 6 - 0.5 (goal radius) - 0.25 m at 1 m/s
    assert ep.end_step["robot_0"] * ep.dt == pytest.approx(5.75, abs=0.15)


def test_alone_its_command_is_the_navmesh_one():
    """With nobody near and the walls beyond the obstacle horizon, ORCA keeps the preferred
    velocity, which is NavMesh's."""
    scene = {"arena": ARENA, "robots": [{"start": [2.0, 5.0, 0.3], "goal": [8.0, 5.0]}]}
    env = parallel_env("test", num_robots=1)
    env.reset(seed=0, options={"scene": scene})
    orca, navmesh = OrcaPolicy(), NavMeshPolicy()
    orca.reset(env)
    navmesh.reset(env)
    for _ in range(20):
        a, b = orca(env), navmesh(env)
        assert a["robot_0"].dtype == np.float32 and a["robot_0"].shape == (2,)
        np.testing.assert_allclose(a["robot_0"], b["robot_0"], atol=1e-5)
        env.step(a)


HEAD_ON = {
    "arena": ARENA,
    "robots": [
        {"start": [2.0, 5.0, 0.0], "goal": [8.0, 5.0]},
        {"start": [8.0, 5.0, np.pi], "goal": [2.0, 5.0]},
    ],
}


def test_two_robots_swapping_head_on_pass_each_other_where_navmesh_collides():
    navmesh = episode(NavMeshPolicy(), HEAD_ON, num_robots=2)
    assert set(navmesh.events.values()) == {"collision_robot"}
    ep = episode(OrcaPolicy(), HEAD_ON, num_robots=2)
    assert ep.events == {"robot_0": "goal", "robot_1": "goal"}
    both = ep.active.all(axis=1)
    gap = np.hypot(*(ep.poses[both, 0, :2] - ep.poses[both, 1, :2]).T)
    assert gap.min() > 2 * 0.2  # two robot radii: they never touch
    assert np.abs(ep.poses[:, :, 1] - 5.0).max() > 0.1  # and they did swerve to pass


ONCOMING = {
    "arena": ARENA,
    "robots": [{"start": [3.0, 5.0, 0.0], "goal": [8.0, 5.0]}],
    "pedestrians": [{"start": [8.5, 5.0], "radius": 0.3, "speed": 1.2, "goals": [[1.0, 5.0]]}],
}


def test_a_pedestrian_walking_straight_at_a_standing_robot_is_avoided():
    """The robot starts at rest facing its goal; the pedestrian (blind to robots) walks along
    the same line straight at it. NavMesh drives into it; ORCA steps aside and arrives."""
    navmesh = episode(NavMeshPolicy(), ONCOMING)
    assert navmesh.events == {"robot_0": "collision_human"}
    ep = episode(OrcaPolicy(), ONCOMING)
    assert ep.events == {"robot_0": "goal"}
    running = ep.active[:, 0]
    assert ep.clearance[running, 0].min() > 0.0  # body to body, stricter than the leg rule


def test_the_same_seed_gives_the_same_bytes():
    """Two runs of one test episode, with another episode between them, agree bit for bit
    (pyrvo's clear_agents, which the policy avoids, made velocities vary from run to run)."""
    policy = OrcaPolicy(rng=np.random.default_rng(0))  # the job's signature
    first = episode(policy, seed=3, num_robots=3, max_steps=100)
    episode(policy, seed=4, num_robots=3, max_steps=100)
    again = episode(policy, seed=3, num_robots=3, max_steps=100)
    assert first.poses.tobytes() == again.poses.tobytes()
    assert first.events == again.events


def test_a_robot_that_is_done_is_no_longer_avoided():
    """Robot 1 starts just off robot 0's line, next to its own goal: in the first step robot 0
    avoids it, then robot 1 is done, leaves, and robot 0 keeps NavMesh's command again."""
    scene = {
        "arena": ARENA,
        "robots": [
            {"start": [2.0, 5.0, 0.0], "goal": [8.0, 5.0]},
            {"start": [3.2, 5.3, 0.0], "goal": [3.2, 5.5]},
        ],
    }
    env = parallel_env("test", num_robots=2)
    env.reset(seed=0, options={"scene": scene})
    orca, navmesh = OrcaPolicy(), NavMeshPolicy()
    orca.reset(env)
    navmesh.reset(env)
    a, b = orca(env), navmesh(env)
    assert np.abs(a["robot_0"] - b["robot_0"]).max() > 0.1  # robot 1 is in the way
    env.step(a)
    assert env.agents == ["robot_0"]  # robot 1 reached its goal
    for _ in range(20):
        a, b = orca(env), navmesh(env)
        np.testing.assert_allclose(a["robot_0"], b["robot_0"], atol=1e-5)
        env.step(a)


def test_registered_for_job_episodes():
    assert POLICIES["orca"] is OrcaPolicy
    assert EpisodesConfig(policy="orca").policy == "orca"


def test_using_it_before_reset_is_one_clear_error():
    env = parallel_env("test", num_robots=1)
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        OrcaPolicy()(env)


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("neighbor_dist", 0.0, "orca.neighbor_dist must be a finite number > 0, got 0.0"),
        ("neighbor_dist", float("nan"), "orca.neighbor_dist must be a finite number > 0"),
        ("max_neighbors", 0, "orca.max_neighbors must be a positive integer, got 0"),
        ("max_neighbors", 2.5, "orca.max_neighbors must be a positive integer, got 2.5"),
        ("time_horizon", -1.0, "orca.time_horizon must be a finite number > 0, got -1.0"),
        ("time_horizon_obst", 0, "orca.time_horizon_obst must be a finite number > 0, got 0"),
        ("margin", -0.1, "orca.margin must be a finite number >= 0, got -0.1"),
        ("margin", "wide", "orca.margin must be a finite number >= 0, got 'wide'"),
    ],
)
def test_bad_parameters_are_one_line_naming_the_field(field, value, needle):
    with pytest.raises(ValueError) as error:
        OrcaRobotConfig(**{field: value})
    assert str(error.value) == needle or str(error.value).startswith(needle)
    assert "\n" not in str(error.value)


def test_a_config_of_the_wrong_type_is_refused():
    with pytest.raises(ValueError, match="must be an OrcaRobotConfig, got dict"):
        OrcaPolicy({"margin": 0.2})


@pytest.mark.slow
def test_fewer_pedestrian_collisions_than_navmesh_on_the_test_scenario():
    rates = {}
    for name, policy in (("navmesh", NavMeshPolicy()), ("orca", OrcaPolicy())):
        env = parallel_env("test")
        eps = [run_episode(env, policy, seed=s, reset_policy=policy.reset) for s in range(20)]
        rates[name] = summarize(eps)["CR_npc"]
    print(f"CR_npc over 20 test episodes: NavMesh {rates['navmesh']:.3f}, ORCA {rates['orca']:.3f}")
    assert rates["orca"] < rates["navmesh"]
