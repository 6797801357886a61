"""The left-right comparative branch: compare a view's disparity with the other view's, warped into it."""
from __future__ import annotations

import torch
from torch import Tensor, nn

from .warp import left_to_right, right_to_left


def induced_disparities(disp_left: Tensor, disp_right: Tensor) -> tuple[Tensor, Tensor]:
    """``(D'_left, D'_right)``: each view's disparity as predicted by the other view (SPEC section 2)."""
    return right_to_left(disp_left, disp_right), left_to_right(disp_right, disp_left)


def consistency_error(disp: Tensor, induced: Tensor) -> Tensor:
    """Hand-made error map in [0, 1) for the "w/o atten" ablation: ``1 - exp(-|D - D'|)``.

    A monotone map of the left-right difference ``|D - D'|`` (0 where the views agree) kept in [0, 1) so it can
    stand in for the learned map as the next step's input and as the published attention image.
    """
    return 1.0 - torch.exp(-(disp - induced).abs())


class ComparativeBranch(nn.Module):
    """concat(D, D') -> 3x3 conv -> ReLU -> 3x3 conv -> sigmoid: the learned error (attention) map of a view.

    Disparities are divided by ``num_disparities`` so the convolutions see values in [0, 1] whatever the range.
    No supervision reaches this branch directly; it learns through the disparity losses of later steps.
    """

    def __init__(self, num_disparities: int, channels: int = 16) -> None:
        super().__init__()
        self.scale = 1.0 / float(num_disparities)
        self.conv1 = nn.Conv2d(2, channels, 3, padding=1)
        self.conv2 = nn.Conv2d(channels, 1, 3, padding=1)

    def forward(self, disp: Tensor, induced: Tensor) -> Tensor:
        x = torch.cat([disp, induced], dim=1) * self.scale
        return torch.sigmoid(self.conv2(torch.relu(self.conv1(x))))
