"""Forecast metrics per horizon step, as Table I reports them: one batch or streamed.

Keys of `forecast_metrics` and `ForecastMeter.compute()`, each a list of h floats (one per
horizon step):

- ours: `ssim` (scikit-image, local windows), `wmse` (class-balanced per map), `iou` (at 0.5,
  maps with an empty union left out): means over maps of `coopuq.metrics.forecast`'s per-map
  values;
- `ssim_global`: the authors' global-window SSIM taken per map, mean over maps;
- the authors' protocol (SOGMP_plus/scripts/train.py, `validate`): `ssim_authors` and
  `wmse_authors` pool the maps of one horizon step in batches of `AUTHORS_BATCH` = 10
  consecutive windows (their BATCH_SIZE) and average the batch values; `iou_authors` is their
  per-map IoU (strict 0.5, empty union 0) averaged over maps. They drop a last incomplete batch
  (drop_last=True); we keep it, weighted by its number of maps, so each window counts once and
  fewer than 10 windows still get a value (with complete batches only, the two agree).
  `wmse_authors` is NaN for a batch whose labels hold one class (their 0 / 0); such batches
  are left out of the mean.

The batches follow the order of the windows, not how they are split across `update` calls.
Pooled values depend on which maps share a batch: the authors' test.py keeps the dataset's
order, their validation in train.py shuffles it.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from coopuq.metrics.forecast import (
    _pair,
    per_batch_global_ssim,
    per_batch_wmse_median_frequency,
    per_map_global_ssim,
    per_map_iou,
    per_map_iou_authors,
    per_map_ssim,
    per_map_wmse,
)

AUTHORS_BATCH = 10  # BATCH_SIZE of the authors' train.py/test.py: each metric call sees 10 maps

# key -> per-map function (..., H, W) -> (...); NaN values are left out of the mean
PER_MAP = {
    "ssim": per_map_ssim,
    "wmse": per_map_wmse,
    "iou": per_map_iou,
    "ssim_global": per_map_global_ssim,
    "iou_authors": per_map_iou_authors,
}
# key -> per-batch function (..., B, H, W) -> (...), pooled over batches of AUTHORS_BATCH maps
PER_BATCH = {
    "ssim_authors": per_batch_global_ssim,
    "wmse_authors": per_batch_wmse_median_frequency,
}
KEYS = (*PER_MAP, *PER_BATCH)


def _check_forecast(pred: Tensor) -> None:
    if pred.ndim != 4:
        raise ValueError(f"forecasts must be (B, h, H, W), got {tuple(pred.shape)}")


def _finite_sums(values: Tensor, weight: int = 1) -> tuple[Tensor, Tensor]:
    """(n, h) values -> per-step sum of the finite ones (times weight) and their count."""
    values = values.cpu()  # float64 sums: MPS has no float64
    ok = torch.isfinite(values)
    total = torch.where(ok, values, 0.0).double().sum(dim=0) * weight
    return total, ok.sum(dim=0) * weight


def _group_sums(pred: Tensor, target: Tensor) -> dict[str, tuple[Tensor, Tensor]]:
    """Batch metrics of (G·g, h, H, W) windows cut into G batches of g, each weighted by g."""
    g = pred.shape[0] if pred.shape[0] < AUTHORS_BATCH else AUTHORS_BATCH
    h, size = pred.shape[1], pred.shape[2:]
    # (G, g, h, H, W) -> (G, h, g, H, W): one batch of g maps per horizon step
    p = pred.reshape(-1, g, h, *size).transpose(1, 2)
    y = target.reshape(-1, g, h, *size).transpose(1, 2)
    return {key: _finite_sums(fn(p, y), weight=g) for key, fn in PER_BATCH.items()}


def _accumulate(
    sums: dict[str, Tensor], counts: dict[str, Tensor], new: dict[str, tuple[Tensor, Tensor]]
) -> None:
    for key, (total, n) in new.items():
        sums[key] = sums[key] + total if key in sums else total
        counts[key] = counts[key] + n if key in counts else n


def forecast_metrics(
    pred: Tensor | np.ndarray, target: Tensor | np.ndarray
) -> dict[str, list[float]]:
    """All Table I forecast metrics per horizon step over one set of windows (see `KEYS`).

    pred, target: (B, h, H, W) forecasts and labels, B windows in their evaluation order.
    Returns {key: list of h floats}; a mean over no defined value is NaN.
    """
    meter = ForecastMeter()
    meter.update(pred, target)
    return meter.compute()


class ForecastMeter:
    """Streaming `forecast_metrics` over many batches, keeping only per-step sums and the
    fewer than 10 windows of an unfinished authors' batch.

    `update(pred, target)` takes (B, h, H, W) batches with the same h and map size;
    `compute()` returns the same dict as `forecast_metrics` over everything seen, in order.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.count = 0
        self._sums: dict[str, Tensor] = {}
        self._counts: dict[str, Tensor] = {}
        self._pending: tuple[Tensor, Tensor] | None = None  # < AUTHORS_BATCH windows

    def update(self, pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> None:
        pred, target = _pair(pred, target)
        _check_forecast(pred)
        if self._pending is not None and self._pending[0].shape[1:] != pred.shape[1:]:
            seen = tuple(self._pending[0].shape[1:])
            raise ValueError(f"forecasts (h, H, W) {tuple(pred.shape[1:])} != {seen} seen")
        windows = pred.shape[0]
        if windows == 0:
            return
        with torch.no_grad():
            pred, target = pred.detach(), target.detach()
            per_map = {k: _finite_sums(fn(pred, target)) for k, fn in PER_MAP.items()}
            _accumulate(self._sums, self._counts, per_map)
            if self._pending is not None:
                pred = torch.cat([self._pending[0], pred.to(self._pending[0])])
                target = torch.cat([self._pending[1], target.to(self._pending[1])])
            full = pred.shape[0] - pred.shape[0] % AUTHORS_BATCH
            if full:
                _accumulate(self._sums, self._counts, _group_sums(pred[:full], target[:full]))
            self._pending = (pred[full:].clone(), target[full:].clone())
        self.count += windows

    def compute(self) -> dict[str, list[float]]:
        if not self._sums:
            raise ValueError("ForecastMeter.compute() before any update()")
        sums, counts = dict(self._sums), dict(self._counts)
        pending_pred, pending_target = self._pending
        if pending_pred.shape[0]:  # the short last batch, weighted by its size
            with torch.no_grad():
                _accumulate(sums, counts, _group_sums(pending_pred, pending_target))
        out = {}
        for key in KEYS:
            n = counts[key].double()
            out[key] = torch.where(n > 0, sums[key] / n.clamp(min=1), torch.nan).tolist()
        return out
