"""The static-map channel of the SOGMP++ backbone: what of the τ past grids stays put.

The past grids are already ego-aligned (all in the ego frame at t, docs/conventions.md), so
static structure is where they agree. Two definitions (`PredictorConfig.static_map`):

* `mean`: the mean of the τ grids, a soft map; it goes to the ConvLSTM with every frame and
  to the latent encoder.
* `log_odds`, as the authors' SOGMP++ code builds it: a binary occupancy-grid-mapping estimate.
  Every cell of every frame updates a log-odds sum from the prior p = 0.5: a hit (value 1)
  adds logit(0.7), a cell without a hit (value 0) adds logit(0.3); the sum is turned back into
  a probability and thresholded at 0.8 (1 where p ≥ 0.8, else 0). It goes to the latent
  encoder only. "Free" is every cell without a hit, not only the cells a beam traversed: the
  authors' grids, like ours, hold hits only. Values other than exactly 0 or 1 (never produced
  by rasterised scans) leave a cell at the prior, as in their code.

With τ = 5 a cell needs 4 hits (log-odds 3·logit(0.7) = 2.54, p = 0.93) to become static;
3 hits give logit(0.7) = 0.85, p = 0.7 < 0.8.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

P_PRIOR = 0.5  # prior occupancy of every cell
P_FREE = 0.3  # inverse sensor model: a cell without a hit in a frame
P_OCC = 0.7  # inverse sensor model: a cell with a hit in a frame
STATIC_THRESHOLD = 0.8  # occupancy probability from which a cell is static

STATIC_MAPS = ("mean", "log_odds")


def logit(p: float) -> float:
    """log(p / (1 − p)), the log-odds of a probability in (0, 1)."""
    return math.log(p / (1.0 - p))


def mean_static_map(past: Tensor) -> Tensor:
    """The mean of the aligned past grids: past (B, τ, S, S) → (B, 1, S, S) in [0, 1]."""
    return past.mean(dim=1, keepdim=True)


def accumulated_log_odds(past: Tensor) -> Tensor:
    """Log-odds occupancy after the τ aligned past grids: past (B, τ, S, S) → (B, S, S).

    l = τ·logit(P_PRIOR) + Σ_t [hit_t · logit(P_OCC) + free_t · logit(P_FREE)], with hit_t the
    cells equal to 1 and free_t those equal to 0 in frame t (the authors start each frame's
    map at the prior before summing the frames, hence τ priors; logit(0.5) = 0).
    """
    hits = (past == 1).sum(dim=1).to(past.dtype)
    frees = (past == 0).sum(dim=1).to(past.dtype)
    prior = past.shape[1] * logit(P_PRIOR)
    return prior + hits * logit(P_OCC) + frees * logit(P_FREE)


def log_odds_static_map(past: Tensor) -> Tensor:
    """The authors' binary static map: past (B, τ, S, S) → (B, 1, S, S) in {0, 1}.

    1 where the occupancy probability σ(l) of `accumulated_log_odds` is ≥ STATIC_THRESHOLD.
    """
    prob = torch.sigmoid(accumulated_log_odds(past))
    return (prob >= STATIC_THRESHOLD).to(past.dtype).unsqueeze(1)


def static_map(past: Tensor, kind: str = "mean") -> Tensor:
    """The static-map channel of `kind` (one of STATIC_MAPS): (B, τ, S, S) → (B, 1, S, S)."""
    if kind == "mean":
        return mean_static_map(past)
    if kind == "log_odds":
        return log_odds_static_map(past)
    raise ValueError(f"static map must be {' or '.join(STATIC_MAPS)}, got {kind!r}")
