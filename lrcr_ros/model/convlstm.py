"""Convolutional LSTM with peepholes (equation (1) of the paper) and its stacked form."""
from __future__ import annotations

import torch
from torch import Tensor, nn

State = tuple[Tensor, Tensor]  # (H, C)


class ConvLSTMCell(nn.Module):
    """One ConvLSTM layer, equation (1) of the paper::

        i = sig(Wxi*X + Whi*H + Wci o C_prev + bi)
        f = sig(Wxf*X + Whf*H + Wcf o C_prev + bf)
        C = f o C_prev + i o tanh(Wxc*X + Whc*H + bc)
        o = sig(Wxo*X + Who*H + Wco o C + bo)
        H = o o tanh(C)

    ``*`` is a 'same' convolution, ``o`` the element-wise product. The input and hidden convolutions are kept as
    two modules (``conv_x`` with the biases, ``conv_h`` without) so that stage 1 of training (H = C = 0) touches
    only the W_x* weights, as in the paper. Peephole weights are per channel, shape (1, C, 1, 1), so a trained
    cell runs on any image size. Gate order in the convolution outputs: i, f, c, o.
    """

    def __init__(self, in_channels: int, hidden_channels: int, kernel_size: int = 3) -> None:
        super().__init__()
        pad = kernel_size // 2
        self.hidden_channels = hidden_channels
        self.conv_x = nn.Conv2d(in_channels, 4 * hidden_channels, kernel_size, padding=pad)
        self.conv_h = nn.Conv2d(hidden_channels, 4 * hidden_channels, kernel_size, padding=pad, bias=False)
        self.w_ci = nn.Parameter(torch.zeros(1, hidden_channels, 1, 1))
        self.w_cf = nn.Parameter(torch.zeros(1, hidden_channels, 1, 1))
        self.w_co = nn.Parameter(torch.zeros(1, hidden_channels, 1, 1))
        with torch.no_grad():  # forget-gate bias 1: remember by default once recurrence is trained
            self.conv_x.bias[hidden_channels: 2 * hidden_channels].fill_(1.0)

    def zero_state(self, like: Tensor) -> State:
        b, _, h, w = like.shape
        z = like.new_zeros((b, self.hidden_channels, h, w))
        return z, z

    def forward(self, x: Tensor | None, state: State | None = None, x_gates: Tensor | None = None) -> State:
        """One step; ``x_gates`` (``conv_x(x)`` computed by the caller, e.g. split over a fixed part of the
        input) replaces ``x``."""
        gates = self.conv_x(x) if x_gates is None else x_gates
        if state is None:
            h_prev = c_prev = None
        else:
            h_prev, c_prev = state
            gates = gates + self.conv_h(h_prev)
        gi, gf, gc, go = gates.chunk(4, dim=1)
        if c_prev is None:
            i, g = torch.sigmoid(gi), torch.tanh(gc)
            c = i * g
        else:
            i = torch.sigmoid(gi + self.w_ci * c_prev)
            f = torch.sigmoid(gf + self.w_cf * c_prev)
            c = f * c_prev + i * torch.tanh(gc)
        o = torch.sigmoid(go + self.w_co * c)
        return o * torch.tanh(c), c


class StackedConvLSTM(nn.Module):
    """ConvLSTM layers fed one into the next; returns the last hidden state and every layer's state."""

    def __init__(self, in_channels: int, hidden: list[int], kernel_size: int = 3) -> None:
        super().__init__()
        layers = []
        for ch in hidden:
            layers.append(ConvLSTMCell(in_channels, ch, kernel_size))
            in_channels = ch
        self.layers = nn.ModuleList(layers)
        self.out_channels = hidden[-1]

    def forward(self, x: Tensor | None, states: list[State] | None = None,
                first_gates: Tensor | None = None) -> tuple[Tensor, list[State]]:
        """``first_gates``: the first layer's input convolution, precomputed (then ``x`` is not read)."""
        new_states: list[State] = []
        for k, layer in enumerate(self.layers):
            h, c = layer(x, None if states is None else states[k], first_gates if k == 0 else None)
            new_states.append((h, c))
            x = h
        return x, new_states
