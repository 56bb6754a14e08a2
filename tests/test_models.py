"""Tests for coopuq.models: the SOGMP++ backbone, torch warping and cooperative fusion."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import Tensor, nn

from coopuq.fusion import entropy, uncertainty_fusion
from coopuq.models import (
    AGGREGATES,
    FUSIONS,
    SUPPORTED,
    CooperativePredictor,
    PredictorConfig,
    SOGMPPredictor,
    warp_to_ego,
)
from coopuq.models.cooperative import align_in_time, delay_indices
from coopuq.ogm import warp_grid

RES = 0.1
SMOKE = PredictorConfig.smoke(size=32)  # small grids keep the suite fast
MODES = [(f, a) for f in FUSIONS for a in AGGREGATES]
VALID_MODES = [(f, a) for f, a in MODES if a in SUPPORTED[f]]


def make_batch(cfg: PredictorConfig, b: int = 2, k: int = 2, seed: int = 0) -> dict[str, Tensor]:
    g = torch.Generator().manual_seed(seed)
    s, tau, h = cfg.size, cfg.past, cfg.future
    pose = torch.rand(b, k, 3, generator=g) * torch.tensor([1.0, 1.0, 2 * math.pi]) - 0.5
    return {
        "past": (torch.rand(b, tau, s, s, generator=g) < 0.1).float(),
        "future": (torch.rand(b, h, s, s, generator=g) < 0.1).float(),
        "poses": torch.zeros(b, tau, 3),
        "delay": torch.arange(b) % 3,
        "neighbor_past": (torch.rand(b, k, tau, s, s, generator=g) < 0.1).float(),
        "neighbor_pose": pose,
        "neighbor_mask": (torch.arange(b * k).reshape(b, k) % 3 != 2).float(),
    }


def n_params(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# -- backbone --------------------------------------------------------------------------------
def test_parameter_counts() -> None:
    paper = n_params(SOGMPPredictor(PredictorConfig.paper()))
    assert abs(paper - 0.73e6) <= 0.073e6, paper
    assert 40_000 <= n_params(SOGMPPredictor(PredictorConfig.demo())) <= 80_000
    assert n_params(SOGMPPredictor(PredictorConfig.smoke())) < 20_000


def test_rollout_does_not_re_encode() -> None:
    model = SOGMPPredictor(SMOKE).eval()
    calls = []
    model.convlstm.register_forward_hook(lambda *_: calls.append(1))
    batch = make_batch(SMOKE)
    with torch.no_grad():
        out = model(batch["past"], samples=3)
    assert len(calls) == SMOKE.past + SMOKE.future - 1
    assert out["pred"].shape == (2, SMOKE.future, 32, 32)
    assert out["samples"].shape == (3, 2, SMOKE.future, 32, 32)
    # The cooperative modes batch ego and neighbours through one rollout.
    for fusion, aggregate in [("late", "uncertainty"), ("middle", "none")]:
        coop = CooperativePredictor(SMOKE, fusion, aggregate).eval()
        calls.clear()
        coop.backbone.convlstm.register_forward_hook(lambda *_: calls.append(1))
        with torch.no_grad():
            coop(batch, samples=2)
        assert len(calls) == SMOKE.past + SMOKE.future - 1, fusion


def test_samples_differ_and_average_to_pred() -> None:
    torch.manual_seed(0)
    model = SOGMPPredictor(SMOKE).eval()
    with torch.no_grad():
        out = model(make_batch(SMOKE)["past"], samples=4)
    s = out["samples"]
    assert s.shape[0] == 4
    for i in range(4):
        for j in range(i):
            assert not torch.allclose(s[i], s[j])
    torch.testing.assert_close(out["pred"], s.mean(0))
    assert ((s >= 0) & (s <= 1)).all()


def test_eval_is_deterministic_given_the_seed() -> None:
    model = SOGMPPredictor(SMOKE).eval()
    past = make_batch(SMOKE)["past"]
    runs = []
    for _ in range(2):
        torch.manual_seed(7)
        with torch.no_grad():
            runs.append(model(past, samples=2)["samples"])
    torch.testing.assert_close(runs[0], runs[1], rtol=0, atol=0)


def test_loss_is_finite_and_decomposes() -> None:
    model = SOGMPPredictor(SMOKE)
    batch = make_batch(SMOKE)
    out = model(batch["past"], batch["future"], samples=2)
    for key in ("loss", "bce", "kl"):
        assert out[key].ndim == 0 and torch.isfinite(out[key])
    torch.testing.assert_close(out["loss"], out["bce"] + SMOKE.kl_weight * out["kl"])
    assert out["kl"] >= 0


def test_teacher_forcing_feeds_the_labels() -> None:
    model = SOGMPPredictor(SMOKE).eval()
    batch = make_batch(SMOKE)
    other = batch["future"].clone()
    other[:, 1] = 1.0 - other[:, 1]  # only the label of step 1 changes
    preds = []
    for future in (batch["future"], other):
        torch.manual_seed(3)
        with torch.no_grad():
            preds.append(model(batch["past"], future, teacher_forcing=True)["pred"])
    torch.testing.assert_close(preds[0][:, :2], preds[1][:, :2])  # steps 0, 1 precede it
    assert not torch.allclose(preds[0][:, 2], preds[1][:, 2])
    with pytest.raises(ValueError, match="teacher forcing"):
        model(batch["past"], teacher_forcing=True)


def test_gradient_steps_overfit_one_batch() -> None:
    torch.manual_seed(0)
    model = SOGMPPredictor(SMOKE)
    batch = make_batch(SMOKE, b=4)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(30):
        out = model(batch["past"], batch["future"])
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append(out["loss"].item())
    assert losses[-1] < 0.6 * losses[0], losses


# -- warping ---------------------------------------------------------------------------------
def torch_warp(grid: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """warp_to_ego of one (C, S, S) grid, as numpy."""
    g = torch.from_numpy(grid)[None, None]
    p = torch.as_tensor(pose, dtype=torch.float64)[None, None]
    warped, covered = warp_to_ego(g, p, RES)
    return warped[0, 0].numpy(), covered[0, 0].numpy()


def test_warp_identity() -> None:
    grid = np.random.default_rng(0).random((3, 64, 64)).astype(np.float32)
    warped, covered = torch_warp(grid, np.zeros(3))
    np.testing.assert_allclose(warped, grid, atol=1e-5)
    assert covered.all()


def test_warp_one_cell_shift() -> None:
    grid = np.random.default_rng(1).random((2, 64, 64)).astype(np.float32)
    # The neighbour frame sits one cell ahead (+x) of the ego: its columns move one to +x.
    warped, covered = torch_warp(grid, np.array([RES, 0.0, 0.0]))
    np.testing.assert_allclose(warped[:, :, 1:], grid[:, :, :-1], atol=1e-5)
    np.testing.assert_array_equal(warped[:, :, 0], 0.0)
    assert covered[:, 1:].all() and not covered[:, 0].any()
    # One cell to +y: rows move.
    warped, covered = torch_warp(grid, np.array([0.0, RES, 0.0]))
    np.testing.assert_allclose(warped[:, 1:], grid[:, :-1], atol=1e-5)
    assert covered[1:].all() and not covered[0].any()


def test_warp_quarter_turn() -> None:
    grid = np.zeros((1, 64, 64), np.float32)
    grid[0, 32, 40] = 1.0  # 0.85 m ahead of the neighbour
    grid[0, 40, 32] = 0.5  # 0.85 m on its left
    # The neighbour faces the ego's +y: its ahead is the ego's left, its left the ego's back.
    warped, covered = torch_warp(grid, np.array([0.0, 0.0, math.pi / 2]))
    expected = np.zeros_like(grid)
    expected[0, 40, 31] = 1.0  # ego (x, y) = (−0.05, 0.85)
    expected[0, 32, 23] = 0.5  # ego (−0.85, 0.05)
    np.testing.assert_allclose(warped, expected, atol=1e-5)
    assert covered.all()
    np.testing.assert_allclose(warped, np.rot90(grid, -1, axes=(1, 2)), atol=1e-5)


@pytest.mark.parametrize("size", [64, 32])
def test_warp_matches_numpy_reference(size: int) -> None:
    rng = np.random.default_rng(size)
    b, k = 3, 4
    grids = rng.random((b, k, 5, size, size)).astype(np.float32)
    grids[rng.random(grids.shape) < 0.5] = 0.0
    extent = size * RES / 2
    xy = rng.uniform(-extent, extent, (b, k, 2))
    poses = np.concatenate([xy, rng.uniform(-math.pi, math.pi, (b, k, 1))], axis=-1)
    warped, covered = warp_to_ego(torch.from_numpy(grids), torch.from_numpy(poses).float(), RES)
    for i in range(b):
        ref, ref_cov = warp_grid(grids[i], poses[i].astype(np.float32), np.zeros(3), RES, 1)
        np.testing.assert_allclose(warped[i].numpy(), ref, atol=1e-4)
        np.testing.assert_array_equal(covered[i].numpy(), ref_cov)
    assert 0 < covered.float().mean() < 1


def test_warp_is_differentiable() -> None:
    grids = torch.rand(1, 1, 2, 32, 32, requires_grad=True)
    warped, _ = warp_to_ego(grids, torch.tensor([[[0.3, -0.2, 0.5]]]), RES)
    warped.sum().backward()
    assert grids.grad is not None and grids.grad.abs().sum() > 0


# -- cooperative -----------------------------------------------------------------------------
@pytest.mark.parametrize(("fusion", "aggregate"), MODES)
def test_cooperative_shapes(fusion: str, aggregate: str) -> None:
    if aggregate not in SUPPORTED[fusion]:
        with pytest.raises(ValueError, match="aggregate"):
            CooperativePredictor(SMOKE, fusion, aggregate)
        return
    model = CooperativePredictor(SMOKE, fusion, aggregate)
    batch = make_batch(SMOKE, b=3, k=2)
    shape = (3, SMOKE.future, 32, 32)
    for train in (True, False):
        model.train(train)
        out = model(batch, samples=2)
        assert out["pred"].shape == shape and out["uncertainty"].shape == shape
        assert torch.isfinite(out["loss"])
        assert ((out["pred"] >= 0) & (out["pred"] <= 1)).all()
        assert ((out["uncertainty"] >= 0) & (out["uncertainty"] <= 1 + 1e-5)).all()
    no_labels = {key: v for key, v in batch.items() if key != "future"}
    with torch.no_grad():
        assert "loss" not in model.eval()(no_labels)
        msg = model.messages(no_labels, samples=2)
    expected = {
        "none": set(),
        "max": {"forecast"},
        "uncertainty": {"forecast", "uncertainty"},
    }[aggregate]
    if fusion == "middle":
        expected = {"hidden", "cell"}
        assert msg["hidden"].shape == (3, SMOKE.hidden, 32, 32)
    assert set(msg) == expected
    if "forecast" in msg:
        assert msg["forecast"].shape == shape


class StubBackbone(nn.Module):
    """Forecasts = the input window itself (τ = h), one sample: known maps for fusion tests."""

    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        self.cfg = cfg

    def forward(self, past: Tensor, future: Tensor | None = None, samples: int = 1) -> dict:
        probs = past.unsqueeze(0).expand(samples, *past.shape)
        zeros = probs.new_zeros(probs.shape[:3])
        return {
            "pred": past,
            "samples": probs,
            "logits": torch.logit(probs, 1e-6),
            "step_kl": zeros,
        }


def stub_model(aggregate: str, fusion: str = "late") -> CooperativePredictor:
    model = CooperativePredictor(SMOKE, fusion, aggregate).eval()
    model.backbone = StubBackbone(SMOKE)
    return model


def hand_batch(mask: float, delay: int = 0) -> dict[str, Tensor]:
    g = torch.Generator().manual_seed(5)
    s, h = SMOKE.size, SMOKE.future
    return {
        "past": torch.rand(1, h, s, s, generator=g),
        "delay": torch.tensor([delay]),
        "neighbor_past": torch.rand(1, 1, h, s, s, generator=g),
        "neighbor_pose": torch.zeros(1, 1, 3),
        "neighbor_mask": torch.tensor([[mask]]),
    }


def test_late_max_fusion_by_hand() -> None:
    model = stub_model("max")
    batch = hand_batch(mask=1.0)
    out = model(batch)
    ego, nbr = batch["past"], batch["neighbor_past"][:, 0]
    torch.testing.assert_close(out["pred"], torch.maximum(ego, nbr), atol=1e-5, rtol=0)
    # Max-fusion messages carry no uncertainty: the fused map's own entropy (eq. 8).
    torch.testing.assert_close(out["uncertainty"], entropy(out["pred"][None]))
    out = model(hand_batch(mask=0.0))
    torch.testing.assert_close(out["pred"], ego, rtol=0, atol=0)


def test_late_uncertainty_fusion_by_hand() -> None:
    model = stub_model("uncertainty")
    batch = hand_batch(mask=1.0)
    ego, nbr = batch["past"], batch["neighbor_past"][:, 0]
    probs = torch.stack([ego, nbr])
    want_p, want_u = uncertainty_fusion(probs, entropy(probs.unsqueeze(0)))
    out = model(batch)
    torch.testing.assert_close(out["pred"], want_p, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(out["uncertainty"], want_u, atol=1e-4, rtol=1e-4)
    out = model(hand_batch(mask=0.0))
    torch.testing.assert_close(out["pred"], ego)


def test_delay_alignment() -> None:
    assert delay_indices(torch.tensor([0, 2, 7]), 5).tolist() == [
        [0, 1, 2, 3, 4],
        [2, 3, 4, 4, 4],
        [4, 4, 4, 4, 4],
    ]
    model = stub_model("max")
    batch = hand_batch(mask=1.0, delay=2)
    batch["past"] = torch.zeros_like(batch["past"])
    steps = torch.arange(1, SMOKE.future + 1, dtype=torch.float32) / 10  # step j holds (j+1)/10
    batch["neighbor_past"] = steps.reshape(1, 1, -1, 1, 1).expand_as(batch["neighbor_past"])
    out = model(batch)
    used = out["pred"][0, :, 10, 10] * 10 - 1
    torch.testing.assert_close(used, torch.tensor([2.0, 3.0, 4.0, 4.0, 4.0]))
    maps = torch.arange(5.0).reshape(1, 1, 5, 1, 1).expand(2, 1, 5, 2, 2)
    aligned = align_in_time(maps, torch.tensor([0, 1]))
    assert aligned[1, 0, :, 0, 0].tolist() == [1.0, 2.0, 3.0, 4.0, 4.0]


def test_late_training_loss_uses_the_ego_window_only() -> None:
    model = CooperativePredictor(SMOKE, "late", "uncertainty").train()
    batch = make_batch(SMOKE)
    losses = []
    for mask in (1.0, 0.0):
        batch["neighbor_mask"] = torch.full_like(batch["neighbor_mask"], mask)
        torch.manual_seed(1)
        losses.append(model(batch)["loss"])
    torch.testing.assert_close(losses[0], losses[1])
    ego = SOGMPPredictor(SMOKE)
    ego.load_state_dict(model.backbone.state_dict())
    torch.manual_seed(1)
    torch.testing.assert_close(ego.train()(batch["past"], batch["future"])["loss"], losses[0])


def test_middle_fusion_trains_end_to_end() -> None:
    torch.manual_seed(0)
    model = CooperativePredictor(SMOKE, "middle", "none")
    batch = make_batch(SMOKE)
    batch["neighbor_pose"] = torch.zeros_like(batch["neighbor_pose"])  # fully covered
    model(batch)["loss"].backward()
    assert model.gate.conv.weight.grad.abs().sum() > 0
    assert model.backbone.convlstm.conv.weight.grad.abs().sum() > 0
    # Without neighbours the gate drops out: the backbone alone.
    model.eval()
    batch["neighbor_mask"] = torch.zeros_like(batch["neighbor_mask"])
    torch.manual_seed(2)
    with torch.no_grad():
        coop = model(batch)["pred"]
    torch.manual_seed(2)
    with torch.no_grad():
        alone = model.backbone(batch["past"])["pred"]
    torch.testing.assert_close(coop, alone)


def test_missing_neighbour_windows_is_an_error() -> None:
    batch = make_batch(SMOKE)
    del batch["neighbor_past"]
    with pytest.raises(ValueError, match="neighbor_past"):
        CooperativePredictor(SMOKE, "late", "max")(batch)
