"""The authors' forecast metrics (global SSIM, median-frequency WMSE, IoU) by hand and against
independent numpy/torch references, and the meter's batches of 10 windows."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from coopuq.metrics import (
    AUTHORS_BATCH,
    ForecastMeter,
    forecast_metrics,
    global_ssim,
    iou_authors,
    per_batch_global_ssim,
    per_batch_wmse_median_frequency,
    per_map_global_ssim,
    per_map_iou,
    per_map_iou_authors,
    per_map_wmse,
    wmse,
    wmse_median_frequency,
)

C1, C2 = 1e-4, 9e-4
# A 2x2 case used throughout: one occupied label cell, a half-right and a wrong prediction.
Y = torch.tensor([[1.0, 0.0], [0.0, 0.0]], dtype=torch.float64)
P = torch.tensor([[0.5, 0.0], [0.0, 1.0]], dtype=torch.float64)


def _numpy_global_ssim(x: np.ndarray, y: np.ndarray) -> float:
    """One window over all cells: sample variances (ddof=1), population covariance (ddof=0)."""
    x, y = x.ravel(), y.ravel()
    mx, my = x.mean(), y.mean()
    vx, vy = np.var(x, ddof=1), np.var(y, ddof=1)
    cxy = np.cov(x, y, ddof=0)[0, 1]
    return ((2 * mx * my + C1) * (2 * cxy + C2)) / ((mx**2 + my**2 + C1) * (vx + vy + C2))


def _reference_wmse(p: np.ndarray, y: np.ndarray) -> float:
    """The authors' steps on one batch, with torch.median itself choosing the median."""
    total = y.size
    f_occ = y.sum() / total
    f_free = (total - y.sum()) / total
    median = torch.median(torch.tensor([f_occ, f_free], dtype=torch.float64)).item()
    w_occ = median / f_occ if f_occ > 0 else 0.0
    w_free = median / f_free if f_free > 0 else 0.0
    w = np.where(y == 1, w_occ, w_free)
    return float((w * (p - y) ** 2).sum() / w.sum())


def test_global_ssim_by_hand():
    # pred 0.5, 0, 0, 1: mean 3/8, deviations 1/8, -3/8, -3/8, 5/8 -> Σd² = 11/16, var = 11/48.
    # label 1, 0, 0, 0: mean 1/4, deviations 3/4, -1/4, -1/4, -1/4 -> Σd² = 3/4, var = 1/4.
    # Σ d_pred·d_label = 3/32 + 3/32 + 3/32 - 5/32 = 1/8 -> covariance 1/8 / 4 = 1/32.
    mp, my, vp, vy, cov = 3 / 8, 1 / 4, 11 / 48, 1 / 4, 1 / 32
    expect = ((2 * mp * my + C1) * (2 * cov + C2)) / ((mp**2 + my**2 + C1) * (vp + vy + C2))
    assert per_map_global_ssim(P, Y).item() == pytest.approx(expect, rel=1e-12)
    assert expect == pytest.approx(0.1219, abs=1e-4)  # 0.1876·0.0634 / (0.2032·0.4801)
    # A map against itself: (2·σ²_pop + C2) / (2·σ²_sample + C2) = (3/8 + C2) / (1/2 + C2), not 1.
    assert per_map_global_ssim(Y, Y).item() == pytest.approx((3 / 8 + C2) / (1 / 2 + C2))
    # Constant maps: zero variance, the luminance term times C2 / C2.
    const = per_map_global_ssim(torch.full((3, 3), 0.2), torch.full((3, 3), 0.6))
    assert const.item() == pytest.approx((2 * 0.2 * 0.6 + C1) / (0.2**2 + 0.6**2 + C1))
    with pytest.raises(ValueError, match="at least 2 cells"):
        per_map_global_ssim(torch.ones(1, 1), torch.ones(1, 1))


def test_global_ssim_against_numpy():
    rng = np.random.default_rng(3)
    pred = rng.random((4, 3, 16, 12))
    label = (rng.random((4, 3, 16, 12)) < 0.2).astype(np.float64)
    per_map = per_map_global_ssim(pred, label)
    assert per_map.shape == (4, 3)
    ref = np.array(
        [[_numpy_global_ssim(pred[i, k], label[i, k]) for k in range(3)] for i in range(4)]
    )
    np.testing.assert_allclose(per_map.numpy(), ref, rtol=1e-10)
    assert global_ssim(pred, label).item() == pytest.approx(ref.mean(), rel=1e-10)
    # A batch pools its maps into one window: (B=4 maps of one step) -> one value per step.
    batch = per_batch_global_ssim(pred.transpose(1, 0, 2, 3), label.transpose(1, 0, 2, 3))
    ref_batch = [_numpy_global_ssim(pred[:, k], label[:, k]) for k in range(3)]
    np.testing.assert_allclose(batch.numpy(), ref_batch, rtol=1e-10)
    assert not np.allclose(batch.numpy(), ref.mean(axis=0), atol=1e-3)  # pooling matters
    assert per_map_global_ssim(torch.from_numpy(pred).float(), label).dtype == torch.float64


def test_wmse_median_frequency_by_hand():
    # One map: f_occ = 1/4, f_free = 3/4, median = the lower = 1/4 -> w_occ = 1, w_free = 1/3.
    # Σw = 1 + 3·1/3 = 2; Σ w e² = 1·(0.5 - 1)² + 1/3·(1 - 0)² = 1/4 + 1/3 -> WMSE = 7/24,
    # the class-balanced per-map value too.
    assert wmse_median_frequency(P, Y).item() == pytest.approx(7 / 24, rel=1e-12)
    assert per_map_wmse(P, Y).item() == pytest.approx(7 / 24, rel=1e-12)
    # A batch of two maps: the second has 3 occupied cells, its prediction misses one.
    y2 = torch.tensor([[1.0, 1.0], [1.0, 0.0]], dtype=torch.float64)
    p2 = torch.tensor([[1.0, 1.0], [0.0, 0.0]], dtype=torch.float64)
    # Pooled: 4 occupied, 4 free cells -> f = 1/2 each, w = 1: plain MSE over 8 cells,
    # errors² 1/4, 0, 0, 1 and 0, 0, 1, 0 -> 9/4 / 8 = 9/32.
    assert wmse_median_frequency(torch.stack([P, p2]), torch.stack([Y, y2])).item() == (
        pytest.approx(9 / 32, rel=1e-12)
    )
    # Per map (ours): ½(1/3 + 0) = 1/6 for the second map, mean (7/24 + 1/6) / 2 = 11/48.
    assert wmse(torch.stack([P, p2]), torch.stack([Y, y2])).item() == pytest.approx(11 / 48)
    # One class in the whole batch: median 0, every weight 0, 0 / 0.
    assert math.isnan(wmse_median_frequency(torch.rand(2, 4, 4), torch.zeros(2, 4, 4)).item())
    assert math.isnan(wmse_median_frequency(torch.rand(2, 4, 4), torch.ones(2, 4, 4)).item())


def test_wmse_median_frequency_against_reference_and_per_map_equivalence():
    rng = np.random.default_rng(5)
    pred = rng.random((6, 10, 8, 8))
    label = (rng.random((6, 10, 8, 8)) < rng.random((6, 1, 1, 1))).astype(np.float64)
    label[:, :, 0, 0], label[:, :, 0, 1] = 1.0, 0.0  # both classes in every map
    got = per_batch_wmse_median_frequency(pred, label)
    np.testing.assert_allclose(
        got.numpy(), [_reference_wmse(pred[i], label[i]) for i in range(6)], rtol=1e-10
    )
    # Frequencies per map (B = 1): exactly our class-balanced WMSE on every two-class map.
    flat_p, flat_y = pred.reshape(-1, 1, 8, 8), label.reshape(-1, 1, 8, 8)
    np.testing.assert_allclose(
        per_batch_wmse_median_frequency(flat_p, flat_y).numpy(),
        per_map_wmse(flat_p[:, 0], flat_y[:, 0]).numpy(),
        rtol=1e-12,
    )
    # Pooled over a batch of 10 maps: not the mean of the per-map values.
    assert not np.allclose(got.numpy(), per_map_wmse(pred, label).mean(dim=1).numpy(), atol=1e-4)


def test_iou_authors_by_hand():
    y = torch.tensor(
        [
            [[1.0, 1.0], [0.0, 0.0]],  # G = {0, 1}
            [[0.0, 0.0], [0.0, 0.0]],  # empty union
            [[0.0, 0.0], [0.0, 1.0]],  # G = {3}
        ]
    )
    p = torch.tensor(
        [
            [[0.7, 0.5], [0.6, 0.0]],  # strict: P = {0, 2} (0.5 is free): ∩ 1, ∪ 3
            [[0.1, 0.5], [0.2, 0.0]],  # 0.5 is not occupied: ∪ empty -> 0 / 1e-6 = 0
            [[0.0, 0.0], [0.0, 0.51]],  # ∩ 1, ∪ 1
        ]
    )
    per = per_map_iou_authors(p, y)
    torch.testing.assert_close(per, torch.tensor([1 / (3 + 1e-6), 0.0, 1 / (1 + 1e-6)]))
    assert iou_authors(p, y).item() == pytest.approx((1 / 3 + 0 + 1) / 3, rel=1e-5)
    # Ours counts 0.5 as occupied: ∩ 2, ∪ 3 on the first map; ∩ 0, ∪ 1 on the second.
    ours = per_map_iou(p, y)
    torch.testing.assert_close(ours, torch.tensor([2 / 3, 0.0, 1.0]))
    # An empty union: the authors score 0 (their mean includes it), ours leaves it out (NaN).
    empty = torch.zeros(2, 2)
    assert per_map_iou_authors(empty, empty).item() == 0.0
    assert math.isnan(per_map_iou(empty, empty).item())


def _authors_reference(pred: torch.Tensor, target: torch.Tensor) -> dict[str, np.ndarray]:
    """Batches of 10 consecutive windows, each step separately; a last short batch weighted by
    its size; WMSE batches with one class left out."""
    b, h = pred.shape[:2]
    sums = {"ssim_authors": np.zeros(h), "wmse_authors": np.zeros(h)}
    counts = {"ssim_authors": np.zeros(h), "wmse_authors": np.zeros(h)}
    for start in range(0, b, AUTHORS_BATCH):
        p, y = pred[start : start + AUTHORS_BATCH].numpy(), target[start : start + AUTHORS_BATCH]
        y = y.numpy()
        for k in range(h):
            n = len(p)
            sums["ssim_authors"][k] += n * _numpy_global_ssim(p[:, k], y[:, k])
            counts["ssim_authors"][k] += n
            if 0 < y[:, k].sum() < y[:, k].size:
                sums["wmse_authors"][k] += n * _reference_wmse(p[:, k], y[:, k])
                counts["wmse_authors"][k] += n
    return {key: sums[key] / counts[key] for key in sums}


def test_meter_authors_batches_and_split_updates():
    g = torch.Generator().manual_seed(1)
    target = (torch.rand(23, 2, 9, 9, generator=g) < 0.25).double()
    pred = (0.5 * target + 0.5 * torch.rand(23, 2, 9, 9, generator=g)).clamp(0, 1)
    target[10:20, 1] = 0.0  # the second batch of step 2 holds free cells only
    ref = _authors_reference(pred, target)
    assert np.isfinite(ref["wmse_authors"]).all()
    out = forecast_metrics(pred, target)
    for key, value in ref.items():
        np.testing.assert_allclose(out[key], value, rtol=1e-9)
    np.testing.assert_allclose(
        out["iou_authors"], per_map_iou_authors(pred, target).mean(dim=0).numpy(), rtol=1e-9
    )
    np.testing.assert_allclose(
        out["ssim_global"], per_map_global_ssim(pred, target).mean(dim=0).numpy(), rtol=1e-9
    )
    # The grouping follows the windows' order, not how they reach update().
    meter = ForecastMeter()
    for lo, hi in ((0, 3), (3, 12), (12, 12), (12, 23)):
        meter.update(pred[lo:hi], target[lo:hi].float())
    got = meter.compute()
    assert meter.count == 23
    for key, value in out.items():
        np.testing.assert_allclose(got[key], value, rtol=1e-6)
    assert meter.compute() == got  # compute() does not consume the short last batch
    with pytest.raises(ValueError, match="seen"):
        meter.update(pred[:, :, :8, :8], target[:, :, :8, :8])
