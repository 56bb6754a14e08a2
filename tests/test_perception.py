"""coopuq.perception on hand-worked scenes: beams to cells, fused-scan labels, neighbours."""

from __future__ import annotations

import ast
import itertools
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import coopuq.perception
from coopuq.data.build import DatasetConfig, build_dataset
from coopuq.data.collect import CollectConfig
from coopuq.data.windows import WindowDataset
from coopuq.perception.config import WindowConfig
from coopuq.perception.grids import Lidar, Track
from coopuq.perception.labels import fused_scan_labels, own_scan_labels
from coopuq.perception.neighbours import nearest_neighbours, neighbours_of
from coopuq.perception.windows import window_inputs
from coopuq.sim.scenarios import load_scenario

# Four beams: backwards, right, forward, left (docs/conventions.md, "LiDAR").
ANGLES = np.array([-np.pi, -np.pi / 2, 0.0, np.pi / 2])
LIDAR = Lidar.from_angles(ANGLES, 7.0)
NONE = 7.0  # no return
BACK, RIGHT, FORWARD, LEFT = range(4)


def scan(**beams: float) -> np.ndarray:
    """(4,) float32 ranges: no return except the named beams."""
    out = np.full(4, NONE, np.float32)
    for name, r in beams.items():
        out[{"back": BACK, "right": RIGHT, "forward": FORWARD, "left": LEFT}[name]] = r
    return out


def cells(grid: np.ndarray) -> set[tuple[int, int]]:
    return {(int(r), int(c)) for r, c in np.argwhere(grid > 0)}


# -- one beam, one cell -------------------------------------------------------------------------
def test_a_single_beam_lands_in_its_cell_in_the_ego_frame_at_t() -> None:
    """Robot at t: (2, 3) facing +y; its forward beam hits 1.05 m ahead, world (2, 4.05), ego
    (1.05, 0): cell (floor(0) + 32, floor(10.5) + 32) = (32, 42). At t − 1 it stood at (2, 3)
    facing −x and saw the same point with its right beam: the same cell in the frame at t."""
    track = Track(
        scans=np.array([[scan(right=1.05)], [scan(forward=1.05)]]),
        poses=np.array([[[2.0, 3.0, np.pi]], [[2.0, 3.0, np.pi / 2]]]),
        active=np.ones((2, 1), bool),
        robot_radius=0.2,
    )
    cfg = WindowConfig(past=2, future=1)
    item = window_inputs(track, LIDAR, cfg, 0, 1, np.random.default_rng(0))
    assert cells(item["past"][1]) == {(32, 42)}
    assert cells(item["past"][0]) == {(32, 42)}
    np.testing.assert_allclose(item["poses"][0], [0.0, 0.0, np.pi / 2], atol=1e-6)
    assert item["neighbor_mask"].sum() == 0 and "neighbor_past" not in item


def test_returns_at_or_beyond_max_range_and_off_the_grid_leave_no_cell() -> None:
    track = Track(
        scans=np.array([[scan(forward=7.0, left=3.25, back=0.0)]]),
        poses=np.zeros((1, 1, 3)),
        active=np.ones((1, 1), bool),
        robot_radius=0.2,
    )
    grids = window_inputs(track, LIDAR, WindowConfig(past=1), 0, 0, np.random.default_rng(0))
    assert cells(grids["past"][0]) == set()  # 3.25 m is past the grid's 3.2 m half-width


# -- fused-scan labels ----------------------------------------------------------------------------
def team_track() -> Track:
    """Step 0 (the window's t) and step 1 (its one future frame); the ego at the origin facing
    +x, so ego and world coordinates coincide. Its forward beam hits robot 1, at (2.25, 0.05)
    facing −x, 2.05 m ahead: cell (32, floor(20.5) + 32) = (32, 52). Robot 1's forward beam
    stops 2.0 m ahead on the ego's body, at (0.25, 0.05), which would be cell (32, 34); its
    left beam (world −y) hits (2.25, −0.95): cell (22, 54). Robot 2, 5.2 m away (beyond
    comm_radius 3) facing −x, hits (1.05, 1.05): cell (42, 42). Robot 3, at (−1.95, 0.05)
    facing +x, would hit (−0.95, 0.05), cell (32, 22), but is inactive at step 1."""
    poses = np.array(
        [[0.0, 0.0, 0.0], [2.25, 0.05, np.pi], [5.05, 1.05, np.pi], [-1.95, 0.05, 0.0]]
    )
    future = np.stack(
        [scan(forward=2.05), scan(forward=2.0, left=1.0), scan(forward=4.0), scan(forward=1.0)]
    )
    return Track(
        scans=np.stack([np.full((4, 4), NONE, np.float32), future]),
        poses=np.stack([poses, poses]),
        active=np.array([[True] * 4, [True, True, True, False]]),
        robot_radius=0.2,
    )


def test_fused_scans_hold_every_active_robots_hits_but_not_the_egos_body() -> None:
    cfg = WindowConfig(past=1, future=1, comm_radius=3.0)
    fused = cells(fused_scan_labels(team_track(), LIDAR, cfg, 0, 0)[0])
    own = cells(own_scan_labels(team_track(), LIDAR, cfg, 0, 0)[0])
    assert own == {(32, 52)}
    assert fused == {(32, 52), (22, 54), (42, 42)}  # no comm limit; not (32, 34), (32, 22)


def test_early_inputs_drop_the_egos_body_and_respect_comm_radius() -> None:
    cfg = WindowConfig(fusion="early", past=1, future=1, comm_radius=3.0)
    # the window at step 1: the labels' future frame above is its one past frame
    item = window_inputs(team_track(), LIDAR, cfg, 0, 1, np.random.default_rng(0))
    assert cells(item["past"][0]) == {(32, 52), (22, 54)}  # robot 2 is out of range
    assert item["neighbor_mask"].tolist() == [1.0, 0.0]
    np.testing.assert_allclose(item["neighbor_pose"][0], [2.25, 0.05, -np.pi], atol=1e-6)


# -- the neighbour rule ----------------------------------------------------------------------------
def brute_force(positions, active, radius, k):
    out = []
    for i in range(len(positions)):
        d = [np.hypot(*(positions[j] - positions[i])) for j in range(len(positions))]
        ok = [j for j in range(len(positions)) if j != i and active[j] and d[j] <= radius]
        out.append(sorted(ok, key=lambda j: (d[j], j))[:k])
    return out


def test_the_rule_picks_the_k_nearest_active_within_radius_ties_by_index() -> None:
    # distances from robot 0: 1 (inactive), 2, 2, 3, 8
    positions = np.array([[0, 0], [1, 0], [0, 2], [-2, 0], [3, 0], [8, 0]], float)
    active = np.array([True, False, True, True, True, True])
    assert neighbours_of(positions, active, 0, 7.0, 2) == [2, 3]
    assert neighbours_of(positions, active, 0, 7.0, 4) == [2, 3, 4]
    assert neighbours_of(positions, active, 0, 2.0, 4) == [2, 3]  # <= radius counts
    assert neighbours_of(positions, active, 0, 7.0, 0) == []
    order, mask = nearest_neighbours(positions, active, np.inf, 7)
    assert order.shape == mask.shape == (6, 7) and mask.sum(axis=1).tolist() == [4, 5, 4, 4, 4, 4]
    # robot 1 (inactive) still hears: 0 at 1 m, 4 at 2, 2 at sqrt 5, 3 at 3, 5 at 7
    assert order[1][mask[1]].tolist() == [0, 4, 2, 3, 5]


def test_the_rule_agrees_with_a_brute_force_loop_batched() -> None:
    rng = np.random.default_rng(0)
    for n, k in itertools.product((1, 2, 3, 5), (0, 1, 2, 4)):
        positions = np.round(rng.uniform(0, 6, (4, n, 2)), 1)  # rounding makes ties
        active = rng.random((4, n)) < 0.8
        order, mask = nearest_neighbours(positions, active, 3.0, k)
        assert order.shape == (4, n, k)
        for e in range(4):
            want = brute_force(positions[e], active[e], 3.0, k)
            assert [order[e, i][mask[e, i]].tolist() for i in range(n)] == want


def test_the_simulator_observes_the_same_neighbours() -> None:
    from coopuq.sim.env import parallel_env

    env = parallel_env("train", seed=1, num_robots=4, max_neighbors=2, comm_radius=6.0)
    obs, _ = env.reset(seed=1)
    w = env.world
    order, mask = nearest_neighbours(w.robot_pose[:, :2], w.active, 6.0, 2)
    for i, agent in enumerate(env.possible_agents):
        assert obs[agent]["neighbor_mask"].tolist() == mask[i].astype(int).tolist()
        for slot in np.flatnonzero(mask[i]):
            d = w.robot_pose[order[i, slot], :2] - w.robot_pose[i, :2]
            assert np.hypot(*obs[agent]["neighbors"][slot, :2]) == pytest.approx(np.hypot(*d))


# -- configuration and label modes ----------------------------------------------------------------
def test_label_config_errors_are_one_line() -> None:
    with pytest.raises(ValueError, match="labels='world' was renamed: use 'oracle'"):
        WindowConfig(labels="world")
    with pytest.raises(ValueError, match="labels must be fused_scans, own_scans or oracle"):
        WindowConfig(labels="auto")
    with pytest.raises(ValueError, match="extra_labels must be fused_scans"):
        WindowConfig(extra_labels=("true",))
    with pytest.raises(ValueError, match="must not repeat"):
        WindowConfig(extra_labels=("oracle", "oracle"))
    with pytest.raises(ValueError, match="extra_labels must be a list"):
        WindowConfig(extra_labels="oracle")
    with pytest.raises(ValueError, match="comm_radius must be a number >= 0"):
        WindowConfig(comm_radius=float("nan"))
    assert WindowConfig(extra_labels=["oracle"]).extra_labels == ("oracle",)
    assert WindowConfig().labels == "fused_scans"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("perception") / "ds"
    env = load_scenario("train", num_pedestrians=[6, 8], max_steps=10**9)
    cfg = DatasetConfig(env=env, collect=CollectConfig(), episodes={"train": 1}, steps=20, seed=4)
    build_dataset(cfg, out, workers=1, progress=False)
    return out


def test_extra_labels_ride_along_and_equal_their_own_mode(tiny) -> None:
    both = WindowDataset(tiny, "train", WindowConfig(fusion="early", extra_labels=("oracle",)))
    oracle = WindowDataset(tiny, "train", WindowConfig(fusion="early", labels="oracle"))
    own = WindowDataset(tiny, "train", WindowConfig(labels="own_scans", extra_labels=["own_scans"]))
    for k in (0, len(both) // 2, len(both) - 1):
        item = both[k]
        assert list(item)[:3] == ["past", "future", "future_oracle"]
        assert np.array_equal(item["future_oracle"], oracle[k]["future"])
        assert np.array_equal(item["past"], oracle[k]["past"])
        assert np.array_equal(own[k]["future_own_scans"], own[k]["future"])
        # the team sees at least what the ego sees; the world holds more than either
        assert (item["future"] >= own[k]["future"]).all()
    assert own[0]["future"].sum() < both[0]["future"].sum() < oracle[0]["future"].sum()


def test_oracle_labels_are_refused_on_a_real_recording(tiny, tmp_path) -> None:
    real = shutil.copytree(tiny, tmp_path / "real")
    index = json.loads((real / "index.json").read_text())
    (real / "index.json").write_text(json.dumps({**index, "labels": "scans"}))
    for cfg in (WindowConfig(labels="oracle"), WindowConfig(extra_labels=("oracle",))):
        with pytest.raises(ValueError, match="real recording has no world state for labels=ora"):
            WindowDataset(real, "train", cfg)
    assert len(WindowDataset(real, "train", WindowConfig(labels="fused_scans"))) > 0


def test_perception_imports_no_torch_no_readers_no_simulator() -> None:
    banned = ("torch", "lightning", "coopuq.data.shards", "coopuq.data.windows", "coopuq.sim")
    for path in Path(coopuq.perception.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        assert not [m for m in names if m and m.startswith(banned)], path.name
