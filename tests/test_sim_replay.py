"""Same seed, same episode: the simulator replays the bytes recorded before its speed-up.

`tests/data/sim_replay.npz` holds, for a few seeded runs (env steps with resets, several
scenarios and collision rules, and one dataset collection episode), a digest per step of each
part of the state (robots, crowd, LiDAR scans, observations, rewards and infos) plus the robot
poses and rewards themselves. It was written by this file's `record` run on the simulator
before it was made faster (commit 2b304fc), so any change to what an episode is shows up here as
the first step and part that differ. Equality is exact: the dynamics are chaotic (ORCA, contacts),
so a one-ulp change would grow into a different episode and no tolerance could tell the two
apart. The bytes are this platform's (x86-64, numpy's and libm's transcendental functions); to
re-record after a deliberate behaviour change, run `python tests/test_sim_replay.py --write`
from the checkout whose behaviour is the new reference.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coopuq.data.collect import CollectConfig, collect_episode  # noqa: E402
from coopuq.sim.env import CoopNavEnv  # noqa: E402
from coopuq.sim.scenarios import load_scenario  # noqa: E402

FIXTURE = Path(__file__).resolve().parent / "data" / "sim_replay.npz"
PARTS = ("robots", "crowd", "scans", "observations", "outcome")

# name: (scenario, overrides, seed, steps, action noise); env runs reset when every robot is
# done. Together they see every event: goals, collisions of each kind and timeouts.
RUNS = {
    "test": ("test", {}, 3, 400, 0.2),
    "test_body_arrival": (
        "test",
        {
            "pedestrian_collision": "body",
            "pedestrian_goal_rule": "arrival",
            "robot_routes": "random",
            "num_beams": 360,
        },
        5,
        300,
        0.35,
    ),
    "dense_crowd": ("dense_crowd", {}, 7, 300, 0.35),
    "unseen_layouts": ("unseen_layouts", {}, 11, 200, 0.35),
    "test_timeouts": ("test", {"max_steps": 60, "num_pedestrians": [10, 10]}, 17, 300, 0.2),
}
COLLECT = ("train", 13, 150)  # scenario, seed, frames of one dataset collection episode


def _digest(*arrays) -> np.ndarray:
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return np.frombuffer(h.digest(), dtype=np.uint8)


def _text(values) -> np.ndarray:
    return np.frombuffer(repr(values).encode(), dtype=np.uint8)


def _state_digests(env: CoopNavEnv, obs: dict, outcome: tuple) -> np.ndarray:
    w, c = env.world, env.world.crowd
    observed = [obs[a][key] for a in sorted(obs) for key in sorted(obs[a])]
    return np.stack(
        [
            _digest(
                w.robot_pose,
                w.robot_vel,
                w.active,
                w.pedestrian_clearance(),
                _text(w.events),
                _text(w.time),
            ),
            _digest(c.position, c.velocity, c.heading, c.phase, c.goal, c.target, w.legs),
            _digest(w.scans),
            _digest(_text(sorted(obs)), *observed),
            _digest(_text(outcome)),
        ]
    )


def _actions(obs: dict, rng: np.random.Generator, max_speed: float, noise: float) -> dict:
    """Straight at the goal with noise (m/s): episodes reach goals, collide and time out."""
    out = {}
    for a in sorted(obs):
        goal = obs[a]["goal"].astype(np.float64)
        heading = goal / max(float(np.hypot(*goal)), 1e-9) * max_speed
        out[a] = (heading + rng.normal(0.0, noise, 2)).astype(np.float32)
    return out


def play(
    scenario: str, overrides: dict, seed: int, steps: int, noise: float
) -> dict[str, np.ndarray]:
    env = CoopNavEnv(load_scenario(scenario, **overrides))
    rng = np.random.default_rng([seed, 99])
    obs, infos = env.reset(seed=seed)
    digests, poses, rewards = [], [], []
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
            rew = {}
            digests.append(_state_digests(env, obs, ("reset", sorted(infos.items()))))
        else:
            obs, rew, terms, truncs, infos = env.step(
                _actions(obs, rng, env.config.robot.max_speed, noise)
            )
            outcome = tuple(sorted(d.items()) for d in (rew, terms, truncs, infos))
            digests.append(_state_digests(env, obs, outcome))
        poses.append(env.world.robot_pose.copy())
        rewards.append([rew.get(a, np.nan) for a in env.possible_agents])
    return {
        "digests": np.stack(digests),
        "poses": np.stack(poses),
        "rewards": np.array(rewards, dtype=np.float64),
    }


def collect(scenario: str, seed: int, frames: int) -> dict[str, np.ndarray]:
    ep = collect_episode(load_scenario(scenario), CollectConfig(), seed, frames)
    per_frame = [
        np.stack(
            [
                _digest(ep.poses[t], ep.velocities[t]),
                _digest(ep.world.human_position[t], ep.world.human_legs[t]),
                _digest(ep.scans[t]),
            ]
        )
        for t in range(frames)
    ]
    return {
        "digests": np.stack(per_frame),
        "poses": ep.poses,
        "events": _text(ep.events),
    }


def record() -> dict[str, np.ndarray]:
    out = {}
    for name, run in RUNS.items():
        for key, value in play(*run).items():
            out[f"{name}/{key}"] = value
    for key, value in collect(*COLLECT).items():
        out[f"collect/{key}"] = value
    return out


def _first_difference(name: str, got: np.ndarray, want: np.ndarray, parts) -> str:
    if got.shape != want.shape:
        return f"{name}: {got.shape} steps recorded, {want.shape} expected"
    bad = np.argwhere((got != want).any(axis=-1))
    step, part = bad[0]
    return f"{name}: step {step} differs first, in {parts[part]} ({len(bad)} part-steps differ)"


@pytest.fixture(scope="module")
def reference():
    with np.load(FIXTURE) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("name", list(RUNS))
def test_env_replays_recorded_episode(reference, name):
    got = play(*RUNS[name])
    want = reference[f"{name}/digests"]
    assert np.array_equal(got["digests"], want), _first_difference(
        name, got["digests"], want, PARTS
    )
    np.testing.assert_array_equal(got["poses"], reference[f"{name}/poses"])
    np.testing.assert_array_equal(got["rewards"], reference[f"{name}/rewards"])


def test_dataset_collection_replays_recorded_episode(reference):
    got = collect(*COLLECT)
    want = reference["collect/digests"]
    assert np.array_equal(got["digests"], want), _first_difference(
        "collect", got["digests"], want, ("robots", "crowd", "scans")
    )
    np.testing.assert_array_equal(got["poses"], reference["collect/poses"])
    np.testing.assert_array_equal(got["events"], reference["collect/events"])


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: python tests/test_sim_replay.py --write")
    FIXTURE.parent.mkdir(exist_ok=True)
    data = record()
    tmp = FIXTURE.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **data)
    tmp.replace(FIXTURE)
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)")
