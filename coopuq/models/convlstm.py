"""Convolutional LSTM cell: the spatiotemporal encoder of the SOGMP++ backbone.

One call advances the recurrence by one time step, so a forecast rollout can keep the state
and feed each forecast back as the next input instead of re-encoding the history.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn


class LSTMState(NamedTuple):
    """Hidden and cell maps of a ConvLSTM, each (B, C, S, S)."""

    h: Tensor
    c: Tensor

    def repeat(self, m: int) -> LSTMState:
        """The state of M copies of the batch, sample-major: (M·B, C, S, S)."""
        return LSTMState(self.h.repeat(m, 1, 1, 1), self.c.repeat(m, 1, 1, 1))


def lstm_gates(z: Tensor, c: Tensor) -> LSTMState:
    """The LSTM update from the stacked gate pre-activations.

    z: (B, 4C, S, S) convolution of [x_t, h_{t−1}], split into input, forget, output gates and
    the candidate; c: (B, C, S, S) the previous cell map. Returns the new (h_t, c_t).
    """
    i, f, o, g = torch.chunk(z, 4, dim=1)
    c_next = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
    h_next = torch.sigmoid(o) * torch.tanh(c_next)
    return LSTMState(h_next, c_next)


class ConvLSTMCell(nn.Module):
    """ConvLSTM cell (Shi et al., 2015) with one convolution for all four gates.

    input (B, in_channels, S, S), state (B, hidden, S, S) each → new state; the spatial size
    is kept (same padding).
    """

    def __init__(self, in_channels: int, hidden: int, kernel: int = 3):
        super().__init__()
        if kernel % 2 != 1:
            raise ValueError(f"kernel must be odd to keep the grid size, got {kernel}")
        self.in_channels, self.hidden = in_channels, hidden
        self.conv = nn.Conv2d(in_channels + hidden, 4 * hidden, kernel, padding=kernel // 2)

    def initial_state(self, x: Tensor) -> LSTMState:
        """Zero state matching the batch and grid of x (B, ·, S, S)."""
        b, _, height, width = x.shape
        zeros = x.new_zeros(b, self.hidden, height, width)
        return LSTMState(zeros, zeros)

    def forward(self, x: Tensor, state: LSTMState | None = None) -> LSTMState:
        if state is None:
            state = self.initial_state(x)
        return lstm_gates(self.conv(torch.cat([x, state.h], dim=1)), state.c)
