"""SOGMP++ backbone (Xie et al., 2023): ConvLSTM encoder + convolutional VAE, multi-step.

Per window the predictor sees τ ego-aligned occupancy grids (B, τ, S, S) and forecasts h grids.
A static map of the past (`coopuq.models.static_maps`, `PredictorConfig.static_map`) goes to
the latent encoder beside the ConvLSTM state; with `static_map="mean"` (the mean of the past
grids) it also enters every ConvLSTM step as a second channel, with `"log_odds"` (the authors'
binary log-odds map) the ConvLSTM sees the grids alone, as in their code. After the τ past
grids the encoder turns [h_t, static] into a spatial Gaussian latent q(z | history)
(2 × S/4 × S/4 at paper widths), and `PredictorConfig.decoder` says how the h future grids
come out of it:

* `autoregressive`: each horizon step draws z, decodes the next grid and feeds that forecast
  back through one more ConvLSTM step: τ + h − 1 ConvLSTM calls and h latents per rollout,
  the history never re-encoded.
* `direct` (the authors' multi-step SOGMP++): one draw z decodes all h grids at once, the
  decoder's last convolution emitting h channels; τ ConvLSTM calls, one encoder and one
  decoder pass, nothing fed back.

z is drawn from q(z | history) in training and at test time alike (as in SOGMP++), so M draws
from one encoded history give M samples of the future (eq. 2): M rollouts each fed back on its
own, or M latents each decoded once. Their spread is the uncertainty of eq. 9. The loss
(`coopuq.models.vae.vae_loss`) is BCE summed over the cells + kl_weight · KL(q ‖ N(0, I))
summed over the latent dims, per horizon step, averaged over samples and batch: the
autoregressive rollout pays the KL of each step's own latent, direct decoding pays its one
latent's KL once per forecast, that is KL / h per step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor, nn

from coopuq import checks, limits
from coopuq.models.convlstm import ConvLSTMCell, LSTMState
from coopuq.models.static_maps import STATIC_MAPS, static_map
from coopuq.models.vae import (
    LatentDecoder,
    LatentEncoder,
    kl_standard_normal,
    reparameterize,
    vae_loss,
)

DECODERS = ("autoregressive", "direct")
# What a model.json written before `decoder` and `static_map` existed was trained as; fixed
# here so that changing the defaults never changes how an old checkpoint is read.
SAVED_BEFORE_VARIANTS = {"decoder": "autoregressive", "static_map": "mean"}


@dataclass(frozen=True)
class PredictorConfig:
    """Widths of the backbone and its variants. Decoder widths mirror the encoder's
    (enc2 → enc1 → enc1)."""

    hidden: int = 32  # ConvLSTM channels
    kernel: int = 3  # ConvLSTM kernel
    enc1: int = 64  # first 4×4 stride-2 convolution
    enc2: int = 128  # second 4×4 stride-2 convolution
    res_hidden: int = 64  # bottleneck of the residual blocks
    res_layers: int = 2  # residual blocks in the encoder and in the decoder
    latent: int = 2  # latent channels, on an (S/4, S/4) grid
    kl_weight: float = 0.01
    past: int = 5  # τ (the model takes any τ; for callers and data)
    future: int = 5  # h
    size: int = 64  # S
    decoder: str = "autoregressive"  # or "direct": one latent decodes all h grids
    static_map: str = "mean"  # or "log_odds": the authors' binary map, encoder only

    def __post_init__(self):
        checks.integer("predictor.size", self.size, 4, limits.GRID)
        if self.size % 4:
            raise ValueError(f"size must be a multiple of 4 (two stride-2 stages), got {self.size}")
        for name in ("hidden", "enc1", "enc2", "res_hidden", "latent"):
            checks.integer(f"predictor.{name}", getattr(self, name), 1, limits.WIDTH)
        checks.integer("predictor.kernel", self.kernel, 1, limits.KERNEL)
        if self.kernel % 2 == 0:
            raise ValueError(f"predictor.kernel must be odd (same-size grids), got {self.kernel}")
        checks.integer("predictor.res_layers", self.res_layers, 0, limits.LAYERS)
        for name in ("past", "future"):
            checks.integer(f"predictor.{name}", getattr(self, name), 1, limits.FRAMES)
        checks.number("predictor.kl_weight", self.kl_weight, maximum=1e6)
        checks.choice("predictor.decoder", self.decoder, DECODERS)
        checks.choice("predictor.static_map", self.static_map, STATIC_MAPS)

    @property
    def static_in_convlstm(self) -> bool:
        """Whether every ConvLSTM step also takes the static map (`mean` only)."""
        return self.static_map == "mean"

    @classmethod
    def paper(cls, **overrides) -> PredictorConfig:
        """The SOGMP++ widths: ConvLSTM 32, encoder 64/128, latent 2 × 16 × 16 (~0.73 M)."""
        return cls(**overrides)

    @classmethod
    def demo(cls, **overrides) -> PredictorConfig:
        """Laptop widths (~47 k parameters), same latent size."""
        return cls(**{"hidden": 8, "enc1": 16, "enc2": 32, "res_hidden": 16, **overrides})

    @classmethod
    def smoke(cls, **overrides) -> PredictorConfig:
        """Test widths (~10 k parameters)."""
        base = {"hidden": 4, "enc1": 8, "enc2": 16, "res_hidden": 8, "res_layers": 1}
        return cls(**{**base, **overrides})


def with_variant_defaults(saved: dict) -> dict:
    """A saved predictor config (dict) with the variant fields an older save lacks filled in
    as it was trained (`SAVED_BEFORE_VARIANTS`)."""
    return {**SAVED_BEFORE_VARIANTS, **saved}


class RolloutState(NamedTuple):
    """What a rollout carries: the ConvLSTM state and the static map (B, 1, S, S)."""

    lstm: LSTMState
    static: Tensor

    def repeat(self, m: int) -> RolloutState:
        """M copies of the batch, sample-major (row m·B + b)."""
        return RolloutState(self.lstm.repeat(m), self.static.repeat(m, 1, 1, 1))


class SOGMPPredictor(nn.Module):
    """SOGMP++ with a stateful autoregressive rollout or direct decoding (module docstring).

    forward(past (B, τ, S, S), future (B, h, S, S) | None, samples=M) → dict with `pred`
    (B, h, S, S) the mean of the M sampled forecasts, `samples` (M, B, h, S, S), their
    `logits`, `step_kl` (M, B, L) the KL of each drawn latent (L = h autoregressive, 1 direct)
    and with `future`: `loss`, `bce`, `kl` (scalars, see `coopuq.models.vae.vae_loss`).
    `teacher_forcing=True` (autoregressive only) feeds the labels back instead of the model's
    own forecasts.
    """

    def __init__(self, cfg: PredictorConfig = PredictorConfig()):
        super().__init__()
        self.cfg = cfg
        grid_channels = 2 if cfg.static_in_convlstm else 1
        self.convlstm = ConvLSTMCell(grid_channels, cfg.hidden, cfg.kernel)
        self.encoder = LatentEncoder(cfg.hidden + 1, cfg)  # [h_t, static map]
        out_channels = cfg.future if cfg.decoder == "direct" else 1
        self.decoder = LatentDecoder(cfg, out_channels)

    def step(self, state: RolloutState, grid: Tensor) -> RolloutState:
        """One ConvLSTM step on grid (B, S, S)."""
        x = grid.unsqueeze(1)
        if self.cfg.static_in_convlstm:
            x = torch.cat([x, state.static], dim=1)
        return RolloutState(self.convlstm(x, state.lstm), state.static)

    def encode(self, past: Tensor) -> RolloutState:
        """The state after the τ past grids (B, τ, S, S): τ ConvLSTM steps."""
        static = static_map(past, self.cfg.static_map)
        state = RolloutState(self.convlstm.initial_state(static), static)
        for k in range(past.shape[1]):
            state = self.step(state, past[:, k])
        return state

    def latent(self, state: RolloutState) -> tuple[Tensor, Tensor]:
        """q(z | history) of the state: μ, log σ², each (B, latent, S/4, S/4)."""
        return self.encoder(torch.cat([state.lstm.h, state.static], dim=1))

    def decode_step(self, state: RolloutState) -> tuple[Tensor, Tensor]:
        """The next grid from the state: logits (B, S, S), KL of the drawn latent (B,)."""
        mu, logvar = self.latent(state)
        logits = self.decoder(reparameterize(mu, logvar))
        return logits[:, 0], kl_standard_normal(mu, logvar)

    def rollout(
        self,
        state: RolloutState,
        horizon: int,
        future: Tensor | None = None,
        teacher_forcing: bool = False,
    ) -> tuple[Tensor, Tensor]:
        """h autoregressive steps from the encoded past: logits (B, h, S, S) and KL (B, h).

        Each forecast (or, with teacher forcing, the label future[:, j]) is fed back through
        one ConvLSTM step; the last forecast needs none.
        """
        if teacher_forcing and future is None:
            raise ValueError("teacher forcing needs `future`")
        logits, kls = [], []
        for j in range(horizon):
            if j:
                fed = future[:, j - 1] if teacher_forcing else torch.sigmoid(logits[-1])
                state = self.step(state, fed)
            step_logits, kl = self.decode_step(state)
            logits.append(step_logits)
            kls.append(kl)
        return torch.stack(logits, dim=1), torch.stack(kls, dim=1)

    def decode_direct(self, state: RolloutState, samples: int) -> tuple[Tensor, Tensor]:
        """M latent draws from the encoded past (B rows), each decoded into all h grids at once.

        Returns logits (M·B, h, S, S) and the KL of each draw's latent (M·B, 1), sample-major.
        The encoder runs once: q(z | history) is the same for the M draws.
        """
        mu, logvar = self.latent(state)
        kl = kl_standard_normal(mu, logvar).repeat(samples)
        z = reparameterize(mu.repeat(samples, 1, 1, 1), logvar.repeat(samples, 1, 1, 1))
        return self.decoder(z), kl.unsqueeze(1)

    def _sampled_logits(
        self, state: RolloutState, future: Tensor | None, samples: int, teacher_forcing: bool
    ) -> tuple[Tensor, Tensor]:
        """(M·B, h, S, S) logits and (M·B, L) latent KLs of M sampled forecasts."""
        if self.cfg.decoder == "direct":
            if teacher_forcing:
                raise ValueError("teacher forcing needs decoder='autoregressive'")
            if future is not None and future.shape[1] != self.cfg.future:
                raise ValueError(
                    f"decoder='direct' forecasts future={self.cfg.future} steps, "
                    f"got labels for {future.shape[1]}"
                )
            return self.decode_direct(state, samples)
        horizon = future.shape[1] if future is not None else self.cfg.future
        tiled = future.repeat(samples, 1, 1, 1) if future is not None else None
        return self.rollout(state.repeat(samples), horizon, tiled, teacher_forcing)

    def predict(
        self,
        state: RolloutState,
        future: Tensor | None = None,
        samples: int = 1,
        teacher_forcing: bool = False,
    ) -> dict[str, Tensor]:
        """M sampled forecasts from an encoded state (B rows) → the dict of `forward`."""
        if samples < 1:
            raise ValueError(f"samples must be >= 1, got {samples}")
        b = state.static.shape[0]
        logits, kl = self._sampled_logits(state, future, samples, teacher_forcing)
        logits = logits.unflatten(0, (samples, b))
        probs = torch.sigmoid(logits)
        out = {"pred": probs.mean(dim=0), "samples": probs, "logits": logits}
        out["step_kl"] = kl.unflatten(0, (samples, b))
        if future is not None:
            out.update(vae_loss(logits, out["step_kl"], future, self.cfg.kl_weight))
        return out

    def forward(
        self,
        past: Tensor,
        future: Tensor | None = None,
        samples: int = 1,
        teacher_forcing: bool = False,
    ) -> dict[str, Tensor]:
        return self.predict(self.encode(past), future, samples, teacher_forcing)
