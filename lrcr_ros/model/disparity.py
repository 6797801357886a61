"""From cost tensors to disparities: winner-takes-all, soft-argmin (equation (2)), sub-pixel estimates."""
from __future__ import annotations

import torch
from torch import Tensor


def disparity_values(num_disparities: int, like: Tensor) -> Tensor:
    """(1, D, 1, 1) tensor of the disparities 0 .. D-1."""
    return torch.arange(num_disparities, dtype=like.dtype, device=like.device).view(1, -1, 1, 1)


def soft_argmin(cost: Tensor) -> Tensor:
    """``d* = sum_d d * softmax(-c)_d`` over dim 1 of a (B, D, H, W) cost tensor -> (B, 1, H, W)."""
    prob = torch.softmax(-cost, dim=1)
    return (prob * disparity_values(cost.shape[1], cost)).sum(dim=1, keepdim=True)


def winner_takes_all(cost: Tensor) -> Tensor:
    """Integer disparity of the lowest cost, (B, D, H, W) -> (B, 1, H, W) float."""
    return cost.argmin(dim=1, keepdim=True).to(cost.dtype)


def local_soft_argmin(cost: Tensor, radius: int = 2) -> Tensor:
    """Soft-argmin restricted to ``winner +- radius``: sub-pixel precision without blending distant peaks.

    Pixels with two separated modes get the estimate of the stronger one instead of a value in between, which
    is what the bad-N metrics reward. ``radius`` 0 is winner-takes-all.
    """
    dnum = cost.shape[1]
    winner = cost.argmin(dim=1, keepdim=True)
    offsets = torch.arange(-radius, radius + 1, device=cost.device).view(1, -1, 1, 1)
    idx = winner + offsets
    valid = (idx >= 0) & (idx < dnum)
    window = torch.gather(cost, 1, idx.clamp(0, dnum - 1))
    window = window.masked_fill(~valid, float("inf"))
    prob = torch.softmax(-window, dim=1)
    return (prob * idx.to(cost.dtype)).sum(dim=1, keepdim=True)


def parabola_subpixel(cost: Tensor, disparity: Tensor) -> Tensor:
    """MC-CNN's sub-pixel enhancement: fit a parabola through the costs at ``round(d) - 1, round(d), round(d) + 1``.

    ``d_sub = d - (C+ - C-) / (2 (C+ - 2 C + C-))``; left unchanged at the range ends or where the fit is not a
    minimum. ``disparity`` (B, 1, H, W) is rounded to its nearest level first.
    """
    dnum = cost.shape[1]
    d0 = disparity.round().clamp(0, dnum - 1).long()
    dm, dp = (d0 - 1).clamp(0, dnum - 1), (d0 + 1).clamp(0, dnum - 1)
    c0, cm, cp = (torch.gather(cost, 1, i) for i in (d0, dm, dp))
    curvature = cp - 2 * c0 + cm
    ok = (d0 > 0) & (d0 < dnum - 1) & (curvature > 1e-9)
    delta = (cp - cm) / (2 * curvature.clamp_min(1e-9))
    refined = d0.to(cost.dtype) - delta.clamp(-0.5, 0.5)
    return torch.where(ok, refined, disparity)
