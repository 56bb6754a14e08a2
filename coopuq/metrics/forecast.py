"""Forecast metrics (§V-B, Table I): SSIM, WMSE, IoU.

They take occupancy maps (..., H, W) in [0, 1] as torch tensors (numpy arrays are
converted); `per_map_*` return one value per map (...), `ssim` / `wmse` / `iou` the mean over all
maps as a 0-d tensor, `forecast_metrics` and `ForecastMeter` per horizon step for (B, h, H, W).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

# scikit-image's structural_similarity defaults: uniform 7x7 window, sample covariance.
SSIM_WIN = 7
SSIM_K1 = 0.01
SSIM_K2 = 0.03
SSIM_DATA_RANGE = 1.0
OCCUPIED = 0.5  # a cell is occupied when its probability is >= this


def _as_float(x: Tensor | np.ndarray) -> Tensor:
    t = torch.as_tensor(x)
    return t if t.is_floating_point() else t.to(torch.get_default_dtype())


def _pair(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> tuple[Tensor, Tensor]:
    pred, target = _as_float(pred), _as_float(target)
    if pred.shape != target.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} differ")
    if pred.ndim < 2:
        raise ValueError("maps must be (..., H, W)")
    return pred, target


def _accum_dtype(t: Tensor) -> torch.dtype:
    # float64 keeps E[x^2] - E[x]^2 exact enough to match scikit-image to 1e-6; MPS has none.
    return torch.float32 if t.device.type == "mps" else torch.float64


def per_map_ssim(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """Mean SSIM of each map, exactly scikit-image's `structural_similarity(data_range=1)`.

    pred, target: (..., H, W) with H, W >= 7. Local statistics over a uniform 7x7 window with
    the sample-covariance factor 49/48, C1 = (0.01)^2, C2 = (0.03)^2; the SSIM map is averaged
    over the valid interior (a 3-cell border is dropped, as skimage crops it). Returns (...).
    """
    pred, target = _pair(pred, target)
    *lead, h, w = pred.shape
    if h < SSIM_WIN or w < SSIM_WIN:
        raise ValueError(f"SSIM needs maps of at least {SSIM_WIN}x{SSIM_WIN}, got {h}x{w}")
    out_dtype = torch.promote_types(pred.dtype, target.dtype)
    x = pred.reshape(-1, 1, h, w).to(_accum_dtype(pred))
    y = target.reshape(-1, 1, h, w).to(x.dtype)
    # An unpadded pool only yields windows fully inside the map, i.e. skimage's cropped interior.
    stats = F.avg_pool2d(torch.cat([x, y, x * x, y * y, x * y], dim=1), SSIM_WIN, stride=1)
    ux, uy, uxx, uyy, uxy = stats.unbind(dim=1)
    n = SSIM_WIN * SSIM_WIN
    cov_norm = n / (n - 1)
    vx = cov_norm * (uxx - ux * ux)
    vy = cov_norm * (uyy - uy * uy)
    vxy = cov_norm * (uxy - ux * uy)
    c1 = (SSIM_K1 * SSIM_DATA_RANGE) ** 2
    c2 = (SSIM_K2 * SSIM_DATA_RANGE) ** 2
    s = ((2 * ux * uy + c1) * (2 * vxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2))
    return s.mean(dim=(-2, -1)).reshape(lead).to(out_dtype)


def per_map_wmse(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """Class-balanced MSE of each map.

    pred, target: (..., H, W). With N cells, N_occ occupied (target >= 0.5) and N_free free,
    w = N / (2 N_occ) on occupied and N / (2 N_free) on free cells (w = 1 if a map has one
    class only); WMSE = Σ w (p − y)^2 / Σ w. Returns (...).
    """
    pred, target = _pair(pred, target)
    out_dtype = torch.promote_types(pred.dtype, target.dtype)
    p = pred.to(_accum_dtype(pred))
    y = target.to(p.dtype)
    occ = y >= OCCUPIED
    n = y.shape[-2] * y.shape[-1]
    n_occ = occ.sum(dim=(-2, -1), keepdim=True).to(p.dtype)
    n_free = n - n_occ
    w = torch.where(occ, n / (2 * n_occ.clamp(min=1)), n / (2 * n_free.clamp(min=1)))
    w = torch.where((n_occ == 0) | (n_free == 0), torch.ones_like(w), w)
    wmse = (w * (p - y) ** 2).sum(dim=(-2, -1)) / w.sum(dim=(-2, -1))
    return wmse.to(out_dtype)


def per_map_iou(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """IoU of the occupied cells of each map: |P ∩ G| / |P ∪ G|, P = pred >= 0.5, G = target >= 0.5.

    pred, target: (..., H, W). Returns (...); NaN for maps whose union is empty.
    """
    pred, target = _pair(pred, target)
    p, g = pred >= OCCUPIED, target >= OCCUPIED
    inter = (p & g).sum(dim=(-2, -1)).to(torch.promote_types(pred.dtype, target.dtype))
    union = (p | g).sum(dim=(-2, -1)).to(inter.dtype)
    return torch.where(union > 0, inter / union.clamp(min=1), torch.full_like(union, torch.nan))


def ssim(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """Mean over all maps of `per_map_ssim`. pred, target: (..., H, W). Returns a 0-d tensor."""
    return per_map_ssim(pred, target).mean()


def wmse(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """Mean over all maps of `per_map_wmse`. pred, target: (..., H, W). Returns a 0-d tensor."""
    return per_map_wmse(pred, target).mean()


def iou(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """Mean `per_map_iou` over maps with a non-empty union (NaN if there are none).

    pred, target: (..., H, W). Returns a 0-d tensor.
    """
    return per_map_iou(pred, target).nanmean()


def _check_forecast(pred: Tensor) -> None:
    if pred.ndim != 4:
        raise ValueError(f"forecasts must be (B, h, H, W), got {tuple(pred.shape)}")


def forecast_metrics(
    pred: Tensor | np.ndarray, target: Tensor | np.ndarray
) -> dict[str, list[float]]:
    """SSIM, WMSE and IoU per horizon step, as Table I reports them.

    pred, target: (B, h, H, W) forecasts and ground truth. Returns {"ssim", "wmse", "iou"},
    each a list of h floats: the mean over the B maps of that step (IoU: over maps with a
    non-empty union, NaN if none).
    """
    pred, target = _pair(pred, target)
    _check_forecast(pred)
    with torch.no_grad():
        return {
            "ssim": per_map_ssim(pred, target).mean(dim=0).tolist(),
            "wmse": per_map_wmse(pred, target).mean(dim=0).tolist(),
            "iou": per_map_iou(pred, target).nanmean(dim=0).tolist(),
        }


class ForecastMeter:
    """Streaming `forecast_metrics` over many batches, keeping only per-step sums.

    `update(pred, target)` takes (B, h, H, W) batches with the same h; `compute()` returns the
    same dict as `forecast_metrics` over everything seen (IoU averaged over maps with a
    non-empty union).
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.count = 0
        self._sums: dict[str, Tensor] = {}
        self._iou_maps: Tensor | None = None

    def update(self, pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> None:
        pred, target = _pair(pred, target)
        _check_forecast(pred)
        if self._sums and self._sums["ssim"].shape[0] != pred.shape[1]:
            raise ValueError(f"horizon {pred.shape[1]} != {self._sums['ssim'].shape[0]} seen")
        with torch.no_grad():
            j = per_map_iou(pred, target)
            ok = ~torch.isnan(j)
            batch = {
                "ssim": per_map_ssim(pred, target).double().sum(dim=0),
                "wmse": per_map_wmse(pred, target).double().sum(dim=0),
                "iou": torch.where(ok, j, 0.0).double().sum(dim=0),
            }
            iou_maps = ok.sum(dim=0)
        if not self._sums:
            self._sums, self._iou_maps = batch, iou_maps
        else:
            self._sums = {k: v + batch[k] for k, v in self._sums.items()}
            self._iou_maps = self._iou_maps + iou_maps
        self.count += pred.shape[0]

    def compute(self) -> dict[str, list[float]]:
        if not self._sums:
            raise ValueError("ForecastMeter.compute() before any update()")
        iou_maps = self._iou_maps.double()
        return {
            "ssim": (self._sums["ssim"] / self.count).tolist(),
            "wmse": (self._sums["wmse"] / self.count).tolist(),
            "iou": torch.where(
                iou_maps > 0, self._sums["iou"] / iou_maps.clamp(min=1), torch.nan
            ).tolist(),
        }
