"""Prediction windows against an independent computation (Γ + rasterize), delay, noise, late."""

import json
import pickle

import numpy as np
import pytest
import torch

from coopuq.data.build import DatasetConfig, build_dataset
from coopuq.data.collect import CollectConfig
from coopuq.data.shards import ShardReader
from coopuq.data.windows import WindowConfig, WindowDataset
from coopuq.geometry import transform_points
from coopuq.ogm import rasterize, scan_to_points
from coopuq.sim.scenarios import load_scenario


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    out = tmp_path_factory.mktemp("win") / "ds"
    env = load_scenario("train", num_pedestrians=[10, 12], max_steps=10**9)
    cfg = DatasetConfig(
        env=env,
        collect=CollectConfig(),
        episodes={"train": 2},
        steps=40,
        episodes_per_shard=2,
        seed=3,
    )
    build_dataset(cfg, out, workers=1, progress=False)
    return out


def expected_past(ep, angles, i, t, nbrs, delay, tau=5, res=0.1):
    """The early-fusion grids computed the slow, obvious way."""
    grids = []
    ref = ep.poses[t, i]
    for s in range(t - tau + 1, t + 1):
        pts, ok = scan_to_points(ep.scans[s, i], angles, 7.0)
        layers = [transform_points(pts[ok], ep.poses[s, i], ref)]
        for j in nbrs:
            u = s - delay
            if u < 0:
                continue
            p, ok = scan_to_points(ep.scans[u, j], angles, 7.0)
            p = transform_points(p[ok], ep.poses[u, j], ref)
            body = transform_points(ep.poses[u, i][None, :2] * 0, ep.poses[u, i], ref)[0]
            layers.append(p[np.hypot(*(p - body).T) >= ep.robot_radius + res])
        grids.append(rasterize(np.concatenate(layers), 64, res))
    return np.stack(grids)


def find(ds, s, e, i, t):
    rows = np.flatnonzero((ds.items == [s, e, i, t]).all(axis=1))
    assert len(rows) == 1
    return int(rows[0])


@pytest.mark.parametrize("delay", [0, 2])
def test_early_fusion_matches_gamma_and_rasterize(root, delay):
    ds = WindowDataset(root, "train", WindowConfig(fusion="early", delay=delay))
    reader = ShardReader(root / "train-00000.h5")
    ep, angles = reader.episode(1), reader.layout.angles
    checked = 0
    for t in (8, 20, 33):
        for i in range(3):
            k = find(ds, 0, 1, i, t)
            item = ds[k]
            nbrs = ds.neighbours(ep, i, t - delay)
            want = expected_past(ep, angles, i, t, nbrs, delay)
            got = item["past"].numpy()
            assert np.sum(got != want) <= 2  # cells whose point lies on a boundary may differ
            assert item["neighbor_mask"].sum() == len(nbrs)
            checked += len(nbrs) > 0
    assert checked > 0


def test_none_is_own_scans_and_early_adds_to_it(root):
    none = WindowDataset(root, "train", WindowConfig(fusion="none"))
    early = WindowDataset(root, "train", WindowConfig(fusion="early"))
    assert (
        len(none)
        == len(early)
        == json.loads((root / "index.json").read_text())["splits"]["train"]["samples"]
    )
    more = 0
    for k in range(0, len(none), 17):
        a, b = none[k]["past"], early[k]["past"]
        assert torch.all(b >= a)
        more += int((b > a).any())
        assert torch.equal(none[k]["future"], early[k]["future"])
    assert more > 0


def test_static_structure_stays_still_across_the_window(root):
    ds = WindowDataset(root, "train", WindowConfig(fusion="none"))
    inter = union = 0
    for k in range(0, min(len(ds), 400), 20):  # over many windows: some see only pedestrians
        fut = ds[k]["future"].numpy() > 0.5
        inter += np.logical_and.reduce(fut).sum()
        union += np.logical_or.reduce(fut).sum()
    assert inter > 0.6 * union  # obstacles and walls dominate and do not move


def test_localisation_noise_is_deterministic_and_only_on_shared_data(root):
    clean = WindowDataset(root, "train", WindowConfig(fusion="early"))
    noisy = WindowDataset(
        root, "train", WindowConfig(fusion="early", pose_noise=0.2, heading_noise=0.05), seed=1
    )
    own = WindowDataset(root, "train", WindowConfig(fusion="none", pose_noise=0.2), seed=1)
    k = next(k for k in range(len(clean)) if clean[k]["neighbor_mask"].sum() > 0)
    assert not torch.equal(clean[k]["past"], noisy[k]["past"])
    assert torch.equal(noisy[k]["past"], noisy[k]["past"])
    assert torch.equal(own[k]["past"], WindowDataset(root, "train")[k]["past"])
    assert not torch.allclose(clean[k]["neighbor_pose"], noisy[k]["neighbor_pose"])


def test_late_neighbour_window_is_its_own_window_at_the_send_time(root):
    late = WindowDataset(root, "train", WindowConfig(fusion="late", delay=2))
    none = WindowDataset(root, "train", WindowConfig(fusion="none"))
    reader = ShardReader(root / "train-00000.h5")
    ep = reader.episode(0)
    windows = {tuple(row) for row in late.items.tolist()}
    t, i = next(  # a window whose robot hears someone at the send time t - 2
        (t, i)
        for t in range(7, 40)
        for i in range(3)
        if (0, 0, i, t) in windows and (0, 0, i, t - 2) in windows and late.neighbours(ep, i, t - 2)
    )
    item = late[find(late, 0, 0, i, t)]
    nbrs = late.neighbours(ep, i, t - 2)
    assert nbrs and item["neighbor_past"].shape == (2, 5, 64, 64)
    np.testing.assert_allclose(item["poses"][-1], [0.0, 0.0, 0.0], atol=1e-6)  # (x, y, θ) at t
    for slot, j in enumerate(nbrs):
        own = none[find(none, 0, 0, j, t - 2)]["past"]
        assert torch.equal(item["neighbor_past"][slot], own)
        rel = item["neighbor_pose"][slot].numpy()
        want = transform_points(np.zeros((1, 2)), ep.poses[t - 2, j], ep.poses[t, i])[0]
        np.testing.assert_allclose(rel[:2], want, atol=1e-5)


def test_works_in_dataloader_workers_and_pickles(root):
    ds = WindowDataset(root, "train", WindowConfig(fusion="early"))
    ds[0]  # opens a shard in this process
    clone = pickle.loads(pickle.dumps(ds))
    assert torch.equal(clone[3]["past"], ds[3]["past"])
    loader = torch.utils.data.DataLoader(ds, batch_size=8, num_workers=2, shuffle=False)
    batch = next(iter(loader))
    assert batch["past"].shape == (8, 5, 64, 64) and batch["future"].shape == (8, 5, 64, 64)
    assert torch.equal(batch["past"][5], ds[5]["past"])


def test_bad_window_config():
    with pytest.raises(ValueError, match="fusion must be one of"):
        WindowConfig(fusion="sideways")
