"""Coarse-to-fine LRCR: the recurrent refinement at a resolution where any disparity range fits fixed levels.

A preset with ``coarse_lrcr`` computes its cost volume at its working resolution with as many levels as its
range needs there, pools that volume by a power-of-two factor ``f`` in disparity, height and width until at most
``levels`` disparities remain (padding the rest with the worst cost), runs the LRCR on the pooled volume, and
reads the refined coarse disparity back into the working-resolution volume: the best cost within ``radius``
levels of the upsampled coarse estimate, with a parabola sub-pixel fit. One set of LRCR weights then serves any
range: 256 px at half resolution is 128 levels, pooled by 4 to 32.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor

from ..settings import Settings
from .disparity import parabola_subpixel


@dataclass
class CoarseConfig(Settings):
    """``levels``: disparities the LRCR sees; ``min_pool``: the smallest pooling factor (the LRCR never runs
    finer than working resolution / ``min_pool``); ``radius``: the fine read-out's window, in levels of the
    working resolution, around the upsampled coarse disparity (0 means ``f``, the pooling factor)."""

    SECTION: ClassVar[str] = "coarse_lrcr"

    levels: int = 32
    min_pool: int = 2
    radius: int = 0

    def __post_init__(self) -> None:
        if self.levels < 2:
            raise ValueError(f"levels must be at least 2, got {self.levels}")
        if self.min_pool < 1 or self.min_pool & (self.min_pool - 1):
            raise ValueError(f"min_pool must be a power of two >= 1, got {self.min_pool}")
        if self.radius < 0:
            raise ValueError(f"radius must be >= 0, got {self.radius}")

    def pool_factor(self, num_disparities: int) -> int:
        """Smallest power of two >= ``min_pool`` that brings ``num_disparities`` down to at most ``levels``."""
        return max(self.min_pool, 1 << max(0, math.ceil(math.log2(num_disparities / self.levels))))

    def window(self, factor: int) -> int:
        return self.radius or factor


def pool_volume(volume: Tensor, factor: int, levels: int) -> Tensor:
    """(B, D, H, W) cost volume -> (B, levels, ceil(H / f), ceil(W / f)).

    Each coarse level ``k`` is the minimum over the fine levels ``k f .. k f + f - 1`` (a match anywhere in the
    group counts), each coarse pixel the mean over its ``f x f`` block (partial blocks at the border average what
    they have). Levels past ``ceil(D / f)`` are filled with each pixel's worst cost.
    """
    b, dnum, h, w = volume.shape
    coarse_levels = -(-dnum // factor)
    if coarse_levels > levels:
        raise ValueError(f"{dnum} levels pooled by {factor} are {coarse_levels}, more than the {levels} the LRCR has")
    worst = volume.amax(dim=1, keepdim=True)
    if factor > 1:
        extra = coarse_levels * factor - dnum
        if extra:
            volume = torch.cat([volume, worst.expand(b, extra, h, w)], 1)
        volume = volume.view(b, coarse_levels, factor, h, w).amin(dim=2)
        volume = F.avg_pool2d(volume, factor, ceil_mode=True)
        worst = F.avg_pool2d(worst, factor, ceil_mode=True)
    if coarse_levels < levels:
        volume = torch.cat([volume, worst.expand(-1, levels - coarse_levels, -1, -1)], 1)
    return volume.contiguous()


def upsample_coarse_disparity(coarse: Tensor, factor: int, size: tuple[int, int]) -> Tensor:
    """(B, 1, h, w) disparity in pooled levels -> (B, 1, H, W) in working-resolution levels.

    Level ``k`` pooled the fine levels ``k f .. k f + f - 1``, whose centre is ``k f + (f - 1) / 2``; pixels are
    placed the same way by bilinear resampling with half-pixel centres.
    """
    if factor == 1 and tuple(coarse.shape[-2:]) == tuple(size):
        return coarse
    up = F.interpolate(coarse, scale_factor=factor, mode="bilinear", align_corners=False)[..., : size[0], : size[1]]
    return up * factor + (factor - 1) / 2.0


def guided_disparity(volume: Tensor, guide: Tensor, radius: int, subpixel: bool = True) -> Tensor:
    """The lowest cost of ``volume`` (B, D, H, W) within ``round(guide) +- radius`` levels, per pixel, with a
    parabola sub-pixel fit around it when ``subpixel``. ``guide`` is (B, 1, H, W) in the volume's levels."""
    dnum = volume.shape[1]
    centre = guide.round().long().clamp(0, dnum - 1)
    offsets = torch.arange(-radius, radius + 1, device=volume.device).view(1, -1, 1, 1)
    idx = centre + offsets
    inside = (idx >= 0) & (idx < dnum)
    window = torch.gather(volume, 1, idx.clamp(0, dnum - 1)).masked_fill(~inside, float("inf"))
    best = torch.gather(idx, 1, window.argmin(dim=1, keepdim=True)).clamp(0, dnum - 1).to(volume.dtype)
    return parabola_subpixel(volume, best) if subpixel else best
