"""Persistence: the last observed grid held over the horizon, the baseline of video prediction.

No learning: a trained predictor that does not beat it has learned nothing about motion. It
takes the batches of `coopuq.data.windows.WindowDataset` and answers like
`CooperativePredictor` (`forward(batch, samples) → {"pred", "uncertainty"}`, `messages`), so
evaluation treats it as one more model. Modes:

* (none, none) and (early, none): the ego's last past frame (own or early-fused), held.
* (late, max) and (early, max): the element-wise max (eq. 5) of the ego's last frame and each
  valid neighbour's last frame, warped into the ego frame by the very fusion late fusion uses
  (`coopuq.models.cooperative.fuse_forecasts`: neighbour mask, delay, coverage), held.

A held forecast carries no spread over samples, so uncertainty fusion and middle fusion (no
states to share) have no persistence counterpart and are refused. `uncertainty` is the
normalised entropy of the held map (eq. 8 per cell), as for max fusion; `samples` is accepted
for the common interface and changes nothing.
"""

from __future__ import annotations

from torch import Tensor, nn

from coopuq.fusion import entropy
from coopuq.models.cooperative import fuse_forecasts
from coopuq.ogm import GRID_RESOLUTION

PERSISTENCE_MODES = {"none": ("none",), "early": ("none", "max"), "late": ("max",)}


def held_last_frame(past: Tensor, horizon: int) -> Tensor:
    """The last past frame repeated over the horizon: past (B, τ, S, S) → (B, h, S, S)."""
    last = past[:, -1:]
    return last.expand(-1, horizon, -1, -1).contiguous()


class PersistencePredictor(nn.Module):
    """The persistence forecast for one cooperation mode (see the module docstring).

    horizon: h, the number of steps forecast when the batch brings no `future` (with labels,
    their length is used).
    """

    def __init__(
        self,
        horizon: int = 5,
        fusion: str = "none",
        aggregate: str = "none",
        resolution: float = GRID_RESOLUTION,
    ):
        super().__init__()
        if fusion not in PERSISTENCE_MODES or aggregate not in PERSISTENCE_MODES[fusion]:
            modes = ", ".join(f"{f}/{a}" for f, aggs in PERSISTENCE_MODES.items() for a in aggs)
            raise ValueError(
                f"persistence supports fusion/aggregate {modes}, got {fusion}/{aggregate}"
            )
        if not isinstance(horizon, int) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        self.horizon, self.fusion, self.aggregate = horizon, fusion, aggregate
        self.resolution = resolution

    @property
    def shares_forecasts(self) -> bool:
        return self.aggregate != "none"

    def _horizon(self, batch: dict[str, Tensor]) -> int:
        future = batch.get("future")
        return future.shape[1] if future is not None else self.horizon

    def forward(self, batch: dict[str, Tensor], samples: int = 1) -> dict[str, Tensor]:
        if samples < 1:
            raise ValueError(f"samples must be >= 1, got {samples}")
        horizon = self._horizon(batch)
        if not self.shares_forecasts:
            pred = held_last_frame(batch["past"], horizon)
            return {"pred": pred, "uncertainty": entropy(pred.unsqueeze(0))}
        if "neighbor_past" not in batch:
            raise ValueError("this mode needs the neighbours' windows (batch['neighbor_past'])")
        # Each map is constant over the horizon, so fusing one frame and holding it is the same
        # as fusing the held forecasts step by step (the delay alignment picks equal frames).
        ego = batch["past"][:, -1:]
        nbr = batch["neighbor_past"][:, :, -1:]
        fused, _ = fuse_forecasts(ego, nbr, batch, "max", self.resolution)
        pred = held_last_frame(fused, horizon)
        return {"pred": pred, "uncertainty": entropy(pred.unsqueeze(0))}

    def messages(self, batch: dict[str, Tensor], samples: int = 1) -> dict[str, Tensor]:
        """What each robot sends: its held last frame as `forecast` (B, h, S, S) when forecasts
        are shared, else {} (early fusion's scans go through the data layer)."""
        if not self.shares_forecasts:
            return {}
        return {"forecast": held_last_frame(batch["past"], self._horizon(batch))}
