"""The cost of eq. 12 over a robot's fused forecast and uncertainty maps.

    C_i = Δt · [ max_{k ≤ h, d(x,y) ≤ R_safe} λ_occ · I(o_k(x,y) > φ_occ) · w(d)
               + max_{k ≤ h, d(x,y) ≤ R_risk} λ_unc · I(e_k(x,y) > φ_unc) · w(d) ]

o_k, e_k: the h fused forecasts and uncertainty maps (grids in the ego frame,
docs/conventions.md); d: the distance of a cell's centre from the grid centre (the robot).
The paper prints w(d) = d, which makes a far cell cost more than a near one; the authors'
code uses w(d) = R − d (closer costs more, R the term's radius) and one minimum distance over
the forecast and the uncertainty together (authors_code_facts.md, "Cost"). `weighting`
picks: "paper" or "authors". The paper writes Δt before the first max only; its text says the
final cost is scaled by Δt, so both terms are.

Bound: a term is at most λ·Δt·R, so with the authors' constants (λ = 2, R = 0.4 m) at our
Δt = 0.1 s each term is at most 2·0.1·0.4 = 0.08 per step (0.16 both together), under either
weighting.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import torch

from coopuq import checks, limits
from coopuq.grid import GRID_RESOLUTION

WEIGHTINGS = ("paper", "authors")
_NUMPY_DTYPES = (torch.float16, torch.float32, torch.float64)  # CPU tensors numpy can view


@dataclass(frozen=True)
class CostConfig:
    """The constants of eq. 12 (the `cost` options). The paper prints none of the values."""

    # w(d): "paper" (the printed d(x, y)) or "authors" (R − d, their code's max(0, R − d_min))
    weighting: str = "paper"
    lambda_occ: float = 2.0  # λ_occ, discomfort factor of the safety term (authors' code: 2)
    lambda_unc: float = 2.0  # λ_unc, of the risk term (authors' code: the same λ = 2)
    phi_occ: float = 0.5  # φ_occ, occupancy threshold (authors' code: cells above 0.5)
    phi_unc: float = 0.5  # φ_unc, uncertainty threshold (authors' code: the same 0.5)
    safety_radius: float = 0.4  # m, R of the safety term (authors' code: R = 0.4 m)
    risk_radius: float = 0.4  # m, R of the risk term (authors' code: the same disk)
    dt: float = 0.1  # s, Δt: EnvConfig.dt (the authors' Unity step: 0.2 s)

    def __post_init__(self):
        checks.choice("weighting", self.weighting, WEIGHTINGS)
        for name in ("lambda_occ", "lambda_unc"):
            checks.number(name, getattr(self, name), maximum=limits.REWARD)
        for name in ("phi_occ", "phi_unc"):
            if checks.number(name, getattr(self, name)) >= 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {getattr(self, name)!r}")
        for name in ("safety_radius", "risk_radius"):
            checks.number(name, getattr(self, name), strict=True, maximum=limits.LENGTH)
        checks.number("dt", self.dt, strict=True, maximum=limits.DT)


@functools.lru_cache(maxsize=64)
def distance_weights(
    size: int, resolution: float, radius: float, weighting: str
) -> tuple[slice, np.ndarray]:
    """The square of cells around the grid centre that a disk of `radius` can reach (a slice
    for rows and columns alike) and w(d) on it (float64, read-only): d or R − d inside the
    disk (d ≤ R), 0 outside. Cached per (size, resolution, radius, weighting)."""
    reach = math.ceil(round(radius / resolution, 9))
    lo, hi = max(size // 2 - reach, 0), min(size - size // 2 + reach, size)
    centres = (np.arange(lo, hi) - (size - 1) / 2.0) * resolution
    distance = np.hypot(centres[None, :], centres[:, None])
    weight = distance if weighting == "paper" else radius - distance
    weights = np.where(distance <= radius, weight, 0.0)
    weights.setflags(write=False)
    return slice(lo, hi), weights


@functools.lru_cache(maxsize=64)
def _torch_weights(size, resolution, radius, weighting, dtype, device) -> torch.Tensor:
    _, weights = distance_weights(size, resolution, radius, weighting)
    return torch.tensor(weights, dtype=dtype, device=device)


def _term(maps, lam: float, phi: float, radius: float, weighting: str, resolution: float):
    """max over the horizon and the disk of λ·I(map > φ)·w(d), as (B,) numpy or torch.

    w does not depend on the horizon step, so the maximum over the horizon is taken first on
    the maps (max_k I(o_k > φ) = I(max_k o_k > φ)), which leaves one S' × S' window a robot.
    """
    size = maps.shape[-1]
    window, weights = distance_weights(size, float(resolution), float(radius), weighting)
    if isinstance(maps, np.ndarray):
        nearest = maps[..., window, window].max(axis=1)
        scored = (nearest > phi) * weights.astype(nearest.dtype, copy=False)
        return lam * scored.max(axis=(-2, -1))
    w = _torch_weights(size, float(resolution), float(radius), weighting, maps.dtype, maps.device)
    nearest = maps[..., window, window].amax(dim=1)
    return lam * ((nearest > phi) * w).flatten(1).amax(dim=1)


def _check_maps(pred, unc) -> None:
    shape = tuple(pred.shape)
    if len(shape) != 4 or shape[-1] != shape[-2] or min(shape[1:]) < 1:
        raise ValueError(f"pred must have shape (B, h, S, S), got {shape}")
    floating = (
        pred.dtype.is_floating_point
        if isinstance(pred, torch.Tensor)
        else (isinstance(pred, np.ndarray) and np.issubdtype(pred.dtype, np.floating))
    )
    if not floating:
        raise ValueError(f"pred must be a float tensor or array, got {type(pred).__name__}")
    if unc is not None and (type(unc) is not type(pred) or tuple(unc.shape) != shape):
        raise ValueError(
            f"unc must be a {type(pred).__name__} of pred's shape {shape}, "
            f"got a {type(unc).__name__} of shape {tuple(getattr(unc, 'shape', ()))}"
        )


def prediction_cost(pred, unc, cfg: CostConfig, resolution: float = GRID_RESOLUTION):
    """Eq. 12 for a batch of robots: (B,) costs per step, in pred's type and float dtype.

    pred: (B, h, S, S) fused occupancy forecasts in [0, 1]; unc: (B, h, S, S) fused (or own)
    uncertainty maps in [0, 1] (coopuq.fusion), or None for no risk term. Torch tensors (any
    device) or numpy arrays, both of one kind. The weights over the disk are computed once per
    (S, resolution, radius, weighting) and only the square around the centre that the disk
    reaches is read (8 × 8 cells of 64 × 64 for R = 0.4 m). CPU tensors go through numpy
    (zero-copy), whose per-call overhead on arrays this small is a fraction of torch's.
    """
    _check_maps(pred, unc)
    if isinstance(pred, torch.Tensor) and pred.device.type == "cpu" and pred.dtype in _NUMPY_DTYPES:
        as_numpy = None if unc is None else unc.detach().numpy()
        return torch.from_numpy(prediction_cost(pred.detach().numpy(), as_numpy, cfg, resolution))
    cost = _term(pred, cfg.lambda_occ, cfg.phi_occ, cfg.safety_radius, cfg.weighting, resolution)
    if unc is not None:
        cost = cost + _term(
            unc, cfg.lambda_unc, cfg.phi_unc, cfg.risk_radius, cfg.weighting, resolution
        )
    return cfg.dt * cost
