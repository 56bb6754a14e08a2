"""Warping grids from neighbours' frames into the ego frame, in torch (Γ of eq. 4 on maps).

The torch counterpart of `coopuq.ogm.warp_grid(..., order=1)` for batches of maps inside a
model: `grid[r, c]` covers x ∈ [(c − S/2)·res, …) and y ∈ [(r − S/2)·res, …)
(docs/conventions.md), so with `align_corners=False` the normalised sampling coordinate of a
point is simply its metric coordinate divided by the half extent S·res/2 (x along columns, y
along rows). Each ego cell
centre is moved into the neighbour frame and the neighbour's map sampled there bilinearly
between cell centres, taps off the grid counting as 0; cells whose centre falls outside the
neighbour's grid are not covered and hold 0.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from coopuq.ogm import GRID_RESOLUTION


def ego_to_source_affine(rel_pose: Tensor, half_extent: float) -> Tensor:
    """Γ⁻¹ in normalised grid coordinates: rel_pose (N, 3) → theta (N, 2, 3).

    rel_pose = (x, y, θ) of the source (neighbour) frame in the ego frame, metres and radians.
    An ego point p maps to Rᵀ(θ)(p − t) in the source frame; dividing both sides by the half
    extent gives the affine map `F.affine_grid` expects (ego normalised → source normalised).
    """
    x, y, th = rel_pose.unbind(-1)
    c, s = torch.cos(th), torch.sin(th)
    tx, ty = x / half_extent, y / half_extent
    row0 = torch.stack([c, s, -(c * tx + s * ty)], dim=-1)
    row1 = torch.stack([-s, c, s * tx - c * ty], dim=-1)
    return torch.stack([row0, row1], dim=-2)


def warp_to_ego(
    grids: Tensor, rel_pose: Tensor, resolution: float = GRID_RESOLUTION
) -> tuple[Tensor, Tensor]:
    """Bring neighbours' maps into the ego frame (bilinear, zero padding).

    grids: (B, K, C, S, S), each neighbour's C maps in its own frame; rel_pose: (B, K, 3) each
    neighbour frame as (x, y, θ) in the ego frame. Returns warped (B, K, C, S, S) and covered
    (B, K, S, S) bool (the ego cell centre lies inside the neighbour's grid; warped is 0
    elsewhere). Differentiable in the grids; agrees with `coopuq.ogm.warp_grid(grid,
    src_pose=rel_pose, dst_pose=(0, 0, 0), order=1)`.
    """
    if grids.ndim != 5 or grids.shape[-1] != grids.shape[-2]:
        raise ValueError(f"grids must have shape (B, K, C, S, S), got {tuple(grids.shape)}")
    b, k, c, size, _ = grids.shape
    if rel_pose.shape != (b, k, 3):
        raise ValueError(f"rel_pose must have shape {(b, k, 3)}, got {tuple(rel_pose.shape)}")
    flat = grids.reshape(b * k, c, size, size)
    # float64 coordinates: the covered test must match the numpy reference at cell borders.
    theta = ego_to_source_affine(rel_pose.reshape(b * k, 3).double(), size * resolution / 2)
    coords = F.affine_grid(theta, [b * k, c, size, size], align_corners=False)
    covered = ((coords >= -1.0) & (coords < 1.0)).all(dim=-1)
    # grid_sample's zero padding still blends the half cell beyond the border; uncovered
    # cells are zeroed to match the reference.
    warped = F.grid_sample(flat, coords.to(flat.dtype), align_corners=False)
    warped = warped * covered.unsqueeze(1).to(flat.dtype)
    return warped.reshape(b, k, c, size, size), covered.reshape(b, k, size, size)
