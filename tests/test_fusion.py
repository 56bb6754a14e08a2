"""Entropy (eq. 9), max fusion (eq. 5) and uncertainty-weighted fusion (eq. 10–11), by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from coopuq.fusion import binary_entropy, entropy, max_fusion, uncertainty_fusion


def test_binary_entropy_values():
    h = binary_entropy(torch.tensor([0.5, 0.0, 1.0, 0.1]))
    assert h[0].item() == pytest.approx(math.log(2), abs=1e-7)
    assert h[1].item() < 2e-5 and h[2].item() < 2e-5
    assert h[3].item() == pytest.approx(-(0.1 * math.log(0.1) + 0.9 * math.log(0.9)), abs=1e-6)


def test_entropy_normalised_hand_cases():
    # One sample: p = 0.5 -> ln 2 / ln 2 = 1; p = 0 or 1 -> ~0.
    one = entropy(torch.tensor([[0.5, 0.0, 1.0]]))
    torch.testing.assert_close(one, torch.tensor([1.0, 0.0, 0.0]), atol=1e-4, rtol=0)
    # Two samples [0.5, 1.0] of one cell: (1 + ~0) / 2.
    two = entropy(torch.tensor([[0.5], [1.0]]))
    assert two.item() == pytest.approx(0.5, abs=1e-4)


def test_entropy_shape_and_range():
    samples = torch.rand(8, 2, 5, 16, 16, generator=torch.Generator().manual_seed(0))
    e = entropy(samples)
    assert e.shape == (2, 5, 16, 16)
    assert e.min() >= 0 and e.max() <= 1
    assert entropy(samples.numpy()).shape == e.shape  # numpy accepted
    edge = torch.tensor([[0.0, 0.3, 1.0]], requires_grad=True)
    entropy(edge).sum().backward()
    assert torch.isfinite(edge.grad).all() and edge.grad[0, 1] > 0


def test_max_fusion_with_masks():
    maps = torch.tensor([[0.2, 0.9, 0.3], [0.6, 0.1, 0.8]])
    valid = torch.tensor([[True, False, False], [True, True, False]])
    fused = max_fusion(maps, valid)
    # Cell 0: both valid -> 0.6; cell 1: the higher 0.9 is invalid -> 0.1; cell 2: none -> 0.
    torch.testing.assert_close(fused, torch.tensor([0.6, 0.1, 0.0]))
    torch.testing.assert_close(max_fusion(maps), torch.tensor([0.6, 0.9, 0.8]))


def test_max_fusion_broadcast_mask_and_nan_outside():
    maps = torch.rand(3, 5, 8, 8, generator=torch.Generator().manual_seed(1))
    valid = torch.zeros(3, 1, 8, 8, dtype=torch.bool)
    valid[0] = True
    valid[1, :, :4] = True
    maps[2] = torch.nan  # an uncovered neighbour may hold garbage
    fused = max_fusion(maps, valid)
    expect = maps[0].clone()
    expect[:, :4] = torch.maximum(maps[0, :, :4], maps[1, :, :4])
    torch.testing.assert_close(fused, expect)


def test_uncertainty_fusion_by_hand():
    # Two maps cover cell 0: p = (0.9, 0.2), e = (0.1, 0.4) -> w = (10, 2.5),
    # p = (0.9*10 + 0.2*2.5) / 12.5 = 9.5 / 12.5 = 0.76, e = 1 / 12.5 = 0.08.
    # Cell 1 is covered by map 0 only (p 0.3, e 0.2) -> its values, e -> e + eps.
    # Cell 2 is covered by nobody -> (0, 1).
    probs = torch.tensor([[0.9, 0.3, 0.7], [0.2, 0.8, 0.1]], dtype=torch.float64)
    unc = torch.tensor([[0.1, 0.2, 0.3], [0.4, 0.05, 0.6]], dtype=torch.float64)
    valid = torch.tensor([[True, True, False], [True, False, False]])
    eps = 1e-9
    p, e = uncertainty_fusion(probs, unc, valid, eps=eps)
    torch.testing.assert_close(p, torch.tensor([0.76, 0.3, 0.0], dtype=torch.float64))
    torch.testing.assert_close(e, torch.tensor([0.08, 0.2 + eps, 1.0], dtype=torch.float64))


def test_uncertainty_fusion_shapes_and_default_mask():
    g = torch.Generator().manual_seed(2)
    probs, unc = torch.rand(3, 5, 16, 16, generator=g), torch.rand(3, 5, 16, 16, generator=g)
    p, e = uncertainty_fusion(probs, unc)
    assert p.shape == e.shape == (5, 16, 16)
    w = 1 / (unc + 1e-6)
    torch.testing.assert_close(p, (w * probs).sum(0) / w.sum(0))
    torch.testing.assert_close(e, 1 / w.sum(0))
    # The fused uncertainty never exceeds the most confident robot's.
    assert torch.all(e <= unc.min(0).values + 1e-6)
    p_np, _ = uncertainty_fusion(probs.numpy(), unc.numpy(), np.ones((3, 1, 16, 16), bool))
    torch.testing.assert_close(p_np, p)


def test_uncertainty_fusion_gradients_flow():
    g = torch.Generator().manual_seed(3)
    probs = torch.rand(2, 4, 4, generator=g, dtype=torch.float64).requires_grad_()
    unc = torch.rand(2, 4, 4, generator=g, dtype=torch.float64).requires_grad_()
    valid = torch.ones(2, 4, 4, dtype=torch.bool)
    valid[1, 0] = False
    valid[:, 3, 3] = False  # an uncovered cell must give zero, not NaN, gradients
    p, e = uncertainty_fusion(probs, unc, valid)
    (p.sum() + e.sum()).backward()
    assert torch.isfinite(probs.grad).all() and torch.isfinite(unc.grad).all()
    assert probs.grad[0, 0].abs().sum() > 0 and unc.grad[0, 1].abs().sum() > 0
    assert probs.grad[1, 0].abs().sum() == 0 and probs.grad[:, 3, 3].abs().sum() == 0
    assert torch.autograd.gradcheck(
        lambda a, b: uncertainty_fusion(a, b, valid),
        (probs.detach().requires_grad_(), (unc.detach() + 0.1).requires_grad_()),
    )
