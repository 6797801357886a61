"""The left-right comparative branch: compare a view's disparity with the other view's, warped into it."""
from __future__ import annotations

import torch
from torch import Tensor, nn

from .warp import left_to_right, right_to_left


def induced_disparities(disp_left: Tensor, disp_right: Tensor) -> tuple[Tensor, Tensor]:
    """``(D'_left, D'_right)``: each view's disparity as predicted by the other view (the paper's comparative branch)."""
    return right_to_left(disp_left, disp_right), left_to_right(disp_right, disp_left)


def consistency_error(disp: Tensor, induced: Tensor) -> Tensor:
    """Hand-made error map in [0, 1) for the "w/o atten" ablation: ``1 - exp(-|D - D'|)``.

    A monotone map of the left-right difference ``|D - D'|`` (0 where the views agree) kept in [0, 1) so it can
    stand in for the learned map as the next step's input and as the published attention image.
    """
    return 1.0 - torch.exp(-(disp - induced).abs())


def consistency_maps(disp_left: Tensor, disp_right: Tensor) -> tuple[Tensor, Tensor]:
    """Both views' :func:`consistency_error` maps against the other view's disparity warped in."""
    i_l, i_r = induced_disparities(disp_left, disp_right)
    return consistency_error(disp_left, i_l), consistency_error(disp_right, i_r)


COMPARATIVE_INITS = ("random", "consistency")


class ComparativeBranch(nn.Module):
    """concat(D, D') -> 3x3 conv -> ReLU -> 3x3 conv -> sigmoid: the learned error (attention) map of a view.

    Disparities are divided by ``num_disparities`` so the convolutions see values in [0, 1] whatever the range.
    No supervision reaches this branch directly; it learns through the disparity losses of later steps.
    """

    def __init__(self, num_disparities: int, channels: int = 16, init: str = "random") -> None:
        super().__init__()
        if init not in COMPARATIVE_INITS:
            raise ValueError(f"comparative_init must be one of {', '.join(COMPARATIVE_INITS)}, got {init!r}")
        if init == "consistency" and channels < 2:
            raise ValueError("comparative_init consistency needs comparative_channels >= 2")
        self.scale = 1.0 / float(num_disparities)
        self.conv1 = nn.Conv2d(2, channels, 3, padding=1)
        self.conv2 = nn.Conv2d(channels, 1, 3, padding=1)
        if init == "consistency":
            self._init_as_consistency_check(float(num_disparities))

    @torch.no_grad()
    def _init_as_consistency_check(self, num_disparities: float, gain: float = 4.5, offset: float = 4.0) -> None:
        """Start as a left-right check: ``sigmoid(gain * |D - D'| - offset)`` (0.02 where the views agree, 0.6 at
        1 px, 0.99 at 2 px), from two channels holding ``relu(+-(D - D'))``; the other channels start with no
        say (zero weights out), so training begins from the check and learns what to add to it."""
        w = gain * num_disparities  # undoes the 1 / num_disparities input scale
        for conv in (self.conv1, self.conv2):
            conv.weight.zero_()
            conv.bias.zero_()
        self.conv1.weight[0, 0, 1, 1], self.conv1.weight[0, 1, 1, 1] = w, -w
        self.conv1.weight[1, 0, 1, 1], self.conv1.weight[1, 1, 1, 1] = -w, w
        nn.init.normal_(self.conv1.weight[2:], std=0.1)  # the rest: free features, not yet read by conv2
        self.conv2.weight[0, 0, 1, 1] = self.conv2.weight[0, 1, 1, 1] = 1.0
        self.conv2.bias.fill_(-offset)

    def forward(self, disp: Tensor, induced: Tensor) -> Tensor:
        x = torch.cat([disp, induced], dim=1) * self.scale
        return torch.sigmoid(self.conv2(torch.relu(self.conv1(x))))
