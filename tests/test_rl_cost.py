"""The cost of eq. 12 (coopuq.rl.cost) on hand-made 64 × 64 grids, with hand-computed values.

Cell (r, c) has its centre at ((c − 31.5)·0.1, (r − 31.5)·0.1) m from the robot
(docs/conventions.md); the default constants: λ = 2, φ = 0.5, R = 0.4 m, Δt = 0.1 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from coopuq.rl.cost import CostConfig, _term, distance_weights, prediction_cost

PAPER = CostConfig(weighting="paper")
AUTHORS = CostConfig(weighting="authors")


def grids(batch: int = 1, horizon: int = 5) -> np.ndarray:
    return np.zeros((batch, horizon, 64, 64), dtype=np.float32)


def distance(row: int, col: int) -> float:
    return math.hypot((col - 31.5) * 0.1, (row - 31.5) * 0.1)


def test_no_cell_above_threshold_costs_nothing():
    pred, unc = grids(), grids()
    pred[0, :, 30:34, 30:34] = 0.5  # at the threshold, not above it
    unc[0, 2, 31, 31] = 0.5
    pred[0, :, 0, :] = 1.0  # occupied but far outside the disk
    for cfg in (PAPER, AUTHORS):
        assert prediction_cost(pred, unc, cfg).tolist() == [0.0]


def test_one_occupied_cell_at_a_known_distance():
    pred = grids()
    pred[0, 3, 32, 34] = 0.9  # centre (0.25, 0.05): d = √0.065 = 0.254951 m
    d = math.sqrt(0.25**2 + 0.05**2)
    assert d == pytest.approx(distance(32, 34))
    # paper: Δt·λ·d = 0.1·2·0.254951; authors: Δt·λ·(R − d) = 0.1·2·0.145049
    assert prediction_cost(pred, grids(), PAPER)[0] == pytest.approx(0.0509902, abs=1e-7)
    assert prediction_cost(pred, grids(), AUTHORS)[0] == pytest.approx(0.0290098, abs=1e-7)
    assert prediction_cost(pred, None, PAPER)[0] == pytest.approx(0.0509902, abs=1e-7)


def test_one_uncertain_cell_and_both_terms_add():
    pred, unc = grids(), grids()
    unc[0, 0, 30, 31] = 0.7  # centre (−0.05, −0.15): d = √0.025 = 0.158114 m
    # paper 0.1·2·0.158114 = 0.0316228; authors 0.1·2·(0.4 − 0.158114) = 0.0483772
    assert prediction_cost(pred, unc, PAPER)[0] == pytest.approx(0.0316228, abs=1e-7)
    assert prediction_cost(pred, unc, AUTHORS)[0] == pytest.approx(0.0483772, abs=1e-7)
    pred[0, 1, 32, 34] = 0.9  # the occupied cell of the test above
    assert prediction_cost(pred, unc, PAPER)[0] == pytest.approx(0.0509902 + 0.0316228, abs=1e-7)
    assert prediction_cost(pred, unc, AUTHORS)[0] == pytest.approx(0.0290098 + 0.0483772, abs=1e-7)


def test_several_cells_take_the_max_over_cells_and_horizon():
    pred = grids()
    pred[0, 0, 32, 34] = 0.9  # d = 0.254951
    pred[0, 2, 28, 31] = 0.9  # centre (−0.05, −0.35): d = √0.125 = 0.353553
    pred[0, 4, 32, 32] = 0.9  # centre (0.05, 0.05): d = √0.005 = 0.0707107
    pred[0, 4, 32, 36] = 1.0  # centre (0.45, 0.05): d = 0.452769 > R, ignored
    # paper: the farthest, 0.1·2·0.353553 = 0.0707107
    # authors: the nearest, 0.1·2·(0.4 − 0.0707107) = 0.0658579
    assert prediction_cost(pred, None, PAPER)[0] == pytest.approx(0.0707107, abs=1e-7)
    assert prediction_cost(pred, None, AUTHORS)[0] == pytest.approx(0.0658579, abs=1e-7)


def test_cells_outside_the_radius_are_ignored():
    pred, unc = grids(), grids()
    for row, col in [(35, 35), (28, 28), (32, 36), (27, 32), (0, 0), (63, 63)]:
        assert distance(row, col) > 0.4
        pred[0, :, row, col] = 1.0
        unc[0, :, row, col] = 1.0
    for cfg in (PAPER, AUTHORS):
        assert prediction_cost(pred, unc, cfg).tolist() == [0.0]


def test_each_term_has_its_own_radius():
    cfg = CostConfig(weighting="paper", safety_radius=0.4, risk_radius=0.2)
    pred, unc = grids(), grids()
    pred[0, 0, 32, 34] = 0.9  # d = 0.254951: inside the safety disk
    unc[0, 0, 32, 34] = 0.9  # but outside the 0.2 m risk disk
    assert prediction_cost(pred, unc, cfg)[0] == pytest.approx(0.0509902, abs=1e-7)


def test_every_cell_occupied_reaches_the_bound():
    # Cells in the 0.4 m disk: the farthest centre is (0.35, 0.15), d = √0.145 = 0.380789;
    # the nearest (0.05, 0.05), d = 0.0707107. Each term stays under Δt·λ·R = 0.08.
    full = np.ones((1, 5, 64, 64), dtype=np.float32)
    paper, authors = 0.1 * 2 * math.sqrt(0.145), 0.1 * 2 * (0.4 - math.sqrt(0.005))
    assert prediction_cost(full, full, PAPER)[0] == pytest.approx(2 * paper, abs=1e-6)
    assert prediction_cost(full, full, AUTHORS)[0] == pytest.approx(2 * authors, abs=1e-6)
    assert max(paper, authors) < 2 * 0.1 * 0.4


def test_batch_rows_are_independent_and_types_are_kept():
    pred = grids(batch=3)
    pred[1, 0, 32, 34] = 0.9
    pred[2, 4, 28, 31] = 0.9
    cost = prediction_cost(pred, None, PAPER)
    assert cost.shape == (3,) and isinstance(cost, np.ndarray)
    np.testing.assert_allclose(cost, [0.0, 0.0509902, 0.0707107], atol=1e-7)
    as_tensor = prediction_cost(torch.from_numpy(pred), None, PAPER)
    assert isinstance(as_tensor, torch.Tensor) and as_tensor.dtype == torch.float32
    np.testing.assert_array_equal(as_tensor.numpy(), cost)
    assert prediction_cost(grids(batch=0), grids(batch=0), PAPER).shape == (0,)


def test_the_torch_path_for_other_devices_agrees_with_numpy():
    # CUDA tensors take the torch branch of _term; run that branch on CPU tensors here.
    rng = np.random.default_rng(0)
    maps = rng.random((4, 5, 64, 64), dtype=np.float32)
    for weighting in ("paper", "authors"):
        by_torch = _term(torch.from_numpy(maps), 2.0, 0.9, 0.4, weighting, 0.1)
        by_numpy = _term(maps, 2.0, 0.9, 0.4, weighting, 0.1)
        np.testing.assert_allclose(by_torch.numpy(), by_numpy, rtol=0, atol=1e-7)


def test_distance_weights_are_cached_and_cover_the_disk():
    window, weights = distance_weights(64, 0.1, 0.4, "paper")
    assert distance_weights(64, 0.1, 0.4, "paper")[1] is weights
    assert window == slice(28, 36) and weights.shape == (8, 8)
    inside = [(r, c) for r in range(64) for c in range(64) if distance(r, c) <= 0.4]
    assert int((weights > 0).sum()) == len(inside) == 52
    assert not weights.flags.writeable


@pytest.mark.parametrize(
    "field, value",
    [
        ("weighting", "linear"),
        ("lambda_occ", -1.0),
        ("lambda_unc", "2"),
        ("phi_occ", 1.0),
        ("phi_unc", -0.1),
        ("safety_radius", 0.0),
        ("risk_radius", float("inf")),
        ("dt", 0),
    ],
)
def test_bad_cost_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=rf"^{field} must") as err:
        CostConfig(**{field: value})
    assert "\n" not in str(err.value)


def test_bad_maps_are_refused_in_one_line():
    with pytest.raises(ValueError, match=r"pred must have shape \(B, h, S, S\)"):
        prediction_cost(np.zeros((5, 64, 64), np.float32), None, PAPER)
    with pytest.raises(ValueError, match="unc must be a ndarray of pred's shape"):
        prediction_cost(grids(), grids(horizon=4), PAPER)
    with pytest.raises(ValueError, match="pred must be a float"):
        prediction_cost(np.zeros((1, 5, 64, 64), bool), None, PAPER)
