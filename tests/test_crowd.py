"""Scenario statistics and pedestrian behaviour against the paper's numbers (§V-A)."""

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from coopuq.sim import load_scenario, parallel_env
from coopuq.sim.pedestrians import GaitConfig, leg_circles
from coopuq.sim.scenarios import sample_scene

CALIBRATED = {  # scenario: (pedestrian count range (§V-A), max speed range)
    "train": ((5, 10), (0.8, 1.5)),
    "test": ((7, 10), (0.8, 1.5)),
    "unseen_layouts": ((7, 10), (0.8, 1.5)),
    "dense_crowd": ((12, 15), (0.8, 1.5)),
    "rushing": ((7, 10), (1.0, 2.0)),  # §V-A: up to 2 m/s
}
ARENAS = {"corner": (13.0, 19.0), "hall": (15.0, 17.0), "office": (13.0, 15.0)}


@pytest.mark.parametrize("name", sorted(CALIBRATED))
def test_sampled_scenes_match_the_calibrated_scenarios(name):
    cfg = load_scenario(name)
    rng = np.random.default_rng(0)
    scenes = [sample_scene(cfg, rng) for _ in range(40)]
    counts = [len(s.pedestrians) for s in scenes]
    (lo, hi), (vlo, vhi) = CALIBRATED[name]
    assert min(counts) >= lo and max(counts) <= hi
    assert len(set(counts)) >= 3  # the range is actually sampled
    radii = np.array([p.radius for s in scenes for p in s.pedestrians])
    speeds = np.array([p.speed for s in scenes for p in s.pedestrians])
    assert radii.min() >= 0.3 and radii.max() <= 0.4
    assert speeds.min() >= vlo and speeds.max() <= vhi
    assert all(s.num_robots == 3 for s in scenes)
    assert cfg.max_range == 7.0 and cfg.robot.radius == 0.2 and cfg.robot.max_speed == 1.0
    sizes = {(s.width, s.height) for s in scenes}
    if name == "unseen_layouts":
        assert len(sizes) > 10  # a new layout per episode
        assert all(13 <= w <= 19 and 13 <= h <= 19 for w, h in sizes)
    else:
        assert {s.layout for s in scenes} == {"office", "corner", "hall"}
        assert all((s.width, s.height) == ARENAS[s.layout] for s in scenes)
    # crossing routes: 12-20 m from start to goal, on the far side of the arena's centre
    for s in scenes:
        centre = np.array([s.width, s.height]) / 2
        start, goal = s.robot_starts[:, :2], s.robot_goals
        dist = np.linalg.norm(goal - start, axis=1)
        assert np.all(dist >= 6.0 - 1e-9) and np.all(dist <= 20.0 + 1e-9)  # lo halves if stuck
        assert np.mean(dist >= 12.0) > 0.8
        assert np.all(np.sum((start - centre) * (goal - centre), axis=1) < 0)
    assert cfg.pedestrian_collision == "legs" and cfg.pedestrian_goal_range == 3.0
    if name == "rushing":
        assert speeds.max() > 1.8


def _roll(env, seed, steps):
    env.reset(seed=seed)
    env.action_space("robot_0").seed(seed)
    states = [env.world_state()]
    for _ in range(steps):
        if not env.agents:
            break
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
        states.append(env.world_state())
    return states


@pytest.mark.parametrize(
    "scenario, seed", [("train", 0), ("dense_crowd", 1), ("rushing", 2), ("unseen_layouts", 3)]
)
def test_pedestrians_never_inside_obstacles_and_respect_their_speed(scenario, seed):
    env = parallel_env(scenario)
    states = _roll(env, seed, 300)
    polys = [Polygon(o) for o in states[0]["obstacles"]]
    w, h = states[0]["arena"]["width"], states[0]["arena"]["height"]
    max_speed = np.array([p.speed for p in env.scene.pedestrians])
    prev = None
    for s in states:
        pos, rad = s["humans"]["position"], s["humans"]["radius"]
        for p, r in zip(pos, rad, strict=True):
            for poly in polys:
                assert not poly.contains(Point(p))
                assert poly.distance(Point(p)) >= r - 0.05  # pymunk's contact slop
            assert -0.05 <= p[0] - r and p[0] + r <= w + 0.05
            assert -0.05 <= p[1] - r and p[1] + r <= h + 0.05
        if prev is not None:
            speed = np.linalg.norm(pos - prev, axis=-1) / env.config.dt
            assert np.all(speed <= max_speed * 1.05 + 1e-6)
        prev = pos
    moved = np.linalg.norm(
        states[-1]["humans"]["position"] - states[0]["humans"]["position"], axis=1
    )
    assert np.mean(moved > 0.5) > 0.7  # they really walk


def test_goal_changes_every_3_to_5_seconds():
    env = parallel_env("train")
    _roll(env, 5, 400)
    intervals = np.concatenate([np.diff(t) for t in env.world.crowd.goal_changes])
    assert len(intervals) > 20
    assert intervals.min() >= 3.0 - 1e-9 and intervals.max() <= 5.0 + 0.1 + 1e-9
    assert intervals.max() - intervals.min() > 1.0


def test_legs_by_hand_and_inside_the_body():
    g = GaitConfig()
    legs = leg_circles(
        np.array([[1.0, 2.0]]),
        np.array([0.0]),
        np.array([0.4]),
        np.array([np.pi / 2]),
        np.array([1.0]),
        g,
    )
    # heading +x, phase π/2, full swing: left leg forward-left, right leg back-right
    np.testing.assert_allclose(
        legs[0, 0], [1.0 + g.swing * 0.4, 2.0 + g.lateral * 0.4, g.leg_radius * 0.4]
    )
    np.testing.assert_allclose(
        legs[0, 1], [1.0 - g.swing * 0.4, 2.0 - g.lateral * 0.4, g.leg_radius * 0.4]
    )
    rng = np.random.default_rng(0)
    n = 500
    pos, r = rng.uniform(0, 10, (n, 2)), rng.uniform(0.3, 0.4, n)
    legs = leg_circles(pos, rng.uniform(-4, 4, n), r, rng.uniform(0, 7, n), rng.uniform(0, 2, n))
    reach = np.linalg.norm(legs[:, :, :2] - pos[:, None], axis=-1) + legs[:, :, 2]
    assert np.all(reach <= r[:, None])


def test_legs_swing_while_walking():
    env = parallel_env("test")
    states = _roll(env, 0, 30)
    legs = np.array([s["humans"]["legs"] for s in states])  # (T, M, 2, 3)
    centre = np.array([s["humans"]["position"] for s in states])
    offset = np.linalg.norm(legs[:, :, 0, :2] - centre, axis=-1)
    assert np.ptp(offset, axis=0).max() > 0.03
