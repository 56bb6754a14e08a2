"""SOGMP++ backbone (Xie et al., 2023): ConvLSTM encoder + convolutional VAE, multi-step.

Per window the predictor sees τ ego-aligned occupancy grids (B, τ, S, S) and forecasts h grids.
Each ConvLSTM step takes the grid plus a static-map channel, the mean of the τ aligned past
grids (ego motion is compensated, so static structure is where the past agrees). After the
past, each horizon step encodes [h_t, static] into a spatial Gaussian latent (2 × S/4 × S/4 at
paper widths), draws z, decodes the next grid and feeds that forecast back through one more
ConvLSTM step: τ + h − 1 ConvLSTM calls per rollout, the history is never re-encoded.

z is drawn from q(z | history) in training and at test time alike (as in SOGMP++), so M
rollouts from one encoded history give M samples of the future (eq. 2), each fed back on its
own, and their spread is the uncertainty of eq. 9. Loss per step (SOGMP++): BCE summed over the
cells + kl_weight · KL(q ‖ N(0, I)) summed over the latent, averaged over samples, batch and
horizon steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from coopuq.models.convlstm import ConvLSTMCell, LSTMState


@dataclass(frozen=True)
class PredictorConfig:
    """Widths of the backbone. Decoder widths mirror the encoder's (enc2 → enc1 → enc1)."""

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

    def __post_init__(self):
        if self.size % 4:
            raise ValueError(f"size must be a multiple of 4 (two stride-2 stages), got {self.size}")
        if min(self.hidden, self.enc1, self.enc2, self.res_hidden, self.latent) < 1:
            raise ValueError("all widths must be >= 1")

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


class RolloutState(NamedTuple):
    """What a rollout carries: the ConvLSTM state and the static map (B, 1, S, S)."""

    lstm: LSTMState
    static: Tensor

    def repeat(self, m: int) -> RolloutState:
        """M copies of the batch, sample-major (row m·B + b)."""
        return RolloutState(self.lstm.repeat(m), self.static.repeat(m, 1, 1, 1))


def static_map(past: Tensor) -> Tensor:
    """Static-map channel: past (B, τ, S, S) ego-aligned grids → (B, 1, S, S) their mean."""
    return past.mean(dim=1, keepdim=True)


def reparameterize(mu: Tensor, logvar: Tensor) -> Tensor:
    """A draw z = μ + σ ⊙ ε, ε ~ N(0, I), of q(z | ·) (the sampling behind eq. 2 and 9).

    mu, logvar: (B, L, s, s) → z (B, L, s, s).
    """
    return mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)


def kl_standard_normal(mu: Tensor, logvar: Tensor) -> Tensor:
    """KL(N(μ, σ²) ‖ N(0, I)) in closed form, summed over the latent: (B, L, s, s) → (B,)."""
    return 0.5 * (mu.square() + logvar.exp() - 1.0 - logvar).flatten(1).sum(dim=1)


def bce_per_grid(logits: Tensor, target: Tensor) -> Tensor:
    """Binary cross-entropy summed over the cells: (..., S, S) logits and labels → (...)."""
    bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    return bce.sum(dim=(-2, -1))


def vae_loss(
    logits: Tensor, step_kl: Tensor, future: Tensor, kl_weight: float
) -> dict[str, Tensor]:
    """The SOGMP++ objective: BCE + kl_weight · KL, each averaged over samples, batch, steps.

    logits: (M, B, h, S, S) sampled rollouts; step_kl: (M, B, h) the KL of each drawn latent;
    future: (B, h, S, S) labels. Returns scalars `loss`, `bce` (per grid, summed over cells)
    and `kl` (per latent, summed over its dims).
    """
    bce = bce_per_grid(logits, future.expand_as(logits)).mean()
    kl = step_kl.mean()
    return {"loss": bce + kl_weight * kl, "bce": bce, "kl": kl}


class ResidualBlock(nn.Module):
    """x + BN(conv1×1(ReLU(BN(conv3×3(ReLU(x)))))) with a `hidden`-channel bottleneck."""

    def __init__(self, channels: int, hidden: int):
        super().__init__()
        self.block = nn.Sequential(
            nn.ReLU(),
            nn.Conv2d(channels, hidden, 3, padding=1, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU(),
            nn.Conv2d(hidden, channels, 1, bias=False),
            nn.BatchNorm2d(channels),
        )

    def forward(self, x: Tensor) -> Tensor:
        return x + self.block(x)


def residual_stack(channels: int, hidden: int, layers: int) -> nn.Sequential:
    return nn.Sequential(*[ResidualBlock(channels, hidden) for _ in range(layers)], nn.ReLU())


class LatentEncoder(nn.Module):
    """(B, in, S, S) → Gaussian parameters μ, log σ², each (B, latent, S/4, S/4)."""

    def __init__(self, in_channels: int, cfg: PredictorConfig):
        super().__init__()
        self.features = nn.Sequential(
            nn.Conv2d(in_channels, cfg.enc1, 4, stride=2, padding=1),
            nn.BatchNorm2d(cfg.enc1),
            nn.ReLU(),
            nn.Conv2d(cfg.enc1, cfg.enc2, 4, stride=2, padding=1),
            nn.BatchNorm2d(cfg.enc2),
            residual_stack(cfg.enc2, cfg.res_hidden, cfg.res_layers),
        )
        self.gaussian = nn.Conv2d(cfg.enc2, 2 * cfg.latent, 1)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        mu, logvar = torch.chunk(self.gaussian(self.features(x)), 2, dim=1)
        return mu, logvar


class LatentDecoder(nn.Module):
    """z (B, latent, S/4, S/4) → occupancy logits (B, 1, S, S)."""

    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        self.net = nn.Sequential(
            nn.ConvTranspose2d(cfg.latent, cfg.enc2, 1),
            residual_stack(cfg.enc2, cfg.res_hidden, cfg.res_layers),
            nn.ConvTranspose2d(cfg.enc2, cfg.enc1, 4, stride=2, padding=1),
            nn.BatchNorm2d(cfg.enc1),
            nn.ReLU(),
            nn.ConvTranspose2d(cfg.enc1, cfg.enc1, 4, stride=2, padding=1),
            nn.BatchNorm2d(cfg.enc1),
            nn.ReLU(),
            nn.Conv2d(cfg.enc1, 1, 3, padding=1),
        )

    def forward(self, z: Tensor) -> Tensor:
        return self.net(z)


class SOGMPPredictor(nn.Module):
    """SOGMP++ with a stateful multi-step rollout (see the module docstring).

    forward(past (B, τ, S, S), future (B, h, S, S) | None, samples=M) → dict with `pred`
    (B, h, S, S) the mean of the M sampled forecasts, `samples` (M, B, h, S, S), their
    `logits` and `step_kl` (M, B, h), and with `future`: `loss`, `bce`, `kl` (scalars).
    `teacher_forcing=True` feeds the labels back instead of the model's own forecasts.
    """

    def __init__(self, cfg: PredictorConfig = PredictorConfig()):
        super().__init__()
        self.cfg = cfg
        self.convlstm = ConvLSTMCell(2, cfg.hidden, cfg.kernel)  # grid + static map
        self.encoder = LatentEncoder(cfg.hidden + 1, cfg)  # [h_t, static map]
        self.decoder = LatentDecoder(cfg)

    def step(self, state: RolloutState, grid: Tensor) -> RolloutState:
        """One ConvLSTM step on grid (B, S, S)."""
        x = torch.cat([grid.unsqueeze(1), state.static], dim=1)
        return RolloutState(self.convlstm(x, state.lstm), state.static)

    def encode(self, past: Tensor) -> RolloutState:
        """The state after the τ past grids (B, τ, S, S): τ ConvLSTM steps."""
        static = static_map(past)
        state = RolloutState(self.convlstm.initial_state(static), static)
        for k in range(past.shape[1]):
            state = self.step(state, past[:, k])
        return state

    def decode_step(self, state: RolloutState) -> tuple[Tensor, Tensor]:
        """The next grid from the state: logits (B, S, S), KL of the drawn latent (B,)."""
        mu, logvar = self.encoder(torch.cat([state.lstm.h, state.static], dim=1))
        logits = self.decoder(reparameterize(mu, logvar))
        return logits[:, 0], kl_standard_normal(mu, logvar)

    def rollout(
        self,
        state: RolloutState,
        horizon: int,
        future: Tensor | None = None,
        teacher_forcing: bool = False,
    ) -> tuple[Tensor, Tensor]:
        """h steps from the encoded past: logits (B, h, S, S) and KL (B, h).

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

    def predict(
        self,
        state: RolloutState,
        future: Tensor | None = None,
        samples: int = 1,
        teacher_forcing: bool = False,
    ) -> dict[str, Tensor]:
        """M sampled rollouts from an encoded state (B rows) → the dict of `forward`."""
        if samples < 1:
            raise ValueError(f"samples must be >= 1, got {samples}")
        b = state.static.shape[0]
        horizon = future.shape[1] if future is not None else self.cfg.future
        tiled = future.repeat(samples, 1, 1, 1) if future is not None else None
        logits, kl = self.rollout(state.repeat(samples), horizon, tiled, teacher_forcing)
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
