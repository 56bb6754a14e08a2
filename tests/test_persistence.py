"""The persistence baseline on hand-made batches."""

from __future__ import annotations

import math

import pytest
import torch
from torch import Tensor

from coopuq.fusion import entropy
from coopuq.models import PersistencePredictor

S, TAU, H, RES = 16, 3, 4, 0.1


def hand_batch(k: int = 2) -> dict[str, Tensor]:
    """Ego and neighbours whose earlier frames are full of clutter and last frames hold one
    hit each, so only the last frames can explain the forecast."""
    past = torch.ones(1, TAU, S, S)
    past[0, -1] = 0.0
    past[0, -1, 2, 3] = 1.0
    nbr = torch.ones(1, k, TAU, S, S)
    nbr[0, :, -1] = 0.0
    nbr[0, 0, -1, 5, 5] = 1.0
    if k > 1:
        nbr[0, 1, -1, 9, 9] = 1.0
    return {
        "past": past,
        "future": torch.zeros(1, H, S, S),
        "delay": torch.tensor([2]),
        "neighbor_past": nbr,
        # neighbour 0 one cell ahead (+x) of the ego; neighbour 1 at the ego, not heard from
        "neighbor_pose": torch.tensor([[[RES, 0.0, 0.0], [0.0, 0.0, 0.0]]])[:, :k],
        "neighbor_mask": torch.tensor([[1.0, 0.0]])[:, :k],
    }


def expected(cells: list[tuple[int, int]], horizon: int = H) -> Tensor:
    grid = torch.zeros(1, horizon, S, S)
    for r, c in cells:
        grid[0, :, r, c] = 1.0
    return grid


@pytest.mark.parametrize("fusion", ["none", "early"])
def test_single_forecast_holds_the_last_frame(fusion: str) -> None:
    model = PersistencePredictor(H, fusion).eval()
    batch = hand_batch()
    out = model(batch, samples=8)
    torch.testing.assert_close(out["pred"], expected([(2, 3)]), rtol=0, atol=0)
    torch.testing.assert_close(out["uncertainty"], entropy(out["pred"][None]))
    assert out["uncertainty"].max() < 1e-4  # a held binary grid is certain
    assert set(out) == {"pred", "uncertainty"} and model.messages(batch) == {}
    del batch["future"]  # without labels: the configured horizon
    assert model(batch)["pred"].shape == (1, H, S, S)
    assert PersistencePredictor(2, fusion)(batch)["pred"].shape == (1, 2, S, S)


@pytest.mark.parametrize("fusion", ["late", "early"])
def test_max_fusion_of_last_frames(fusion: str) -> None:
    model = PersistencePredictor(H, fusion, "max").eval()
    out = model(hand_batch())
    # Neighbour 0's hit at [5, 5] lies one cell further +x in the ego frame: [5, 6].
    # Neighbour 1 is masked out: its hit at [9, 9] stays out. The delay changes nothing.
    torch.testing.assert_close(out["pred"], expected([(2, 3), (5, 6)]), atol=1e-6, rtol=0)
    msg = model.messages(hand_batch())
    torch.testing.assert_close(msg["forecast"], expected([(2, 3)]), rtol=0, atol=0)


def test_max_fusion_warps_a_turned_neighbour() -> None:
    batch = hand_batch(k=1)
    batch["neighbor_past"][0, 0, -1] = 0.0
    batch["neighbor_past"][0, 0, -1, 8, 12] = 1.0  # 0.45 m ahead of the neighbour, 0.05 left
    batch["neighbor_pose"] = torch.tensor([[[0.0, 0.0, math.pi / 2]]])
    batch["neighbor_mask"] = torch.ones(1, 1)
    # Facing the ego's +y, its ahead is the ego's left: ego (x, y) = (−0.05, 0.45) → [12, 7].
    out = PersistencePredictor(H, "late", "max")(batch)
    torch.testing.assert_close(out["pred"], expected([(2, 3), (12, 7)]), atol=1e-5, rtol=0)


def test_modes_without_a_persistence_counterpart_are_refused() -> None:
    for fusion, aggregate in [("late", "uncertainty"), ("middle", "none"), ("none", "max")]:
        with pytest.raises(ValueError, match=f"got {fusion}/{aggregate}$"):
            PersistencePredictor(H, fusion, aggregate)
    with pytest.raises(ValueError, match="horizon"):
        PersistencePredictor(0)
    batch = hand_batch()
    del batch["neighbor_past"]
    with pytest.raises(ValueError, match="neighbor_past"):
        PersistencePredictor(H, "late", "max")(batch)
