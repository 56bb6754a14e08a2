"""Cooperative OGM prediction on the SOGMP++ backbone: fusion of inputs, forecasts or features.

Modes (fusion, aggregate):

* (none, none): SOGMP++ on the robot's own window.
* (early, none): SOGMP++ on the early-fused window (eq. 3–4; the data layer fused the scans).
* (late, max | uncertainty): each robot forecasts from its own window (eq. 6–7), neighbours'
  forecasts, sent `delay` steps ago, are aligned in time, warped into the ego frame and fused
  with the ego forecast by the element-wise max (eq. 5, the paper's late fusion) or by inverse
  uncertainty (eq. 10–11, each robot's uncertainty being eq. 9 over its M samples).
* (early, max | uncertainty): as late, on every robot's early-fused window (CoopUQ).
* (middle, none): neighbours' ConvLSTM states are warped into the ego frame and merged into the
  ego state by a learned gate, then decoded; trained end to end.

Forecast-level fusion needs forecasts to share and middle fusion is its own aggregation, so
(none, max | uncertainty), (late, none) and (middle, max | uncertainty) are rejected.
The late modes train the backbone on the ego windows only (the neighbours' forecasts enter the
returned fused forecast without gradients in training mode).
Every mode runs on either backbone variant (`PredictorConfig.decoder`, `.static_map`): what is
fused (forecasts, or ConvLSTM states before decoding) is the same for both.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from coopuq.fusion import entropy, max_fusion, uncertainty_fusion
from coopuq.models.convlstm import LSTMState
from coopuq.models.sogmp import PredictorConfig, RolloutState, SOGMPPredictor
from coopuq.models.vae import vae_loss
from coopuq.models.warp import warp_to_ego
from coopuq.ogm import GRID_RESOLUTION

FUSIONS = ("none", "early", "late", "middle")
AGGREGATES = ("max", "uncertainty", "none")
SUPPORTED = {
    "none": ("none",),
    "early": ("none", "max", "uncertainty"),
    "late": ("max", "uncertainty"),
    "middle": ("none",),
}


def delay_indices(delay: Tensor, horizon: int) -> Tensor:
    """Which step of a forecast sent d steps ago serves each ego horizon step.

    A forecast made at t − d covers t − d + 1 … t − d + h, so ego step j (time t + 1 + j) uses
    its step j + d, or its last step h − 1 when j + d ≥ h. delay: (B,) → (B, h) int64.
    """
    steps = torch.arange(horizon, device=delay.device)
    return (steps + delay.long().reshape(-1, 1)).clamp(max=horizon - 1)


def align_in_time(maps: Tensor, delay: Tensor) -> Tensor:
    """Neighbours' forecasts (B, K, h, S, S) re-indexed to the ego horizon (same shape)."""
    b, k, h, s, _ = maps.shape
    idx = delay_indices(delay, h).reshape(b, 1, h, 1, 1).expand(b, k, h, s, s)
    return torch.gather(maps, 2, idx)


def scatter_rows(rows: Tensor, index: Tensor, total: int) -> Tensor:
    """Place rows (n, ...) at positions index (n,) of a zero tensor (total, ...)."""
    return rows.new_zeros((total, *rows.shape[1:])).index_copy(0, index, rows)


def valid_neighbours(batch: dict[str, Tensor], covered: Tensor) -> Tensor:
    """(B, K, S, S) bool: neighbour present and the ego cell inside its warped grid."""
    return covered & (batch["neighbor_mask"] > 0)[..., None, None]


def fuse_forecasts(
    ego_p: Tensor,
    nbr_p: Tensor,
    batch: dict[str, Tensor],
    aggregate: str,
    resolution: float = GRID_RESOLUTION,
    ego_u: Tensor | None = None,
    nbr_u: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """Fuse the ego forecast with the neighbours' received ones (eq. 5, or eq. 10–11).

    ego_p: (B, h, S, S); nbr_p: (B, K, h, S, S) in the neighbours' frames, sent
    batch["delay"] (B,) steps ago from the frames batch["neighbor_pose"] (B, K, 3);
    batch["neighbor_mask"] (B, K) marks who sent. aggregate is "max" or "uncertainty"; the
    latter also takes the eq. 9 maps ego_u, nbr_u (same shapes). Returns the fused occupancy
    and uncertainty, (B, h, S, S) each: eq. 11 for uncertainty fusion; for max fusion, whose
    messages carry no uncertainty, the normalised entropy of the fused map itself (eq. 8 per
    cell).
    """
    b, k, h = nbr_p.shape[:3]
    by_uncertainty = aggregate == "uncertainty"
    if by_uncertainty and (ego_u is None or nbr_u is None):
        raise ValueError("uncertainty fusion needs ego_u and nbr_u")
    delay = batch.get("delay", torch.zeros(b, dtype=torch.long, device=ego_p.device))
    probs, valid = ego_p.unsqueeze(0), None
    uncs = ego_u.unsqueeze(0) if by_uncertainty else None
    if k:
        maps = [align_in_time(nbr_p, delay)]
        if by_uncertainty:
            # Uncertainty travels as confidence 1 − u, so that taps off the neighbour's
            # grid read as unknown (u = 1), not as confidently free.
            maps.append(1.0 - align_in_time(nbr_u, delay))
        warped, covered = warp_to_ego(torch.cat(maps, 2), batch["neighbor_pose"], resolution)
        warped = warped.transpose(0, 1)  # (K, B, ·, S, S)
        probs = torch.cat([probs, warped[:, :, :h]])
        if by_uncertainty:
            uncs = torch.cat([uncs, 1.0 - warped[:, :, h:]])
        valid = torch.cat([torch.ones_like(covered[:, :1]), valid_neighbours(batch, covered)], 1)
        valid = valid.transpose(0, 1).unsqueeze(2)  # (1 + K, B, 1, S, S)
    if by_uncertainty:
        return uncertainty_fusion(probs, uncs, valid)
    pred = max_fusion(probs, valid)
    return pred, entropy(pred.unsqueeze(0))


class StateGate(nn.Module):
    """Middle fusion of ConvLSTM states: per neighbour k, gates (g_h, g_c) = σ(conv([h_ego,
    h_k])) and h = h_ego + Σ_k v_k · g_h ⊙ h_k, c = c_ego + Σ_k v_k · g_c ⊙ c_k, where v_k
    (mask · covered) drops absent neighbours and cells outside their warped grid."""

    def __init__(self, hidden: int, kernel: int = 3):
        super().__init__()
        self.conv = nn.Conv2d(2 * hidden, 2 * hidden, kernel, padding=kernel // 2)

    def forward(self, ego: LSTMState, nbr_h: Tensor, nbr_c: Tensor, valid: Tensor) -> LSTMState:
        """ego (B, C, S, S) each; nbr_h, nbr_c: (B, K, C, S, S) warped; valid (B, K, S, S)."""
        b, k, c, s, _ = nbr_h.shape
        ego_h = ego.h.unsqueeze(1).expand(b, k, c, s, s)
        pair = torch.cat([ego_h, nbr_h], dim=2).reshape(b * k, 2 * c, s, s)
        g_h, g_c = torch.sigmoid(self.conv(pair)).reshape(b, k, 2 * c, s, s).chunk(2, dim=2)
        v = valid.unsqueeze(2).to(nbr_h.dtype)
        return LSTMState(ego.h + (v * g_h * nbr_h).sum(1), ego.c + (v * g_c * nbr_c).sum(1))


class CooperativePredictor(nn.Module):
    """One predictor for every cooperation mode (see the module docstring).

    forward(batch, samples=M) → `pred` (B, h, S, S) fused occupancy, `uncertainty` (B, h, S, S)
    (eq. 9 of the ego's M samples in single-forecast modes, eq. 11 with aggregate=uncertainty,
    eq. 8 of the fused map with aggregate=max; see `fuse`) and, when batch["future"] is given,
    `loss`, `bce`, `kl` of the trained forecast (the ego's own for late, the fused one for
    middle).
    batch: the keys of `coopuq.data.windows.WindowDataset`.
    """

    def __init__(
        self,
        cfg: PredictorConfig,
        fusion: str = "none",
        aggregate: str = "none",
        resolution: float = GRID_RESOLUTION,
    ):
        super().__init__()
        if fusion not in FUSIONS or aggregate not in AGGREGATES:
            raise ValueError(
                f"fusion in {FUSIONS} and aggregate in {AGGREGATES}, got {fusion!r}, {aggregate!r}"
            )
        if aggregate not in SUPPORTED[fusion]:
            raise ValueError(
                f"fusion={fusion!r} takes aggregate in {SUPPORTED[fusion]}, got {aggregate!r}"
            )
        self.cfg, self.fusion, self.aggregate, self.resolution = cfg, fusion, aggregate, resolution
        self.backbone = SOGMPPredictor(cfg)
        self.gate = StateGate(cfg.hidden, cfg.kernel) if fusion == "middle" else None

    @property
    def shares_forecasts(self) -> bool:
        return self.aggregate != "none"

    def forward(self, batch: dict[str, Tensor], samples: int = 1) -> dict[str, Tensor]:
        if self.fusion == "middle":
            return self._middle(batch, samples)
        if self.shares_forecasts:
            return self._late(batch, samples)
        out = self.backbone(batch["past"], batch.get("future"), samples)
        return self._result(out["pred"], entropy(out["samples"]), out)

    def messages(self, batch: dict[str, Tensor], samples: int = 1) -> dict[str, Tensor]:
        """What each robot sends for its window (the ego of each batch row).

        early / none without forecast sharing: {} (scans go through the data layer); forecast
        sharing: `forecast` (B, h, S, S), plus `uncertainty` (B, h, S, S) when
        aggregate=uncertainty; middle: the ConvLSTM state `hidden`, `cell` (B, C, S, S).
        """
        if self.fusion == "middle":
            state = self.backbone.encode(batch["past"])
            return {"hidden": state.lstm.h, "cell": state.lstm.c}
        if not self.shares_forecasts:
            return {}
        out = self.backbone(batch["past"], samples=samples)
        msg = {"forecast": out["pred"]}
        if self.aggregate == "uncertainty":
            msg["uncertainty"] = entropy(out["samples"])
        return msg

    @staticmethod
    def _result(pred: Tensor, unc: Tensor, out: dict[str, Tensor]) -> dict[str, Tensor]:
        result = {"pred": pred, "uncertainty": unc}
        result.update({key: out[key] for key in ("loss", "bce", "kl") if key in out})
        return result

    @staticmethod
    def _neighbours(batch: dict[str, Tensor]) -> tuple[Tensor, Tensor, int]:
        """The present neighbours' windows (n, τ, S, S), their flat slots (n,), and B·K."""
        if "neighbor_past" not in batch:
            raise ValueError("this mode needs the neighbours' windows (batch['neighbor_past'])")
        past = batch["neighbor_past"]
        flat = past.reshape(-1, *past.shape[2:])
        index = torch.nonzero(batch["neighbor_mask"].reshape(-1) > 0).squeeze(1)
        return flat[index], index, flat.shape[0]

    def fuse(
        self,
        ego_p: Tensor,
        nbr_p: Tensor,
        batch: dict[str, Tensor],
        ego_u: Tensor | None = None,
        nbr_u: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]:
        """`fuse_forecasts` with this model's aggregate and grid resolution."""
        return fuse_forecasts(ego_p, nbr_p, batch, self.aggregate, self.resolution, ego_u, nbr_u)

    def _late(self, batch: dict[str, Tensor], samples: int) -> dict[str, Tensor]:
        past, future = batch["past"], batch.get("future")
        b, k = batch["neighbor_mask"].shape
        nbr_past, index, total = self._neighbours(batch)
        if self.training:
            ego = self.backbone(past, future, samples)
            nbr = ego["samples"].new_zeros((samples, 0, *ego["samples"].shape[2:]))
            if len(index):
                with torch.no_grad():
                    nbr = self.backbone(nbr_past, samples=samples)["samples"]
        else:
            joint = self.backbone(torch.cat([past, nbr_past]), samples=samples)
            ego = {key: joint[key][:, :b] for key in ("samples", "logits", "step_kl")}
            if future is not None:
                ego.update(vae_loss(ego["logits"], ego["step_kl"], future, self.cfg.kl_weight))
            nbr = joint["samples"][:, b:]
        h, s = nbr.shape[2], nbr.shape[-1]
        nbr_p = scatter_rows(nbr.mean(0), index, total).reshape(b, k, h, s, s)
        ego_u = nbr_u = None
        if self.aggregate == "uncertainty":
            ego_u = entropy(ego["samples"])
            nbr_u = scatter_rows(entropy(nbr), index, total).reshape(b, k, h, s, s)
        pred, unc = self.fuse(ego["samples"].mean(0), nbr_p, batch, ego_u, nbr_u)
        return self._result(pred, unc, ego)

    def _middle(self, batch: dict[str, Tensor], samples: int) -> dict[str, Tensor]:
        past = batch["past"]
        b, k = batch["neighbor_mask"].shape
        nbr_past, index, total = self._neighbours(batch)
        state = self.backbone.encode(torch.cat([past, nbr_past]))
        ego = LSTMState(state.lstm.h[:b], state.lstm.c[:b])
        if len(index) and k:
            c, s = ego.h.shape[1], ego.h.shape[-1]
            feats = torch.cat([state.lstm.h[b:], state.lstm.c[b:]], dim=1)
            feats = scatter_rows(feats, index, total).reshape(b, k, 2 * c, s, s)
            warped, covered = warp_to_ego(feats, batch["neighbor_pose"], self.resolution)
            valid = valid_neighbours(batch, covered)
            ego = self.gate(ego, warped[:, :, :c], warped[:, :, c:], valid)
        fused = RolloutState(ego, state.static[:b])
        out = self.backbone.predict(fused, batch.get("future"), samples)
        return self._result(out["pred"], entropy(out["samples"]), out)
