"""The shared trunk of the policy and the critics (§IV-C): map encoder ⊕ ego MLP ⊕ graph
attention over the neighbours → fusion MLP → GRU, stepped once per env step or over recurrent
chunks. Widths from `coopuq.models.policy.PolicyNetConfig`."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from coopuq.models.graph_attention import NeighbourAttention
from coopuq.models.map_encoder import MapEncoder

if TYPE_CHECKING:
    from coopuq.models.policy import PolicyNetConfig

OBS_KEYS = ("maps", "ego", "neighbors", "neighbor_mask")


def check_observation(obs: dict, cfg: PolicyNetConfig, lead: int) -> tuple[int, ...]:
    """The leading dims shared by every observation tensor, (B,) or (L, N) for `lead` = 1 or
    2, after checking the keys and the trailing shapes against cfg (one-line ValueErrors)."""
    missing = [k for k in OBS_KEYS if k not in obs]
    if missing:
        raise ValueError(f"observation lacks {', '.join(missing)} (needs {', '.join(OBS_KEYS)})")
    maps, ego, neighbors, mask = (obs[k] for k in OBS_KEYS)
    dims = tuple(maps.shape[:lead])
    s, t, c = cfg.map_size, cfg.map_frames, cfg.map_channels
    if cfg.input_pool > 1 and maps.shape[-1] == s // cfg.input_pool:
        s //= cfg.input_pool  # pooled already (RecurrentTrunk.pool_maps)
    expected = {
        "maps": (*dims, t, c, s, s),
        "ego": (*dims, cfg.ego_dim),
        "neighbors": (*dims, *neighbors.shape[lead:-1], cfg.neighbor_dim),
        "neighbor_mask": (*dims, *neighbors.shape[lead:-1]),
    }
    for key, tensor in zip(OBS_KEYS, (maps, ego, neighbors, mask), strict=True):
        if tuple(tensor.shape) != expected[key] or (
            key == "neighbors" and tensor.dim() != lead + 2
        ):
            lead_names = ("B",) if lead == 1 else ("L", "N")
            raise ValueError(
                f"observation {key} has shape {tuple(tensor.shape)}, expected {expected[key]} "
                f"({', '.join(lead_names)} leading)"
            )
    return dims


def mlp(sizes: list[int], norm: bool) -> nn.Sequential:
    """Linear → ReLU (→ LayerNorm, MAPPO's MLPLayer) for each consecutive pair of sizes."""
    layers = []
    for a, b in itertools.pairwise(sizes):
        layers += [nn.Linear(a, b), nn.ReLU()] + ([nn.LayerNorm(b)] if norm else [])
    return nn.Sequential(*layers)


class RecurrentTrunk(nn.Module):
    """Map encoder ⊕ ego MLP ⊕ neighbour attention → fusion MLP → GRU → LayerNorm.

    forward(obs (B, ...), hidden (B, H), episode_start (B,) bool) → (features (B, H), hidden):
    one step, the hidden state zeroed where a new episode starts. forward_sequence(obs (L, N,
    ...), hidden0 (N, H), starts (L, N)) → (features (L, N, H), last hidden (N, H)): the
    encoders batched over L·N, the GRU stepped L times (recurrent chunks in training).
    """

    def __init__(self, cfg: PolicyNetConfig):
        super().__init__()
        self.cfg = cfg
        self.maps = MapEncoder(
            cfg.map_channels,
            cfg.conv_channels,
            cfg.conv_kernel,
            cfg.lstm_hidden,
            cfg.lstm_size,
            cfg.map_features,
            cfg.channels_last,
            cfg.input_pool,
        )
        # No LayerNorm in the ego MLP: a bias-free ReLU net is positively homogeneous, so a
        # norm at init would discard the goal distance and keep only its direction.
        self.ego = mlp([cfg.ego_dim, cfg.ego_hidden, cfg.ego_hidden], norm=False)
        self.neighbours = NeighbourAttention(
            cfg.ego_hidden, cfg.neighbor_dim, cfg.gat_hidden, cfg.gat_heads
        )
        fused = cfg.map_features + cfg.ego_hidden + cfg.gat_hidden
        self.fusion = mlp([fused, cfg.fusion_hidden, cfg.fusion_hidden], norm=True)
        self.gru = nn.GRUCell(cfg.fusion_hidden, cfg.gru_hidden)
        self.norm = nn.LayerNorm(cfg.gru_hidden)

    @property
    def hidden_size(self) -> int:
        return self.cfg.gru_hidden

    def initial_hidden(self, batch: int, device=None) -> Tensor:
        return torch.zeros(batch, self.cfg.gru_hidden, device=device)

    def pool_maps(self, obs: dict) -> dict:
        """obs with its maps max-pooled by `input_pool` (the first thing the map encoder
        does), so that a rollout stores and replays them small; the rest is unchanged."""
        return {**obs, "maps": self.maps.pool(obs["maps"])}

    def map_features(self, obs: dict, lead: int) -> Tensor:
        """The map encoder's output on the flat batch (prod(lead dims), map_features): what an
        actor and a critic that share the encoder (`net.share_encoder`) compute once."""
        check_observation(obs, self.cfg, lead)
        return self.maps(obs["maps"].reshape(-1, *obs["maps"].shape[lead:]))

    def encode(self, obs: dict, lead: int, map_features: Tensor | None = None) -> Tensor:
        """The fusion MLP's output (*lead dims, fusion_hidden), encoders on the flat batch;
        map_features: the map encoder's output when already computed (`map_features`)."""
        dims = check_observation(obs, self.cfg, lead)
        flat = {k: obs[k].reshape(-1, *obs[k].shape[lead:]) for k in OBS_KEYS}
        ego = self.ego(flat["ego"])
        neighbours = self.neighbours(ego, flat["neighbors"], flat["neighbor_mask"])
        maps = self.maps(flat["maps"]) if map_features is None else map_features
        fused = self.fusion(torch.cat([maps, ego, neighbours], dim=-1))
        return fused.view(*dims, -1)

    def step(self, x: Tensor, hidden: Tensor, start: Tensor) -> Tensor:
        """One GRU step from the fused input x (B, F); the hidden row is zeroed (not scaled:
        NaN-proof) where `start` (B,) bool is True."""
        hidden = torch.where(start[:, None], torch.zeros_like(hidden), hidden)
        return self.gru(x, hidden)

    def forward(
        self, obs: dict, hidden: Tensor, episode_start: Tensor, map_features: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        x = self.encode(obs, lead=1, map_features=map_features)
        hidden = self.step(x, hidden, episode_start.bool())
        return self.norm(hidden), hidden

    def forward_sequence(
        self, obs_seq: dict, hidden0: Tensor, starts: Tensor, map_features: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        x = self.encode(obs_seq, lead=2, map_features=map_features)
        starts, hidden, outputs = starts.bool(), hidden0, []
        for t in range(x.shape[0]):
            hidden = self.step(x[t], hidden, starts[t])
            outputs.append(hidden)
        return self.norm(torch.stack(outputs)), hidden
