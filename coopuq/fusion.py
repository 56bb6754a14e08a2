"""Uncertainty estimation and cross-robot fusion of occupancy forecasts (§IV-B).

All functions are differentiable torch, batched over any trailing dims: the first dim of an
input stacks what is reduced (M VAE samples, or N robots' maps already warped into the ego
frame), the rest (h, H, W or anything else) is carried through. Uncertainty maps are normalised
to [0, 1] (binary entropy / ln 2, docs/conventions.md).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

__all__ = ["binary_entropy", "entropy", "max_fusion", "uncertainty_fusion"]


def _as_float(x: Tensor | np.ndarray) -> Tensor:
    t = torch.as_tensor(x)
    return t if t.is_floating_point() else t.to(torch.get_default_dtype())


def _as_mask(valid: Tensor | np.ndarray | None, shape: torch.Size, device: torch.device) -> Tensor:
    if valid is None:
        return torch.ones(shape, dtype=torch.bool, device=device)
    return torch.broadcast_to(torch.as_tensor(valid, device=device).bool(), shape)


def binary_entropy(p: Tensor | np.ndarray, eps: float = 1e-6) -> Tensor:
    """Per-cell binary entropy in nats, the summand of eq. 8–9.

    p: (...) occupancy probabilities, clamped to [eps, 1 - eps] so that 0 and 1 give ~0 with
    finite gradients. Returns (...) values −(p ln p + (1 − p) ln(1 − p)) in [0, ln 2].
    """
    p = _as_float(p).clamp(eps, 1.0 - eps)
    return -(p * torch.log(p) + (1.0 - p) * torch.log1p(-p))


def entropy(samples: Tensor | np.ndarray, eps: float = 1e-6) -> Tensor:
    """Uncertainty map of eq. 9, normalised to [0, 1].

    samples: (M, ...) occupancy probabilities of M VAE samples of the same forecast.
    Returns (...): the mean over the M samples of each sample's binary entropy, divided by ln 2.
    """
    samples = _as_float(samples)
    if samples.ndim == 0:
        raise ValueError("samples must have a leading sample dim (M, ...)")
    return binary_entropy(samples, eps).mean(dim=0) / math.log(2.0)


def max_fusion(maps: Tensor | np.ndarray, valid: Tensor | np.ndarray | None = None) -> Tensor:
    """Late fusion β of eq. 5: element-wise maximum occupancy over robots.

    maps: (N, ...) occupancy probabilities of N robots in the ego frame. valid: (N, ...) bool,
    broadcastable to maps; False marks cells a map does not cover, which are ignored.
    Returns (...): the maximum over valid maps; 0 (free) where no map is valid.
    """
    maps = _as_float(maps)
    if maps.ndim == 0:
        raise ValueError("maps must have a leading robot dim (N, ...)")
    valid = _as_mask(valid, maps.shape, maps.device)
    # torch.where keeps whatever an invalid cell holds (NaN from warping) out of the output and
    # out of the gradient.
    fused = torch.where(valid, maps, torch.full_like(maps, -torch.inf)).amax(dim=0)
    return torch.where(valid.any(dim=0), fused, torch.zeros_like(fused))


def uncertainty_fusion(
    probs: Tensor | np.ndarray,
    unc: Tensor | np.ndarray,
    valid: Tensor | np.ndarray | None = None,
    eps: float = 1e-6,
) -> tuple[Tensor, Tensor]:
    """Uncertainty-weighted fusion of eq. 10 (occupancy) and eq. 11 (uncertainty).

    probs, unc: (N, ...) occupancy probabilities and normalised uncertainty maps of N robots in
    the ego frame. valid: (N, ...) bool, broadcastable; cells a neighbour's warped map does not
    cover carry no weight. With w = 1 / (unc + eps) on valid cells and 0 elsewhere:
    fused prob = Σ w·p / Σ w and fused uncertainty = 1 / Σ w, both (...). Cells no map covers
    get prob 0 and uncertainty 1 (unknown).
    """
    probs, unc = torch.broadcast_tensors(_as_float(probs), _as_float(unc))
    if probs.ndim == 0:
        raise ValueError("probs and unc must have a leading robot dim (N, ...)")
    valid = _as_mask(valid, probs.shape, probs.device)
    # Mask inputs before dividing: an uncovered cell may hold anything (NaN from warping), and
    # 0 * NaN would leak into both the sums and the gradients.
    p = torch.where(valid, probs, torch.zeros_like(probs))
    u = torch.where(valid, unc, torch.ones_like(unc))
    w = torch.where(valid, 1.0 / (u + eps), torch.zeros_like(u))
    w_sum = w.sum(dim=0)
    covered = w_sum > 0
    # A safe denominator keeps the gradient finite on uncovered cells (torch.where would
    # otherwise back-propagate 0 * inf = NaN through the unused branch).
    denom = torch.where(covered, w_sum, torch.ones_like(w_sum))
    fused_p = torch.where(covered, (w * p).sum(dim=0) / denom, torch.zeros_like(w_sum))
    fused_u = torch.where(covered, 1.0 / denom, torch.ones_like(w_sum))
    return fused_p, fused_u
