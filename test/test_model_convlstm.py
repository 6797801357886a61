"""ConvLSTM cell (equation (1) with peepholes) against a hand computation in numpy."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from lrcr_ros.model.convlstm import ConvLSTMCell, StackedConvLSTM

torch.set_num_threads(1)


def _sig(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _conv_same(x: np.ndarray, w: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    """'same' cross-correlation with zero padding: x (Cin, H, W), w (Cout, Cin, k, k) -> (Cout, H, W)."""
    cout, cin, k, _ = w.shape
    pad = k // 2
    _, h, wd = x.shape
    xp = np.pad(x, ((0, 0), (pad, pad), (pad, pad)))
    out = np.zeros((cout, h, wd))
    for o in range(cout):
        for c in range(cin):
            for dy in range(k):
                for dx in range(k):
                    out[o] += w[o, c, dy, dx] * xp[c, dy: dy + h, dx: dx + wd]
        if b is not None:
            out[o] += b[o]
    return out


def _hand_cell(x, h_prev, c_prev, wx, bx, wh, wci, wcf, wco):
    """Equation (1) gate by gate (gate order i, f, c, o in the stacked convolution weights)."""
    n = h_prev.shape[0]
    gx = _conv_same(x, wx, bx)
    gh = _conv_same(h_prev, wh)
    sl = [slice(g * n, (g + 1) * n) for g in range(4)]
    pc = lambda w: w.reshape(n, 1, 1)  # noqa: E731 - per-channel peephole broadcast
    i = _sig(gx[sl[0]] + gh[sl[0]] + pc(wci) * c_prev)
    f = _sig(gx[sl[1]] + gh[sl[1]] + pc(wcf) * c_prev)
    c = f * c_prev + i * np.tanh(gx[sl[2]] + gh[sl[2]])
    o = _sig(gx[sl[3]] + gh[sl[3]] + pc(wco) * c)
    return o * np.tanh(c), c


def _set_cell(cell: ConvLSTMCell, wx, bx, wh, wci, wcf, wco) -> None:
    with torch.no_grad():
        cell.conv_x.weight.copy_(torch.as_tensor(wx))
        cell.conv_x.bias.copy_(torch.as_tensor(bx))
        cell.conv_h.weight.copy_(torch.as_tensor(wh))
        cell.w_ci.copy_(torch.as_tensor(wci).view(1, -1, 1, 1))
        cell.w_cf.copy_(torch.as_tensor(wcf).view(1, -1, 1, 1))
        cell.w_co.copy_(torch.as_tensor(wco).view(1, -1, 1, 1))


def test_1x1_cell_matches_scalar_hand_computation() -> None:
    """One input channel, one hidden channel, 1x1 kernels: every gate written out as scalars."""
    cell = ConvLSTMCell(1, 1, kernel_size=1).double()
    # conv_x weights per gate (i, f, c, o), conv_x biases, conv_h weights, peepholes
    wxi, wxf, wxc, wxo = 0.5, -0.3, 0.8, 0.2
    bi, bf, bc, bo = 0.1, 0.4, -0.2, 0.05
    whi, whf, whc, who = -0.6, 0.7, 0.3, -0.4
    wci, wcf, wco = 0.9, -0.5, 1.2
    _set_cell(cell, np.array([wxi, wxf, wxc, wxo]).reshape(4, 1, 1, 1), np.array([bi, bf, bc, bo]),
              np.array([whi, whf, whc, who]).reshape(4, 1, 1, 1), np.array([wci]), np.array([wcf]), np.array([wco]))
    x, h, c = 1.5, -0.7, 0.6
    i = _sig(wxi * x + whi * h + wci * c + bi)
    f = _sig(wxf * x + whf * h + wcf * c + bf)
    c_new = f * c + i * np.tanh(wxc * x + whc * h + bc)
    o = _sig(wxo * x + who * h + wco * c_new + bo)
    h_new = o * np.tanh(c_new)
    t = lambda v: torch.full((1, 1, 1, 1), v, dtype=torch.float64)  # noqa: E731
    h_out, c_out = cell(t(x), (t(h), t(c)))
    assert c_out.item() == pytest.approx(c_new, abs=1e-12)
    assert h_out.item() == pytest.approx(h_new, abs=1e-12)
    # the peepholes really are in play: zeroing one changes the result
    with torch.no_grad():
        cell.w_co.zero_()
    assert abs(cell(t(x), (t(h), t(c)))[0].item() - h_new) > 1e-3


def test_3x3_two_channel_cell_matches_numpy() -> None:
    """2 input channels, 2 hidden channels, 3x3 kernels, non-zero H_prev, C_prev and peepholes, 5x6 image."""
    rng = np.random.default_rng(0)
    cin, n, k = 2, 2, 3
    wx = rng.normal(0, 0.4, (4 * n, cin, k, k))
    bx = rng.normal(0, 0.2, 4 * n)
    wh = rng.normal(0, 0.4, (4 * n, n, k, k))
    wci, wcf, wco = rng.normal(0, 0.8, n), rng.normal(0, 0.8, n), rng.normal(0, 0.8, n)
    x = rng.normal(0, 1, (cin, 5, 6))
    h_prev = rng.normal(0, 0.5, (n, 5, 6))
    c_prev = rng.normal(0, 1.0, (n, 5, 6))
    cell = ConvLSTMCell(cin, n, kernel_size=k).double()
    _set_cell(cell, wx, bx, wh, wci, wcf, wco)
    h_ref, c_ref = _hand_cell(x, h_prev, c_prev, wx, bx, wh, wci, wcf, wco)
    tt = lambda a: torch.as_tensor(a)[None]  # noqa: E731
    with torch.no_grad():
        h_out, c_out = cell(tt(x), (tt(h_prev), tt(c_prev)))
    np.testing.assert_allclose(c_out[0].numpy(), c_ref, atol=1e-12)
    np.testing.assert_allclose(h_out[0].numpy(), h_ref, atol=1e-12)


def test_no_state_equals_zero_state() -> None:
    """The first step (state None) is the cell with H = C = 0: the forget gate and W_h* play no part."""
    torch.manual_seed(1)
    cell = ConvLSTMCell(3, 4).double()
    with torch.no_grad():
        for p in (cell.w_ci, cell.w_cf, cell.w_co):
            p.normal_()
    x = torch.randn(2, 3, 7, 9, dtype=torch.float64)
    h0, c0 = cell(x, None)
    zeros = cell.zero_state(x.new_zeros(2, 4, 7, 9))
    h1, c1 = cell(x, zeros)
    torch.testing.assert_close(h0, h1)
    torch.testing.assert_close(c0, c1)
    with torch.no_grad():
        cell.conv_h.weight.normal_()
    torch.testing.assert_close(cell(x, None)[0], h0)


def test_cell_works_on_any_image_size() -> None:
    """Peepholes are per channel (1, C, 1, 1), so one cell runs on different sizes."""
    cell = ConvLSTMCell(2, 3)
    assert cell.w_ci.shape == (1, 3, 1, 1)
    for h, w in ((4, 5), (9, 13)):
        out, c = cell(torch.randn(1, 2, h, w))
        assert out.shape == c.shape == (1, 3, h, w)


def test_stacked_layers_feed_one_into_the_next() -> None:
    torch.manual_seed(2)
    stack = StackedConvLSTM(3, [4, 5, 2]).double()
    x = torch.randn(1, 3, 6, 8, dtype=torch.float64)
    states = [(torch.randn(1, c, 6, 8, dtype=torch.float64), torch.randn(1, c, 6, 8, dtype=torch.float64))
              for c in (4, 5, 2)]
    out, new_states = stack(x, states)
    y = x
    for layer, st, (h_new, c_new) in zip(stack.layers, states, new_states):
        h, c = layer(y, st)
        torch.testing.assert_close(h, h_new)
        torch.testing.assert_close(c, c_new)
        y = h
    torch.testing.assert_close(out, y)
    assert stack.out_channels == 2 and out.shape == (1, 2, 6, 8)
