"""The vectorised collector: worker-count invariance, auto-reset, the masks, truncation, and the
batch against the env's own observations."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from coopuq.rl.step_batch import EVENT_CODES, NO_EVENT
from coopuq.rl.vector_env import VectorEnv, env_seed
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.events import TIMEOUT
from coopuq.sim.scenarios import load_scenario

MAX_STEPS = 25
# a short episode with few pedestrians; robots driven at their goals collide on the way
SMALL = {"max_steps": MAX_STEPS, "num_pedestrians": [2, 3], "goal_radius": 2.0}


def towards_goal(batch) -> np.ndarray:
    """Full speed at the goal (the robot frame), so robots travel, collide and time out."""
    norm = np.linalg.norm(batch.goal, axis=-1, keepdims=True)
    return batch.goal / np.maximum(norm, 1e-9)


def rollout(envs: VectorEnv, steps: int, noise_seed: int = 0) -> list:
    rng = np.random.default_rng(noise_seed)
    batches = [envs.reset()]
    for _ in range(steps):
        actions = towards_goal(batches[-1]) + rng.normal(0.0, 0.3, (envs.num_envs, 3, 2))
        batches.append(envs.step(actions))
    return batches


def assert_same(a, b):
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert x.dtype == y.dtype and np.array_equal(x, y), f.name


def test_transitions_do_not_depend_on_the_worker_count_and_ctrl_c_closes_the_workers():
    cfg = load_scenario("train", **{**SMALL, "max_steps": 6})
    steps = 2 * 6 + 3  # through at least one auto-reset of every env
    with VectorEnv(cfg, 2, seed=4) as local:
        expected = rollout(local, steps)
        assert isinstance(local.local_env(1), CoopNavEnv)
    assert sum(b.episode_start.all(1).sum() for b in expected[1:]) >= 2
    envs = VectorEnv(cfg, 2, seed=4, workers=1)  # 2 workers and uneven blocks: slow tests
    procs = list(envs._procs)
    with pytest.raises(ValueError, match="local_env needs workers=0"):
        envs.local_env(0)
    try:
        for want, got in zip(expected, rollout(envs, steps), strict=True):
            assert_same(want, got)

        def interrupted(command, actions, hold=None):  # Ctrl-C while the workers step
            for conn in envs._conns:
                conn.send((command, (actions[:1], None)))
            raise KeyboardInterrupt

        envs._exchange = interrupted
        with pytest.raises(KeyboardInterrupt):
            envs.step(np.zeros((2, 3, 2)))
        assert envs._procs == [] and all(p.exitcode is not None for p in procs)
        with pytest.raises(RuntimeError, match="closed"):
            envs.reset()
    finally:
        envs.close()


@pytest.mark.slow
def test_a_dead_worker_is_reported_and_the_others_closed():
    cfg = load_scenario("train", **SMALL)
    envs = VectorEnv(cfg, 3, seed=0, workers=2)
    try:
        envs.reset()
        procs = list(envs._procs)
        procs[1].kill()
        with pytest.raises(RuntimeError, match="environment worker 1 exited unexpectedly"):
            envs.step(np.zeros((3, 3, 2)))
        assert envs._procs == [] and procs[0].exitcode == 0
    finally:
        envs.close()


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_uneven_blocks_give_the_same_transitions(workers):
    cfg = load_scenario("train", **SMALL)
    steps = 2 * MAX_STEPS + 4
    with VectorEnv(cfg, 3, seed=4) as local, VectorEnv(cfg, 3, seed=4, workers=workers) as far:
        for want, got in zip(rollout(local, steps), rollout(far, steps), strict=True):
            assert_same(want, got)


def test_auto_reset_masks_and_truncation():
    cfg = load_scenario("train", **SMALL)
    with VectorEnv(cfg, 2, seed=1) as envs:
        batches = rollout(envs, 2 * MAX_STEPS + 2)
    gone = np.zeros((2, 3), bool)  # left the world and not yet reset
    steps_in = np.zeros(2, int)
    seen = {"left_early": 0, "truncated": 0, "resets": 0}
    for prev, b in zip(batches[:-1], batches[1:], strict=True):
        for e in range(2):
            if prev.env_done[e]:  # auto-reset: this step is the new episode's first
                assert b.episode_start[e].all() and b.observed[e].all() and b.active[e].all()
                assert not b.terminated[e].any() and not b.truncated[e].any()
                assert (b.rewards[e] == 0).all() and (b.events[e] == NO_EVENT).all()
                gone[e], steps_in[e] = False, 0
                seen["resets"] += 1
                continue
            steps_in[e] += 1
            assert not b.episode_start[e].any()
            assert not (b.observed[e] & gone[e]).any() and not (b.active[e] & gone[e]).any()
            assert not (b.rewards[e][gone[e]]).any() and not b.terminated[e][gone[e]].any()
            term, trunc = b.terminated[e], b.truncated[e]
            assert not (term & trunc).any()
            timeout = EVENT_CODES[TIMEOUT]
            assert (b.events[e][term] >= 0).all() and (b.events[e][term] != timeout).all()
            assert (b.observed[e] == ~(gone[e] | term)).all()  # truncated robots are observed
            assert (b.active[e] == (b.observed[e] & ~trunc)).all()
            if trunc.any():
                assert steps_in[e] == MAX_STEPS and (b.events[e][trunc] == timeout).all()
                assert (trunc == ~(gone[e] | term)).all()  # every robot still running
                seen["truncated"] += 1
            else:
                assert steps_in[e] < MAX_STEPS
            if term.any() and not b.env_done[e]:
                seen["left_early"] += 1
            gone[e] |= term | trunc
            assert b.env_done[e] == gone[e].all()
            off = ~b.observed[e]  # observation rows of robots not in the world are zero
            for name in ("scans", "poses", "velocity", "goal", "neighbors", "neighbor_mask"):
                assert not getattr(b, name)[e][off].any(), name
    assert seen["left_early"] and seen["truncated"] and seen["resets"] >= 2, seen


def test_the_batch_is_what_each_env_observes():
    """Velocity, goal and the neighbours' relative poses agree with CoopNavEnv's own
    observation of the same (independently seeded) env; neighbour velocity and goal rows with a
    brute-force transform."""
    cfg = load_scenario("train", **SMALL)
    env = CoopNavEnv(cfg, seed=env_seed(3, 1))
    obs, _ = env.reset()
    with VectorEnv(cfg, 2, seed=3) as envs:
        batch = envs.reset()
        for t in range(6):
            w = env.world
            for i, agent in enumerate(env.possible_agents):
                if agent not in env.agents:  # left the world: a zero row in the batch
                    assert not batch.observed[1, i] and not batch.scans[1, i].any()
                    continue
                o = obs[agent]
                assert np.array_equal(batch.scans[1, i], o["scan"])
                assert np.array_equal(batch.poses[1, i], w.robot_pose[i])
                assert np.array_equal(batch.velocity[1, i], o["velocity"])
                assert np.array_equal(batch.goal[1, i], o["goal"])
                assert np.array_equal(batch.neighbor_mask[1, i], o["neighbor_mask"])
                nb = batch.neighbors[1, i]
                assert np.allclose(nb[:, :2], o["neighbors"][:, :2], atol=1e-6)
                real = o["neighbor_mask"] > 0
                dth = o["neighbors"][real, 2]
                cos_sin = np.stack([np.cos(dth), np.sin(dth)], -1)
                assert np.allclose(nb[real, 2:4], cos_sin, atol=1e-6)
                c, s = np.cos(w.robot_pose[i, 2]), np.sin(w.robot_pose[i, 2])
                to_ego = np.array([[c, s], [-s, c]])
                dist = np.hypot(*(w.robot_pose[:, :2] - w.robot_pose[i, :2]).T)
                heard = [j for j in range(3) if j != i and w.active[j]]
                heard = [j for j in heard if dist[j] <= cfg.comm_radius]
                heard = sorted(heard, key=lambda j: (dist[j], j))[: cfg.max_neighbors]
                assert len(heard) == real.sum()
                for slot, j in enumerate(heard):
                    assert np.allclose(nb[slot, 4:6], to_ego @ w.robot_vel[j], atol=1e-5)
                    goal = to_ego @ (w.robot_goal[j] - w.robot_pose[i, :2])
                    assert np.allclose(nb[slot, 6:8], goal, atol=1e-5)
            actions = towards_goal(batch)
            batch = envs.step(actions)
            names = env.possible_agents
            obs = env.step({a: actions[1, names.index(a)] for a in env.agents})[0]
            assert t < 5 or batch.neighbor_mask.any()


def test_bad_actions_and_calls_are_one_line_errors():
    cfg = load_scenario("train", **SMALL)
    with VectorEnv(cfg, 2, seed=0) as envs:
        with pytest.raises(RuntimeError, match="reset"):
            envs.step(np.zeros((2, 3, 2)))
        envs.reset()
        for bad, match in (
            (np.zeros((2, 3)), r"actions must have shape \(2, 3, 2\)"),
            (np.zeros((3, 3, 2)), "got \\(3, 3, 2\\)"),
            (np.full((2, 3, 2), "a"), "real numbers"),
        ):
            with pytest.raises(ValueError, match=match) as info:
                envs.step(bad)
            assert "\n" not in str(info.value)
        nan = np.zeros((2, 3, 2))
        nan[1, 2, 0] = np.nan
        with pytest.raises(ValueError, match=r"actions\[1, 2\]"):
            envs.step(nan)
    for kwargs, match in (
        ({"num_envs": 0}, "num_envs"),
        ({"seed": -1}, "seed"),
        ({"workers": 3}, "workers"),
    ):
        with pytest.raises(ValueError, match=match):
            VectorEnv(cfg, **{"num_envs": 2, "seed": 0, **kwargs})


def test_rl_imports_neither_lightning_nor_the_jobs():
    from pathlib import Path

    import coopuq.rl
    from tests import test_sim_layering as layering

    forbidden = ("lightning", "pytorch_lightning", "coopuq.lit", "coopuq.jobs", "coopuq.pipeline")
    modules = sorted(Path(coopuq.rl.__file__).parent.glob("*.py"))
    assert {"vector_env.py", "observations.py", "pettingzoo_obs.py"} <= {p.name for p in modules}
    offenders = {
        p.name: bad
        for p in modules
        if (bad := layering.forbidden_imports(p, "coopuq.rl", forbidden))
    }
    assert offenders == {}
