"""The simulator's numba loops return the same bits as the numpy functions they replace.

Each loop (robots, crowd, contacts, observations, the neighbour rule for one world) is checked
against the numpy reference on random inputs, exact equality: both perform the same float64
operations in the same order, so a difference would be a real change (tests/test_sim_replay.py
checks whole episodes).
"""

from __future__ import annotations

import numpy as np
import pytest

from coopuq.geometry import relative_pose, wrap_angle
from coopuq.perception.neighbours import nearest_neighbours
from coopuq.sim.env import _ego_frames
from coopuq.sim.pedestrians import (
    GaitConfig,
    _advance_gait,
    _leg_circles_into,
    _preferred_velocities,
    leg_circles,
)
from coopuq.sim.robots import (
    RobotConfig,
    command_to_world,
    track_commands,
    track_velocity,
    turn_active,
    turn_heading,
)
from coopuq.sim.world import _touching_legs

SEEDS = range(5)


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng([seed, 2026])


@pytest.mark.parametrize("seed", SEEDS)
def test_track_commands_is_command_to_world_then_track_velocity(seed):
    rng, n = _rng(seed), 7
    action = rng.normal(0.0, 2.0, (n, 2)) * rng.choice([1e-14, 1e-3, 1.0, 1e6], (n, 1))
    heading, vel = rng.uniform(-4, 4, n), rng.normal(0.0, 0.8, (n, 2))
    active = rng.uniform(size=n) < 0.7
    cfg, dt = RobotConfig(), 0.1
    desired = command_to_world(action, heading, cfg.max_speed)
    want = np.where(active[:, None], track_velocity(vel, desired, cfg.max_accel, dt), 0.0)
    got = track_commands(action, heading, vel, active, cfg.max_speed, cfg.max_accel * dt)
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("seed", SEEDS)
def test_turn_active_is_turn_heading_for_active_robots(seed):
    rng, n = _rng(seed), 9
    heading = rng.uniform(-3.2, 3.2, n)
    heading[0] = -np.pi  # wraps to itself
    vel = rng.normal(0.0, 0.5, (n, 2)) * rng.choice([0.0, 0.04, 1.0], (n, 1))
    active = rng.uniform(size=n) < 0.7
    cfg, dt = RobotConfig(), 0.1
    want = np.where(active, turn_heading(heading, vel, cfg, dt), heading)
    pose = np.column_stack([np.zeros((n, 2)), heading])  # a strided view, as the world has
    turn_active(pose[:, 2], vel, active, cfg.max_yaw_rate * dt, cfg.turn_min_speed)
    np.testing.assert_array_equal(pose[:, 2], want)


@pytest.mark.parametrize("seed", SEEDS)
def test_leg_loop_is_leg_circles(seed):
    rng, m, gait = _rng(seed), 12, GaitConfig()
    pos, heading = rng.uniform(0, 15, (m, 2)), rng.uniform(-4, 4, m)
    radius, phase = rng.uniform(0.3, 0.4, m), rng.uniform(0, 7, m)
    vel = rng.normal(0.0, 0.9, (m, 2))
    speed = np.hypot(vel[:, 0], vel[:, 1])
    out = np.empty((m, 2, 3))
    _leg_circles_into(
        out, pos, heading, radius, phase, vel, gait.lateral, gait.leg_radius, gait.swing
    )
    np.testing.assert_array_equal(out, leg_circles(pos, heading, radius, phase, speed, gait))


@pytest.mark.parametrize("seed", SEEDS)
def test_gait_loop_is_the_numpy_update(seed):
    rng, m, stride = _rng(seed), 12, GaitConfig().stride
    old, new = rng.uniform(0, 15, (m, 2)), rng.uniform(0, 15, (m, 2))
    vel = rng.normal(0.0, 0.5, (m, 2)) * rng.choice([0.0, 0.03, 1.0], (m, 1))
    phase, heading = rng.uniform(0, 2 * np.pi, m), rng.uniform(-np.pi, np.pi, m)
    moved = np.hypot(*(new - old).T)
    want_phase = (phase + 2 * np.pi * moved / stride) % (2 * np.pi)
    walking = np.hypot(vel[:, 0], vel[:, 1]) > 0.05
    want_heading = np.where(walking, np.arctan2(vel[:, 1], vel[:, 0]), heading)
    _advance_gait(phase, heading, old, new, vel, stride)
    np.testing.assert_array_equal(phase, want_phase)
    np.testing.assert_array_equal(heading, want_heading)


@pytest.mark.parametrize("seed", SEEDS)
def test_preferred_velocity_loop_is_the_numpy_rule(seed):
    rng, m = _rng(seed), 12
    pos = rng.uniform(0, 15, (m, 2))
    target = pos + rng.normal(0, 1, (m, 2)) * rng.choice([0.0, 0.1, 3.0], (m, 1))
    final, vmax = rng.uniform(size=m) < 0.5, rng.uniform(0.8, 1.5, m)
    d = target - pos
    dist = np.hypot(d[:, 0], d[:, 1])
    speed = np.where(final, np.minimum(vmax, dist / 0.5), vmax)
    want = d * (speed / np.maximum(dist, 1e-9))[:, None]
    np.testing.assert_array_equal(_preferred_velocities(target, pos, final, vmax, 0.5), want)


@pytest.mark.parametrize("seed", SEEDS)
def test_leg_contact_loop_is_the_numpy_gap(seed):
    rng, n = _rng(seed), 4
    poses = np.column_stack([rng.uniform(0, 3, (n, 2)), rng.uniform(-3, 3, n)])
    legs = np.column_stack([rng.uniform(0, 3, (20, 2)), rng.uniform(0.05, 0.1, 20)])
    active = rng.uniform(size=n) < 0.8
    want = [
        bool(active[i] and (np.hypot(*(legs[:, :2] - poses[i, :2]).T) - legs[:, 2]).min() < 0.2)
        for i in range(n)
    ]
    assert _touching_legs(poses, active, legs, 0.2).tolist() == want
    assert not _touching_legs(poses, active, np.zeros((0, 3)), 0.2).any()


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("n,k", [(3, 2), (5, 4), (2, 4), (1, 2), (4, 0)])
def test_one_world_neighbours_are_the_batched_rule(seed, n, k):
    rng = _rng(seed)
    pos = rng.uniform(0, 6, (n, 2))
    if n > 2:
        pos[2] = pos[0] + (pos[1] - pos[0]) * [1, -1]  # equal distances from robot 0: ties
    alive = rng.uniform(size=n) < 0.75
    order, mask = nearest_neighbours(pos, alive, 5.0, k)
    want_order, want_mask = nearest_neighbours(pos[None], alive[None], 5.0, k)  # numpy path
    np.testing.assert_array_equal(order, want_order[0])
    np.testing.assert_array_equal(mask, want_mask[0])
    assert order.dtype == want_order.dtype and mask.dtype == want_mask.dtype


@pytest.mark.parametrize("seed", SEEDS)
def test_ego_frames_are_the_numpy_frames(seed):
    rng, n, k = _rng(seed), 4, 3
    pose = np.column_stack([rng.uniform(0, 10, (n, 2)), rng.uniform(-3.2, 3.2, n)])
    vel, goal = rng.normal(0, 1, (n, 2)), rng.uniform(0, 10, (n, 2))
    order, picked = nearest_neighbours(pose[:, :2], rng.uniform(size=n) < 0.8, 8.0, k)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    want_vel = np.stack([c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1]], -1)
    dg = goal - pose[:, :2]
    want_goal = np.stack([c * dg[:, 0] + s * dg[:, 1], -s * dg[:, 0] + c * dg[:, 1]], -1)
    rel = relative_pose(pose[None, :, :], pose[:, None, :])
    chosen = np.take_along_axis(rel, order[..., None], axis=1)
    want_nb = np.where(picked[..., None], chosen, 0.0).astype(np.float32)
    pose32, vel32, goal32, nb = _ego_frames(pose, vel, goal, order, picked)
    np.testing.assert_array_equal(pose32, pose.astype(np.float32))
    np.testing.assert_array_equal(vel32, want_vel.astype(np.float32))
    np.testing.assert_array_equal(goal32, want_goal.astype(np.float32))
    np.testing.assert_array_equal(nb, want_nb)
    assert np.array_equal(nb[..., 2][picked], wrap_angle(chosen[..., 2])[picked].astype(np.float32))
