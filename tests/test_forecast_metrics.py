"""Forecast metrics: SSIM against scikit-image, WMSE and IoU by hand, the streaming meter."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.ndimage import gaussian_filter
from skimage.metrics import structural_similarity

from coopuq.metrics import (
    ForecastMeter,
    forecast_metrics,
    iou,
    per_map_iou,
    per_map_ssim,
    per_map_wmse,
    ssim,
    wmse,
)


def _skimage_ssim(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-map skimage SSIM over the leading dims of (..., H, W) float64 arrays."""
    flat_a, flat_b = a.reshape(-1, *a.shape[-2:]), b.reshape(-1, *b.shape[-2:])
    out = [structural_similarity(x, y, data_range=1) for x, y in zip(flat_a, flat_b, strict=True)]
    return np.asarray(out).reshape(a.shape[:-2])


def _maps(kind: str, shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    if kind == "random":
        return rng.random(shape)
    if kind == "binary":
        return (rng.random(shape) < 0.3).astype(np.float64)
    smooth = gaussian_filter(rng.random(shape), sigma=[0] * (len(shape) - 2) + [2, 2])
    return (smooth - smooth.min()) / (smooth.max() - smooth.min())


@pytest.mark.parametrize("kind", ["random", "binary", "smooth"])
@pytest.mark.parametrize("shape", [(7, 7), (3, 9, 12), (2, 3, 32, 20), (2, 64, 64)])
def test_ssim_matches_skimage(kind, shape):
    rng = np.random.default_rng([sum(map(ord, kind)), *shape])
    a = _maps(kind, shape, rng)
    b = (
        np.clip(a + 0.3 * rng.standard_normal(shape), 0, 1)
        if kind != "binary"
        else _maps(kind, shape, rng)
    )
    ref = _skimage_ssim(a, b)
    ours = per_map_ssim(torch.from_numpy(a), torch.from_numpy(b))
    assert ours.shape == shape[:-2]
    np.testing.assert_allclose(ours.numpy(), ref, rtol=0, atol=1e-6)
    assert ssim(a, b).item() == pytest.approx(ref.mean(), abs=1e-6)
    # float32 inputs still match: the statistics are accumulated in float64.
    ours32 = per_map_ssim(torch.from_numpy(a).float(), torch.from_numpy(b).float())
    assert ours32.dtype == torch.float32
    np.testing.assert_allclose(ours32.numpy(), ref, rtol=0, atol=1e-6)


def test_ssim_hand_cases():
    rng = np.random.default_rng(0)
    a = rng.random((4, 16, 16))
    assert ssim(a, a).item() == pytest.approx(1.0, abs=1e-12)
    # Constant maps have zero variance: SSIM is the luminance term alone,
    # (2·0.2·0.7 + C1) / (0.2² + 0.7² + C1).
    c1 = 0.01**2
    const = per_map_ssim(torch.full((9, 9), 0.2), torch.full((9, 9), 0.7))
    assert const.item() == pytest.approx((2 * 0.2 * 0.7 + c1) / (0.2**2 + 0.7**2 + c1), rel=1e-6)
    assert const.item() == pytest.approx(
        structural_similarity(np.full((9, 9), 0.2), np.full((9, 9), 0.7), data_range=1), abs=1e-6
    )
    with pytest.raises(ValueError):
        ssim(torch.zeros(6, 8), torch.zeros(6, 8))


def test_wmse_by_hand():
    # N = 4, N_occ = 1, N_free = 3 -> w_occ = 4 / 2 = 2, w_free = 4 / 6 = 2/3, Σw = 2 + 3·2/3 = 4.
    # Errors²: occupied (0.5 − 1)² = 0.25; free 0, 0, (1 − 0)² = 1.
    # WMSE = (2·0.25 + 2/3·1) / 4 = (0.5 + 0.6667) / 4 = 7/24 ≈ 0.29167.
    y = torch.tensor([[1.0, 0.0], [0.0, 0.0]])
    p = torch.tensor([[0.5, 0.0], [0.0, 1.0]])
    assert per_map_wmse(p, y).item() == pytest.approx(7 / 24, rel=1e-6)
    assert wmse(p, y).item() == pytest.approx(7 / 24, rel=1e-6)


def test_wmse_single_class_is_plain_mse():
    p = torch.tensor([[[0.1, 0.4], [0.0, 0.3]], [[0.9, 0.2], [1.0, 0.5]]])
    y = torch.stack([torch.zeros(2, 2), torch.ones(2, 2)])  # all free; all occupied
    expect = ((p - y) ** 2).mean(dim=(-2, -1))
    torch.testing.assert_close(per_map_wmse(p, y), expect)
    assert wmse(p, y).item() == pytest.approx(expect.mean().item(), rel=1e-6)


def test_iou_by_hand_with_empty_union():
    y = torch.tensor(
        [
            [[1.0, 1.0], [0.0, 0.0]],  # G = {0, 1}
            [[0.0, 0.0], [0.0, 0.0]],  # nothing occupied anywhere -> empty union
            [[0.0, 0.0], [0.0, 1.0]],  # G = {3}
        ]
    )
    p = torch.tensor(
        [
            [[0.7, 0.2], [0.5, 0.0]],  # P = {0, 2}: ∩ = 1, ∪ = 3 -> 1/3
            [[0.1, 0.4], [0.49, 0.0]],
            [[0.0, 0.0], [0.0, 0.6]],  # P = {3} -> 1
        ]
    )
    per = per_map_iou(p, y)
    assert per[0].item() == pytest.approx(1 / 3)
    assert math.isnan(per[1].item())
    assert per[2].item() == 1.0
    assert iou(p, y).item() == pytest.approx((1 / 3 + 1) / 2)
    assert math.isnan(iou(p[1:2], y[1:2]).item())


def test_forecast_metrics_per_step_and_meter():
    g = torch.Generator().manual_seed(0)
    target = (torch.rand(7, 3, 16, 16, generator=g) < 0.2).float()
    pred = (0.6 * target + 0.4 * torch.rand(7, 3, 16, 16, generator=g)).clamp(0, 1)
    pred[1, 2] = 0.0
    target[1, 2] = 0.0  # one empty-union map, excluded from the IoU of step 3 only
    out = forecast_metrics(pred, target)
    assert set(out) == {
        "ssim",
        "wmse",
        "iou",
        "ssim_global",
        "ssim_authors",
        "wmse_authors",
        "iou_authors",
    }
    assert all(len(v) == 3 for v in out.values())
    for k in range(3):
        assert out["ssim"][k] == pytest.approx(ssim(pred[:, k], target[:, k]).item(), abs=1e-6)
        assert out["wmse"][k] == pytest.approx(wmse(pred[:, k], target[:, k]).item(), abs=1e-6)
        assert out["iou"][k] == pytest.approx(iou(pred[:, k], target[:, k]).item(), abs=1e-6)

    meter = ForecastMeter()
    meter.update(pred[:3], target[:3])
    meter.update(pred[3:].numpy(), target[3:].numpy())
    got = meter.compute()
    assert meter.count == 7
    for key in out:
        np.testing.assert_allclose(got[key], out[key], rtol=0, atol=1e-6)
    with pytest.raises(ValueError):
        meter.update(pred[:, :2], target[:, :2])  # another horizon
    meter.reset()
    with pytest.raises(ValueError):
        meter.compute()
