"""Forecast metrics (§V-B, Table I): SSIM, WMSE and IoU, ours and the authors' definitions.

All take occupancy maps (..., H, W) in [0, 1] as torch tensors (numpy arrays are converted):
predicted probabilities and labels in {0, 1}. `per_map_*` return one value per map (...),
`ssim` / `wmse` / `iou` / `global_ssim` / `iou_authors` the mean over all maps as a 0-d tensor.
`coopuq.metrics.meter` aggregates them per horizon step for Table I.

Ours: `ssim` is scikit-image's (local 7x7 windows), `wmse` is class-balanced per map, `iou`
leaves maps with an empty union out. The authors' (SOGMP_plus/scripts/train.py of
zehaowang983/cooperative-robot-navigation: `calculate_ssim`, `calculate_weights` with
`WeightedMSELoss`, `calculate_iou`, called in `validate` on each validation batch of 10 maps of
one horizon step): `global_ssim` (one window over the whole map), `wmse_median_frequency`
(median-frequency class weights over the maps it is given) and `iou_authors` (strict threshold,
an empty union scores 0). The `per_batch_*` forms pool a batch of maps as their code does.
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


# The authors' calculate_ssim defaults: C1 = (0.01 · 1)^2, C2 = (0.03 · 1)^2.
GLOBAL_SSIM_C1 = 1e-4
GLOBAL_SSIM_C2 = 9e-4
IOU_AUTHORS_EPS = 1e-6  # added to the union in the authors' calculate_iou


def _batched(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> tuple[Tensor, Tensor]:
    pred, target = _pair(pred, target)
    if pred.ndim < 3:
        raise ValueError(f"batches of maps must be (..., B, H, W), got {tuple(pred.shape)}")
    if pred.shape[-3:].numel() < 2:
        raise ValueError("a global SSIM window needs at least 2 cells (its variance is N - 1)")
    return pred, target


def per_batch_global_ssim(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """SSIM with one window over all N = B·H·W cells of each batch: the authors' calculate_ssim.

    SSIM = (2 μx μy + C1)(2 σxy + C2) / ((μx² + μy² + C1)(σx² + σy² + C2)), C1 = 1e-4,
    C2 = 9e-4, with μ the means over the N cells, σx², σy² the *sample* variances (torch.var:
    divided by N − 1) and σxy the *population* covariance (mean of the products of deviations:
    divided by N), as their code has it; so SSIM(x, x) = (2 σ²_pop + C2) / (2 σ²_sample + C2),
    slightly below 1. No clamp, no thresholding: x = predicted probabilities (their mean over
    VAE samples), y = the {0, 1} labels. Their `validate` calls it on a (B, 1, H, W) batch of
    one horizon step (B = 10), so the window spans the whole batch.

    pred, target: (..., B, H, W). Returns (...).
    """
    pred, target = _batched(pred, target)
    out_dtype = torch.promote_types(pred.dtype, target.dtype)
    x = pred.to(_accum_dtype(pred))
    y = target.to(x.dtype)
    cells = (-3, -2, -1)
    mx, my = x.mean(dim=cells), y.mean(dim=cells)
    vx = x.var(dim=cells, correction=1)
    vy = y.var(dim=cells, correction=1)
    cxy = ((x - mx[..., None, None, None]) * (y - my[..., None, None, None])).mean(dim=cells)
    c1, c2 = GLOBAL_SSIM_C1, GLOBAL_SSIM_C2
    s = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
    return s.to(out_dtype)


def per_map_global_ssim(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """`per_batch_global_ssim` of each map alone: one window over its H·W cells (the paper's SSIM
    with the authors' formula, taken per map). pred, target: (..., H, W). Returns (...)."""
    pred, target = _pair(pred, target)
    return per_batch_global_ssim(pred.unsqueeze(-3), target.unsqueeze(-3))


def global_ssim(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """Mean over all maps of `per_map_global_ssim`. pred, target: (..., H, W). Returns 0-d."""
    return per_map_global_ssim(pred, target).mean()


def per_batch_wmse_median_frequency(
    pred: Tensor | np.ndarray, target: Tensor | np.ndarray
) -> Tensor:
    """MSE with median-frequency class weights over each batch: the authors' calculate_weights
    and WeightedMSELoss.

    Over the N = B·H·W cells of a batch: f_occ = N_occ / N, f_free = N_free / N,
    m = torch.median([f_occ, f_free]) (the *lower* of the two, i.e. min), weight m / f_c on
    the cells of class c (0 if f_c = 0); WMSE = Σ w (p − y)² / Σ w. Their code counts Σ y as
    N_occ and weights y == 1 as occupied; on {0, 1} labels that is y >= 0.5, used here.

    Relation to `per_map_wmse`: the weights are m / f_c ∝ 1 / f_c, and any common factor
    cancels, so with both classes present WMSE = ½ (MSE over occupied cells + MSE over free
    cells), exactly our class-balanced form. With B = 1 (frequencies per map) the two agree on
    every map with both classes. They differ (a) in what the frequencies are taken over: their
    `validate` passes one horizon step of a batch of 10 maps, so the class means pool the
    cells of 10 maps instead of averaging 10 per-map values; (b) with one class only: m = 0
    makes every weight 0 and WMSE = 0 / 0 = NaN, where `per_map_wmse` falls back to plain MSE.

    pred, target: (..., B, H, W). Returns (...), NaN for a batch with one class.
    """
    pred, target = _batched(pred, target)
    out_dtype = torch.promote_types(pred.dtype, target.dtype)
    p = pred.to(_accum_dtype(pred))
    y = target.to(p.dtype)
    cells = (-3, -2, -1)
    occ = y >= OCCUPIED
    n = y.shape[-3:].numel()
    f_occ = occ.sum(dim=cells, keepdim=True).to(p.dtype) / n
    f_free = 1 - f_occ
    median = torch.minimum(f_occ, f_free)
    w_occ = torch.where(f_occ > 0, median / f_occ.clamp(min=1 / n), 0.0)
    w_free = torch.where(f_free > 0, median / f_free.clamp(min=1 / n), 0.0)
    w = torch.where(occ, w_occ, w_free)
    return ((w * (p - y) ** 2).sum(dim=cells) / w.sum(dim=cells)).to(out_dtype)


def wmse_median_frequency(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """`per_batch_wmse_median_frequency` with all maps given pooled into one batch, as the
    authors call it on a batch. pred, target: (..., H, W). Returns a 0-d tensor."""
    pred, target = _pair(pred, target)
    h, w = pred.shape[-2:]
    return per_batch_wmse_median_frequency(pred.reshape(-1, h, w), target.reshape(-1, h, w))


def per_map_iou_authors(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """IoU of each map as the authors' calculate_iou: |P ∩ G| / (|P ∪ G| + 1e-6) with the strict
    thresholds P = pred > 0.5, G = target > 0.5; an empty union scores 0 (ours: NaN, left out;
    ours also counts 0.5 as occupied). Their `validate` averages it over every map of a batch.

    pred, target: (..., H, W). Returns (...).
    """
    pred, target = _pair(pred, target)
    p, g = pred > OCCUPIED, target > OCCUPIED
    inter = (p & g).sum(dim=(-2, -1)).to(torch.promote_types(pred.dtype, target.dtype))
    union = (p | g).sum(dim=(-2, -1)).to(inter.dtype)
    return inter / (union + IOU_AUTHORS_EPS)


def iou_authors(pred: Tensor | np.ndarray, target: Tensor | np.ndarray) -> Tensor:
    """Mean over all maps of `per_map_iou_authors`. pred, target: (..., H, W). Returns 0-d."""
    return per_map_iou_authors(pred, target).mean()
