"""The map branch of the policy (§IV-C): strided convolutions per frame, then a ConvLSTM over
the sequence of map frames, its last hidden state flattened into a feature vector."""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from coopuq.models.convlstm import ConvLSTMCell, lstm_gates


class MapEncoder(nn.Module):
    """Map frames (B, T, C, S, S) → features (B, features).

    Each frame goes through the stride-2 convolutions (frames batched as B·T; each halves the
    grid, so the ConvLSTM runs at `lstm_size` = S / 2^len(conv_channels)), the ConvLSTM runs
    over the T frames, and its last hidden map is flattened → linear → ReLU. With
    `input_pool` = p > 1 the frames are max-pooled p × p first (cells of p · 0.1 m): the
    cheapest way to a faster update, since the first convolution over 64 × 64 frames is the
    largest cost of the whole network.

    The ConvLSTM's gate convolution is linear in [x_t, h_{t−1}], so its input half runs once
    over all B·T frames and only the hidden half stays in the loop (none at t = 0, where
    h = 0): the numbers of calling the ConvLSTMCell frame by frame, in fewer and larger
    convolutions. With `channels_last` the convolutions run in that memory layout when
    gradients are taken (measured faster for forward + backward on this CPU, slower for a
    no-grad forward, which stays contiguous).
    """

    def __init__(
        self,
        channels: int,
        conv_channels: tuple[int, ...],
        kernel: int,
        lstm_hidden: int,
        lstm_size: int,
        features: int,
        channels_last: bool = True,
        input_pool: int = 1,
    ):
        super().__init__()
        self.input_pool = input_pool
        self.pooled_from = lstm_size * 2 ** len(conv_channels) * input_pool  # S
        layers, width = [], channels
        pad = (kernel - 1) // 2  # halves an even grid for any kernel
        for out in conv_channels:
            layers += [nn.Conv2d(width, out, kernel, stride=2, padding=pad), nn.ReLU()]
            width = out
        self.convs = nn.Sequential(*layers)
        self.lstm = ConvLSTMCell(width, lstm_hidden, kernel=3)
        self.project = nn.Linear(lstm_hidden * lstm_size**2, features)
        self.channels_last = channels_last

    def pool(self, maps: Tensor) -> Tensor:
        """Maps (..., C, S, S) max-pooled by `input_pool` → (..., C, S/p, S/p); max, so an
        occupied (or uncertain) cell keeps its block occupied. Training pools each observation
        once, when it is collected, instead of in every epoch's forward of actor and critic."""
        if self.input_pool == 1:
            return maps
        lead = maps.shape[:-3]
        pooled = F.max_pool2d(maps.reshape(-1, *maps.shape[-3:]), self.input_pool)
        return pooled.view(*lead, *pooled.shape[1:])

    def forward(self, maps: Tensor) -> Tensor:
        """maps (B, T, C, S, S), or already pooled (B, T, C, S/p, S/p)."""
        b, t = maps.shape[:2]
        x = maps.reshape(b * t, *maps.shape[2:])
        if x.shape[-1] == self.pooled_from:
            x = self.pool(x)
        if self.channels_last and torch.is_grad_enabled():
            x = x.contiguous(memory_format=torch.channels_last)
        x = self.convs(x)
        conv, c_in, hidden = self.lstm.conv, self.lstm.in_channels, self.lstm.hidden
        gates_x = F.conv2d(x, conv.weight[:, :c_in], conv.bias, padding=conv.padding)
        gates_x = gates_x.view(b, t, *gates_x.shape[1:])
        w_hidden = conv.weight[:, c_in:]
        h, c = None, gates_x.new_zeros(b, hidden, *gates_x.shape[-2:])
        # unbind, not gates_x[:, step]: indexing's backward fills a zero tensor of the whole
        # of gates_x per frame (a fifth of a demo update's time); unbind's stacks once
        for z in gates_x.unbind(1):
            if h is not None:
                z = z + F.conv2d(h, w_hidden, padding=conv.padding)
            h, c = lstm_gates(z, c)
        return torch.relu(self.project(h.flatten(1)))
