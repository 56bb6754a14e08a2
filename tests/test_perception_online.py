"""The online ring buffer gives the recorded windows, bit for bit, from the same steps."""

from __future__ import annotations

import numpy as np
import pytest

from coopuq.baselines.navmesh import NavMeshPolicy
from coopuq.data.build import DatasetConfig, build_dataset, episode_seed
from coopuq.data.collect import CollectConfig, collect_episode
from coopuq.data.shards import ShardReader
from coopuq.data.windows import WindowConfig, WindowDataset
from coopuq.perception.grids import Lidar, Track
from coopuq.perception.online import OnlineWindows
from coopuq.perception.windows import complete_windows, window_inputs
from coopuq.sim.env import parallel_env
from coopuq.sim.scenarios import load_scenario

STEPS = 30


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A two-episode dataset and the same episodes as the simulator produced them (before
    they were written), to feed the online buffer."""
    out = tmp_path_factory.mktemp("online") / "ds"
    env = load_scenario("train", num_pedestrians=[8, 10], max_steps=10**9)
    cfg = DatasetConfig(
        env=env, collect=CollectConfig(), episodes={"train": 2}, steps=STEPS, seed=11
    )
    build_dataset(cfg, out, workers=1, progress=False)
    live = [
        collect_episode(env, cfg.collect, episode_seed(cfg.seed, "train", e), STEPS)
        for e in range(2)
    ]
    return out, live


@pytest.mark.parametrize(
    "fusion, delay", [("none", 0), ("early", 0), ("early", 2), ("late", 0), ("late", 2)]
)
def test_online_windows_equal_the_datasets(recorded, fusion, delay):
    root, live = recorded
    cfg = WindowConfig(fusion=fusion, delay=delay)
    ds = WindowDataset(root, "train", cfg)
    reader = ShardReader(root / "train-00000.h5")
    assert len(reader.episode_keys()) == 2
    online = OnlineWindows(
        cfg, 2, 3, reader.layout.angles, reader.layout.max_range, live[0].robot_radius
    )
    item_of = {tuple(row): k for k, row in enumerate(ds.items.tolist())}
    compared = 0
    for t in range(STEPS):
        online.push(
            np.stack([ep.scans[t] for ep in live]),
            np.stack([ep.poses[t] for ep in live]),
            np.stack([ep.active[t] for ep in live]),
        )
        w = online.windows()
        assert w["ready"].all() == (t >= cfg.past - 1)  # collected robots never leave
        for e in range(2):
            for i in range(3):
                k = item_of.get((0, e, i, t))
                if k is None:  # the recorded window needs h more steps
                    continue
                item = ds[k]
                assert w["index"][e, i].tolist() == [e, 0, i, t]
                for key, value in item.items():
                    if key not in ("future", "index"):
                        assert np.array_equal(w[key][e, i], value.numpy()), (key, e, i, t)
                compared += 1
    assert compared == len(ds) > 0
    assert ("neighbor_past" in w) == (fusion == "late")
    if fusion != "none":
        assert w["neighbor_mask"].sum() > 0


def record_live(env, steps: int):
    """Drive two environments with the NavMesh policy for `steps` steps, resetting each when its
    episode ends, and yield after every step: the buffer's pushes and what was recorded."""
    policies = [NavMeshPolicy(noise=0.0) for _ in env]
    tracks = [[] for _ in env]
    for e, (one, policy) in enumerate(zip(env, policies, strict=True)):
        one.reset(seed=e)
        policy.reset(one)
    for _ in range(steps):
        yield tracks
        for e, (one, policy) in enumerate(zip(env, policies, strict=True)):
            if not one.agents:
                one.reset(seed=100 + e)
                policy.reset(one)
                tracks[e] = []
                continue
            one.step(policy(one))


def test_online_windows_over_live_steps_with_robots_leaving_and_resets():
    """Robots that leave the world, episodes that end, noise and a drawn delay: each window
    equals `window_inputs` on the whole recorded track with the generator the buffer documents."""
    env = [parallel_env("train", max_steps=18) for _ in range(2)]
    cfg = WindowConfig(fusion="early", neighbor_windows=True, delay=1, max_delay=2, pose_noise=0.2)
    env[0].reset(seed=0)
    online = OnlineWindows.for_env(env[0], cfg, num_envs=2, seed=5)
    lidar = Lidar.from_angles(env[0].world.beam_angles, env[0].config.max_range)
    episode = [0, 0]
    seen_partial = seen_reset = 0
    for tracks in record_live(env, 32):
        for e, one in enumerate(env):
            if not tracks[e] and online.steps[e]:
                online.reset(e)
                episode[e] += 1
                seen_reset += 1
            w = one.world
            tracks[e].append((w.scans.copy(), w.robot_pose.copy(), w.active.copy()))
        online.push(*(np.stack([tr[-1][k] for tr in tracks]) for k in range(3)))
        out = online.windows()
        for e in range(2):
            scans, poses, active = (np.stack([s[k] for s in tracks[e]]) for k in range(3))
            track = Track(scans, poses, active, env[e].config.robot.radius)
            t = len(tracks[e]) - 1
            ready = complete_windows(active, cfg.past)[-1] if t >= cfg.past - 1 else [False] * 3
            assert out["ready"][e].tolist() == list(ready)
            seen_partial += 0 < sum(ready) < 3
            for i in np.flatnonzero(ready):
                rng = np.random.default_rng([5, e, episode[e], i, t])
                want = window_inputs(track, lidar, cfg, int(i), t, rng)
                for key, value in want.items():
                    assert np.array_equal(out[key][e, i], value), (key, e, i, t)
            assert not out["past"][e][~np.asarray(ready, bool)].any()
    assert seen_reset >= 2 and seen_partial > 0


def test_online_buffer_refuses_bad_steps():
    online = OnlineWindows(
        WindowConfig(), 2, 3, np.linspace(-np.pi, np.pi, 8, endpoint=False), 7.0, 0.2
    )
    good = (np.zeros((2, 3, 8), np.float32), np.zeros((2, 3, 3)), np.ones((2, 3), bool))
    with pytest.raises(ValueError, match=r"scans must have shape \(2, 3, 8\)"):
        online.push(good[0][:, :, :4], *good[1:])
    with pytest.raises(ValueError, match="active must be bool"):
        online.push(*good[:2], good[2].astype(int))
    with pytest.raises(ValueError, match="poses of active robots must be finite"):
        online.push(good[0], np.full((2, 3, 3), np.nan), good[2])
    with pytest.raises(ValueError, match=r"env_index must be in \[0, 2\)"):
        online.reset(2)
    online.push(*good)
    assert online.windows()["ready"].sum() == 0  # τ = 5 steps are needed
    assert online.length == WindowConfig().history + 1 == 5
