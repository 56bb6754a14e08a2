"""The convolutional VAE of the SOGMP++ backbone: latent encoder, decoder and the objective.

The encoder maps [ConvLSTM hidden state, static map] to a spatial Gaussian q(z | history)
(latent × S/4 × S/4); the decoder maps a draw z to occupancy logits, one channel per grid it
decodes (1 for an autoregressive step, h for direct decoding). Widths come from
`coopuq.models.sogmp.PredictorConfig`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import Tensor, nn

if TYPE_CHECKING:
    from coopuq.models.sogmp import PredictorConfig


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
    logits: Tensor, latent_kl: Tensor, future: Tensor, kl_weight: float
) -> dict[str, Tensor]:
    """The SOGMP++ objective per forecast step: BCE + kl_weight · KL.

    logits: (M, B, h, S, S) sampled forecasts; latent_kl: (M, B, L) the KL of each latent drawn
    for a forecast, L = h for an autoregressive rollout (one latent per step), L = 1 for direct
    decoding (one latent for all h grids); future: (B, h, S, S) labels. Per window the
    objective is Σ_j BCE_j + kl_weight · Σ_latents KL (the authors' form for direct decoding),
    here divided by h so that both decoders report per-step values: `bce` the BCE of one grid
    (summed over its cells), `kl` the latents' KL per step (summed over the latent dims), both
    averaged over samples and batch, and `loss` = bce + kl_weight · kl (scalars).
    """
    bce = bce_per_grid(logits, future.expand_as(logits)).mean()
    # L / h is exactly 1 for autoregressive rollouts, so their values are the plain mean.
    kl = latent_kl.mean() * (latent_kl.shape[-1] / logits.shape[2])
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
    """z (B, latent, S/4, S/4) → occupancy logits (B, out_channels, S, S)."""

    def __init__(self, cfg: PredictorConfig, out_channels: int = 1):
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
            nn.Conv2d(cfg.enc1, out_channels, 3, padding=1),
        )

    def forward(self, z: Tensor) -> Tensor:
        return self.net(z)
