"""How the frozen predictor's backbone runs in the loop: the same computation, faster on CPU.

`backbone_runner(backbone, runtime)` returns a callable `run(past, samples=M)` with the
output of `SOGMPPredictor.forward(past, samples=M)` (pred, samples, logits, step_kl):

* `eager`: the backbone itself.
* `channels_last` (default): the ConvLSTM over the τ past grids as it is (its gate splits and
  concatenations are slower in channels-last), then the latent encoder and the decoder, which
  run M · B rows of strided convolutions and transposed convolutions, on a copy of the backbone
  whose weights and inputs are channels-last, where oneDNN's kernels are faster: 1.8× for the
  latent encoder and decoder of the demo predictor (B = 24, M = 4), 306 → 266 ms for the whole
  CoopUQ forward of E = 8 envs on this 2-core CPU, one thread
  (benchmarks/bench_rl_observations.py). Equal to `eager` up to float rounding (1e-7).
* `compile`: `torch.compile(backbone, dynamic=True)`: up to 1.9× in isolation, after a
  compilation of about a minute on this machine. Inductor draws the latent normals with its
  own generator (seeded from torch's), so its samples differ from eager's for one seed.

The copy is made once: the backbone is frozen (eval mode, no further training).
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor, nn

from coopuq import checks
from coopuq.models.convlstm import LSTMState
from coopuq.models.sogmp import RolloutState, SOGMPPredictor

__all__ = ["RUNTIMES", "backbone_runner"]

RUNTIMES = ("channels_last", "eager", "compile")


class ChannelsLastHead:
    """The backbone with its latent encoder and decoder in channels-last (module docstring)."""

    def __init__(self, backbone: SOGMPPredictor):
        self.backbone = backbone
        self.head = copy.deepcopy(backbone).to(memory_format=torch.channels_last)

    def __call__(self, past: Tensor, samples: int = 1) -> dict[str, Tensor]:
        state = self.backbone.encode(past)
        last = torch.channels_last
        moved = RolloutState(
            LSTMState(state.lstm.h.to(memory_format=last), state.lstm.c.to(memory_format=last)),
            state.static.to(memory_format=last),
        )
        return self.head.predict(moved, None, samples)


def backbone_runner(backbone: nn.Module, runtime: str = "channels_last"):
    """A callable run(past (B, τ, S, S), samples=M) → the backbone's forward dict."""
    checks.choice("runtime", runtime, RUNTIMES)
    if runtime == "compile":
        return torch.compile(backbone, dynamic=True)
    if runtime == "channels_last":
        return ChannelsLastHead(backbone)
    return backbone
