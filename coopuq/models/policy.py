"""The recurrent policy and critics of §IV-C, shared by all robots (torch only).

Per robot and step the network sees the observation dict of the RL side (`OBS_KEYS`):
`maps` (B, T, C, S, S) map frames, `ego` (B, 4) goal and own velocity in the robot frame,
`neighbors` (B, K, 8) and `neighbor_mask` (B, K). The trunk:

    maps ─ strided convs (per frame) ─ ConvLSTM over T ─ last h, flattened ─ linear ─┐
    ego ─ MLP ──────────────────────────────────────────────────────────────────────┼─ fusion
    neighbours ─ GAT, the ego embedding attending over them (graph_attention.py) ───┘   MLP
                                                                    ─ GRU ─ LayerNorm ─ features

and the actor puts a Gaussian head on the features (a state-independent, learned log std; the
authors fixed σ = 1, so `init_log_std = 0` starts where they stay). Ego state: goal and own
velocity only: the paper also lists the world position, which does not transfer between
arenas. The critics are decentralised, as the authors' are: each has its own trunk over the
robot's own observation (not MAPPO's centralised team state), with one linear value head per
name (`reward`, and `cost` for MAPPO-Lagrangian). The authors' network, for comparison: a
1-channel ConvLSTM at 64 × 64 averaged over time, MLPs for ego and others, no GAT and no
fusion MLP, a 64-wide GRU (authors_code_facts.md).

Layers as MAPPO's: Linear → ReLU → LayerNorm in the fusion MLP, a LayerNorm on the GRU's
output; orthogonal weights and zero biases, gain √2 for the hidden layers, 1 for the recurrent
ones (GRU, ConvLSTM), 0.01 for the action mean, 1 for the value heads (the GAT's attention
vectors keep their Xavier init).

Cost at T = 6, C = 2 (`python benchmarks/bench_policy_net.py`, torch 2.13 CPU, 2 threads, on
this 2-core machine shared with other jobs, so the minimum over rounds): parameters of the
actor and of a reward + cost critic, FLOPs per agent-step of one actor forward
(FlopCounterMode), ms of one actor forward for B = 24 and of one actor forward + backward of
a chunk batch L = 20 × N = 24:

    preset  actor    critic   MFLOP/agent-step  forward B=24  fwd+bwd 20×24
    paper   657,876  657,874       99.2            30–43 ms      2.7–3.0 s
    (before input_pool, conv_channels (4, 8, 8) / (4, 4, 4):)
    demo     79,416   79,414        4.38           11–14 ms      0.51–0.59 s
    smoke     8,776    8,774        1.46           ~12 ms        ~0.45 s

Demo and smoke now max-pool the maps by 4 first (`input_pool`) and keep one convolution:
demo 79,052 / 79,050 parameters, 3.44 MFLOP per agent-step; smoke 8,640 / 8,638, 0.85 MFLOP
(FlopCounterMode). One actor forward + backward of a 20 × 24 chunk batch at T = 5, C = 1
(1 thread, loaded machine, min of 3): 1.32 s at full resolution, 0.60 s pooled by 2, 0.31 s
pooled by 4.

Demo and smoke used 2 × 2 stride-2 convolutions (ConvNeXt's downsampling), measured ~15 % faster
for forward + backward than 3 × 3 ones (5.6 MFLOP at demo widths); the first convolution over
2-channel 64 × 64 frames is the largest single cost (oneDNN does poorly at 2 input channels).
`channels_last` (on by default, taken only with gradients; a no-grad forward measured faster
without it) cut a paper chunk's forward + backward from 5.2 to 3.0 s and a 1-thread demo one
from 1.6 to 1.0 s. With glibc's mmap threshold raised (`--big-heap`, a process-wide mallopt a
training job can make at start-up) both layouts cost the same and a 1-thread demo chunk takes
0.72 s instead of 1.2–1.3 s: the chunk's activations are recycled instead of page-faulted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from coopuq import checks, limits
from coopuq.models.convlstm import ConvLSTMCell
from coopuq.models.recurrent_trunk import OBS_KEYS, RecurrentTrunk

__all__ = [
    "OBS_KEYS",
    "VALUE_HEADS",
    "Actor",
    "Critic",
    "PolicyNetConfig",
    "RecurrentTrunk",
    "gaussian_entropy",
    "gaussian_log_prob",
    "init_mappo_",
    "parameter_count",
]

VALUE_HEADS = ("reward", "cost")
OPTION = "net"  # how the options are named in messages (the RunConfig node)
RELU_GAIN = math.sqrt(2.0)
ACTION_GAIN = 0.01
HALF_LOG_TWO_PI = 0.5 * math.log(2.0 * math.pi)


@dataclass(frozen=True)
class PolicyNetConfig:
    """Widths of the policy network (defaults: the `paper` preset). Every strided convolution
    halves the grid, so the ConvLSTM runs at map_size / 2^len(conv_channels)."""

    map_frames: int = 6  # T: 1 + h (prediction, uncertainty) or τ (perception)
    map_channels: int = 2  # C: occupancy and uncertainty, or 1
    map_size: int = 64  # S
    input_pool: int = 1  # max-pool the maps by this factor first (1: full resolution)
    conv_channels: tuple[int, ...] = (16, 32)  # stride-2 convolutions before the ConvLSTM
    conv_kernel: int = 3
    lstm_hidden: int = 16  # ConvLSTM channels
    map_features: int = 128  # linear after flattening the ConvLSTM's last hidden state
    ego_dim: int = 4
    ego_hidden: int = 64
    neighbor_dim: int = 8
    gat_hidden: int = 64
    gat_heads: int = 4
    fusion_hidden: int = 128
    gru_hidden: int = 64
    action_dim: int = 2
    init_log_std: float = 0.0
    channels_last: bool = True  # map convolutions in channels_last when taking gradients
    # the critic uses the actor's map encoder (computed once, trained by both losses); the
    # paper's and the authors' critics have their own
    share_encoder: bool = False

    def __post_init__(self):
        checks.tuples_from_lists(self)
        for name in (
            "map_frames",
            "map_channels",
            "lstm_hidden",
            "map_features",
            "ego_dim",
            "ego_hidden",
            "neighbor_dim",
            "gat_hidden",
            "gat_heads",
            "fusion_hidden",
            "gru_hidden",
            "action_dim",
        ):
            checks.integer(f"{OPTION}.{name}", getattr(self, name), 1, limits.WIDTH)
        checks.integer(f"{OPTION}.conv_kernel", self.conv_kernel, 2, limits.KERNEL)
        channels = self.conv_channels
        if (
            not isinstance(channels, tuple)
            or not channels
            or not all(map(checks.is_count, channels))
            or min(channels) < 1
            or max(channels) > limits.WIDTH
            or len(channels) > 8
        ):
            raise ValueError(
                f"{OPTION}.conv_channels must be a list of 1 to 8 integers in "
                f"[1, {limits.WIDTH}] (coopuq.limits), "
                f"got {checks.describe(channels)}"
            )
        checks.integer(f"{OPTION}.map_size", self.map_size, 1, limits.GRID)
        checks.integer(f"{OPTION}.input_pool", self.input_pool, 1, limits.GRID)
        if self.map_size % (self.input_pool * 2 ** len(channels)):
            raise ValueError(
                f"{OPTION}.map_size must be a multiple of input_pool · 2^{len(channels)} (one "
                f"halving per entry of conv_channels), got {self.map_size}"
            )
        if self.gat_hidden % self.gat_heads:
            raise ValueError(
                f"{OPTION}.gat_hidden must be a multiple of gat_heads ({self.gat_heads}), "
                f"got {self.gat_hidden}"
            )
        checks.flag(f"{OPTION}.channels_last", self.channels_last)
        checks.flag(f"{OPTION}.share_encoder", self.share_encoder)
        log_std = checks.real_number(self.init_log_std)
        if log_std is None or not abs(log_std) <= limits.LOG_STD:
            raise ValueError(
                f"{OPTION}.init_log_std must be a finite number in "
                f"[-{limits.LOG_STD:g}, {limits.LOG_STD:g}] (coopuq.limits), "
                f"got {checks.describe(self.init_log_std)}"
            )

    @property
    def lstm_size(self) -> int:
        """The grid the ConvLSTM runs at."""
        return self.map_size // self.input_pool // 2 ** len(self.conv_channels)

    @classmethod
    def paper(cls, **overrides) -> PolicyNetConfig:
        """The authors' 64-wide GRU and MLPs; a 16-channel ConvLSTM at 16 × 16 (4,096 values
        flattened, as many as their 1-channel 64 × 64 one)."""
        return cls(**overrides)

    @classmethod
    def demo(cls, **overrides) -> PolicyNetConfig:
        """Small enough to train on two CPU cores: maps max-pooled to 16 × 16 (0.4 m cells)
        first, one stride-2 convolution, the ConvLSTM at 8 × 8 (forward + backward of a
        20 × 24 chunk batch: 1.32 s at full resolution with (4, 8, 8) convolutions, 0.60 s
        pooled by 2, 0.31 s pooled by 4; one thread, loaded machine, min of 3)."""
        base = {
            "input_pool": 4,
            "conv_channels": (8,),
            "conv_kernel": 2,
            "lstm_hidden": 8,
            "map_features": 64,
            "ego_hidden": 32,
            "gat_hidden": 32,
            "gat_heads": 2,
            "fusion_hidden": 64,
            "gru_hidden": 64,
            "share_encoder": True,  # issue 18: the critic reads the actor's map features
        }
        return cls(**{**base, **overrides})

    @classmethod
    def smoke(cls, **overrides) -> PolicyNetConfig:
        """Test widths."""
        base = {
            "input_pool": 4,
            "conv_channels": (4,),
            "conv_kernel": 2,
            "lstm_hidden": 4,
            "map_features": 16,
            "ego_hidden": 16,
            "gat_hidden": 8,
            "gat_heads": 2,
            "fusion_hidden": 16,
            "gru_hidden": 16,
            "share_encoder": True,
        }
        return cls(**{**base, **overrides})


def init_mappo_(module: nn.Module) -> None:
    """MAPPO's initialisation in place: orthogonal weights with gain √2 for every linear and
    convolution, gain 1 for the recurrent ones (GRU, ConvLSTM), zero biases. Heads are
    re-initialised by their owners (0.01 for the action mean, 1 for a value head)."""
    for m in module.modules():
        if isinstance(m, (nn.Linear, nn.Conv2d)):
            nn.init.orthogonal_(m.weight, gain=RELU_GAIN)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.GRUCell):
            for name, p in m.named_parameters():
                (nn.init.orthogonal_ if "weight" in name else nn.init.zeros_)(p)
    for m in module.modules():
        if isinstance(m, ConvLSTMCell):
            nn.init.orthogonal_(m.conv.weight, gain=1.0)


def init_head_(layer: nn.Linear, gain: float) -> None:
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)


def gaussian_log_prob(x: Tensor, mean: Tensor, log_std: Tensor) -> Tensor:
    """log N(x; mean, diag σ²) summed over the last (action) dim.

    x, mean: (..., A); log_std: (A,) or broadcastable → (...).
    Σ_a −½((x_a − μ_a)/σ_a)² − log σ_a − ½ log 2π.
    """
    z = (x - mean) * torch.exp(-log_std)
    return (-0.5 * z.square() - log_std - HALF_LOG_TWO_PI).sum(-1)


def gaussian_entropy(log_std: Tensor, batch_shape: tuple[int, ...]) -> Tensor:
    """Entropy of a diagonal Gaussian, Σ_a ½ + ½ log 2π + log σ_a, broadcast to batch_shape
    (the same everywhere: σ does not depend on the state)."""
    return (0.5 + HALF_LOG_TWO_PI + log_std).sum(-1).expand(batch_shape)


class Actor(nn.Module):
    """The shared policy: trunk + Gaussian head over the 2-D desired velocity (m/s, robot
    frame; the env clips the speed)."""

    def __init__(self, cfg: PolicyNetConfig):
        super().__init__()
        self.cfg = cfg
        self.trunk = RecurrentTrunk(cfg)
        self.mean = nn.Linear(cfg.gru_hidden, cfg.action_dim)
        self.log_std = nn.Parameter(torch.full((cfg.action_dim,), float(cfg.init_log_std)))
        init_mappo_(self.trunk)
        init_head_(self.mean, ACTION_GAIN)

    def initial_hidden(self, batch: int, device=None) -> Tensor:
        return self.trunk.initial_hidden(batch, device)

    def act(
        self,
        obs: dict,
        hidden: Tensor,
        start: Tensor,
        deterministic: bool = False,
        generator: torch.Generator | None = None,
        map_features: Tensor | None = None,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """One step for B robots → (action (B, A), log_prob (B,), hidden (B, H)); the mean
        action when deterministic, else a draw from `generator` (torch's default if None)."""
        features, hidden = self.trunk(obs, hidden, start, map_features)
        mean = self.mean(features)
        if deterministic:
            action = mean
        else:
            noise = torch.randn(
                mean.shape, generator=generator, device=mean.device, dtype=mean.dtype
            )
            action = mean + torch.exp(self.log_std) * noise
        return action, gaussian_log_prob(action, mean, self.log_std), hidden

    def mean_sequence(
        self, obs_seq: dict, hidden0: Tensor, starts: Tensor, map_features: Tensor | None = None
    ) -> Tensor:
        """Chunks of L steps for N robots → the mean action (L, N, A) from hidden0 (N, H)."""
        features, _ = self.trunk.forward_sequence(obs_seq, hidden0, starts, map_features)
        return self.mean(features)

    def evaluate(
        self,
        obs_seq: dict,
        hidden0: Tensor,
        starts: Tensor,
        actions: Tensor,
        map_features: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Chunks of L steps for N robots → (log_prob (L, N), entropy (L, N)) of `actions`
        (L, N, A), from the stored hidden state hidden0 (N, H)."""
        mean = self.mean_sequence(obs_seq, hidden0, starts, map_features)
        log_prob = gaussian_log_prob(actions, mean, self.log_std)
        return log_prob, gaussian_entropy(self.log_std, log_prob.shape)


class Critic(nn.Module):
    """A decentralised critic: its own trunk over the robot's own observation, one linear
    value head per name (`reward`, `cost`)."""

    def __init__(
        self,
        cfg: PolicyNetConfig,
        heads: tuple[str, ...] = ("reward",),
        shared_maps: nn.Module | None = None,
    ):
        super().__init__()
        heads = tuple(heads)
        if not heads or len(set(heads)) != len(heads) or not set(heads) <= set(VALUE_HEADS):
            raise ValueError(
                f"critic heads must be distinct names among {', '.join(VALUE_HEADS)}, got {heads!r}"
            )
        self.cfg, self.head_names = cfg, heads
        self.trunk = RecurrentTrunk(cfg)
        self.heads = nn.ModuleDict({name: nn.Linear(cfg.gru_hidden, 1) for name in heads})
        init_mappo_(self.trunk)
        self._shares_maps = shared_maps is not None
        if shared_maps is not None:  # the actor's map encoder, trained by both losses
            self.trunk.maps = shared_maps
        for head in self.heads.values():
            init_head_(head, 1.0)

    def initial_hidden(self, batch: int, device=None) -> Tensor:
        return self.trunk.initial_hidden(batch, device)

    def _heads(self, features: Tensor) -> dict[str, Tensor]:
        return {name: self.heads[name](features).squeeze(-1) for name in self.head_names}

    def own_parameters(self):
        """The parameters that are the critic's alone (all but a shared map encoder's)."""
        shared = {id(p) for p in self.trunk.maps.parameters()} if self.shares_maps else set()
        return [p for p in self.parameters() if id(p) not in shared]

    @property
    def shares_maps(self) -> bool:
        return getattr(self, "_shares_maps", False)

    def values(
        self, obs: dict, hidden: Tensor, start: Tensor, map_features: Tensor | None = None
    ) -> tuple[dict, Tensor]:
        """One step → ({name: value (B,)}, hidden (B, H))."""
        features, hidden = self.trunk(obs, hidden, start, map_features)
        return self._heads(features), hidden

    def values_sequence(
        self, obs_seq: dict, hidden0: Tensor, starts: Tensor, map_features: Tensor | None = None
    ) -> tuple[dict, Tensor]:
        """Chunks → ({name: value (L, N)}, last hidden (N, H))."""
        features, hidden = self.trunk.forward_sequence(obs_seq, hidden0, starts, map_features)
        return self._heads(features), hidden


def parameter_count(module: nn.Module) -> int:
    """Number of parameters (all of them; every one is trained)."""
    return sum(p.numel() for p in module.parameters())
