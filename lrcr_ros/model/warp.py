"""Horizontal warping of one view's disparity into the other view's coordinates (bilinear along the row)."""
from __future__ import annotations

import torch
from torch import Tensor


def sample_rows(values: Tensor, x_coords: Tensor) -> Tensor:
    """Sample (B, C, H, W) ``values`` at per-pixel column coordinates (B, 1, H, W), linear along the row.

    Coordinates outside the image are clamped to the border (replicate), which is what an occluded border needs.
    """
    b, c, h, w = values.shape
    x = x_coords.clamp(0, w - 1)
    x0 = x.floor()
    frac = x - x0
    i0 = x0.long()
    i1 = (i0 + 1).clamp(max=w - 1)
    v0 = torch.gather(values, 3, i0.expand(b, c, h, w))
    v1 = torch.gather(values, 3, i1.expand(b, c, h, w))
    return v0 * (1 - frac) + v1 * frac


def column_grid(like: Tensor) -> Tensor:
    """(1, 1, 1, W) tensor of column indices."""
    return torch.arange(like.shape[-1], dtype=like.dtype, device=like.device).view(1, 1, 1, -1)


def right_to_left(disp_left: Tensor, disp_right: Tensor) -> Tensor:
    """``D'_left(x) = D_right(x - D_left(x))``: the right view's disparity seen from the left view."""
    return sample_rows(disp_right, column_grid(disp_left) - disp_left)


def left_to_right(disp_right: Tensor, disp_left: Tensor) -> Tensor:
    """``D'_right(x) = D_left(x + D_right(x))``: the left view's disparity seen from the right view."""
    return sample_rows(disp_left, column_grid(disp_right) + disp_right)


def warp_image_right_to_left(right_image: Tensor, disp_left: Tensor) -> Tensor:
    """Reconstruct the left image from the right one: ``L~(x) = R(x - D_left(x))``."""
    return sample_rows(right_image, column_grid(disp_left) - disp_left)
