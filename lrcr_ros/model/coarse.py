"""Coarse-to-fine LRCR: the recurrent refinement at a resolution where any disparity range fits fixed levels.

A preset with ``coarse_lrcr`` computes its cost volume at its working resolution with as many levels as its
range needs there, pools that volume by a factor ``f`` (a power of two, or any whole number with ``factors:
integers``) in disparity, height and width until at most ``levels`` disparities remain (padding the rest with
the worst cost), runs the LRCR on the pooled volume, and reads the refined coarse disparity back into the
working-resolution volume: the best cost within ``radius`` levels of the upsampled coarse estimate, with a
parabola sub-pixel fit. One set of LRCR weights then serves any range: 256 px at half resolution is 128
levels, pooled by 4 to 32.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

try:
    import numba
except ImportError:  # pragma: no cover - numba is a pinned requirement; the torch path is the fallback
    numba = None

from ..settings import Settings
from .disparity import parabola_subpixel


FACTOR_KINDS = ("powers_of_two", "integers")


@dataclass
class CoarseConfig(Settings):
    """``levels``: disparities the LRCR sees; ``min_pool``: the smallest pooling factor (the LRCR never runs
    finer than working resolution / ``min_pool``); ``radius``: the fine read-out's window, in levels of the
    working resolution, around the upsampled coarse disparity (0 means ``f``, the pooling factor);
    ``factors``: ``powers_of_two`` (f = 2, 4, 8, ...: what the shipped LRCR trained with) or ``integers`` (the
    smallest whole f: 96 levels pooled by 3 fill all 32, where a power of two would leave 24 at a coarser
    resolution)."""

    SECTION: ClassVar[str] = "coarse_lrcr"

    levels: int = 32
    min_pool: int = 2
    radius: int = 0
    factors: str = "powers_of_two"

    def __post_init__(self) -> None:
        if self.levels < 2:
            raise ValueError(f"levels must be at least 2, got {self.levels}")
        if self.factors not in FACTOR_KINDS:
            raise ValueError(f"factors must be one of {', '.join(FACTOR_KINDS)}, got {self.factors!r}")
        if self.min_pool < 1 or (self.factors == "powers_of_two" and self.min_pool & (self.min_pool - 1)):
            raise ValueError(f"min_pool must be a power of two >= 1 (or any whole number >= 1 with factors: "
                             f"integers), got {self.min_pool}")
        if self.radius < 0:
            raise ValueError(f"radius must be >= 0, got {self.radius}")

    def pool_factor(self, num_disparities: int) -> int:
        """Smallest factor >= ``min_pool`` (a power of two, or a whole number: ``factors``) that brings
        ``num_disparities`` down to at most ``levels``."""
        least = -(-num_disparities // self.levels)
        if self.factors == "powers_of_two":
            least = 1 << max(0, math.ceil(math.log2(least)))
        return max(self.min_pool, least)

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
    if (numba is not None and volume.device.type == "cpu" and not volume.requires_grad
            and volume.dtype == torch.float32 and volume.is_contiguous(memory_format=torch.channels_last)):
        out = np.empty((b, levels, -(-h // factor), -(-w // factor)), np.float32)
        _pool_volume_compiled(volume.permute(0, 2, 3, 1).numpy(), factor, coarse_levels, out)
        return torch.from_numpy(out)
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


def _pool_volume(hwd, factor, coarse_levels, out):  # pragma: no cover - runs compiled
    """:func:`pool_volume` of a channels-last float32 volume ``hwd`` (B, H, W, D) in one pass, parallel over
    coarse rows: per fine pixel the group minima and the worst cost, summed over each block in the order
    ``avg_pool2d`` sums them (rows, then columns), divided by the block's pixel count."""
    n_img, h, w, dnum = hwd.shape
    levels, ch, cw = out.shape[1], out.shape[2], out.shape[3]
    for job in numba.prange(n_img * ch):
        n, cy = job // ch, job % ch
        acc = np.zeros((cw, coarse_levels + 1), np.float32)
        for y in range(cy * factor, min(h, cy * factor + factor)):
            for x in range(w):
                cx = x // factor
                worst = hwd[n, y, x, 0]
                for d in range(1, dnum):
                    worst = max(worst, hwd[n, y, x, d])
                for k in range(coarse_levels):
                    lo = k * factor
                    best = hwd[n, y, x, lo]
                    for d in range(lo + 1, min(dnum, lo + factor)):
                        best = min(best, hwd[n, y, x, d])
                    acc[cx, k] += best
                acc[cx, coarse_levels] += worst
        rows = min(h, cy * factor + factor) - cy * factor
        for cx in range(cw):
            count = np.float32(rows * (min(w, cx * factor + factor) - cx * factor))
            for k in range(coarse_levels):
                out[n, k, cy, cx] = acc[cx, k] / count
            for k in range(coarse_levels, levels):
                out[n, k, cy, cx] = acc[cx, coarse_levels] / count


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
    parabola sub-pixel fit around it when ``subpixel``. ``guide`` is (B, 1, H, W) in the volume's levels.

    CPU tensors without gradients take the compiled path (numba, parallel over rows; free for channels-last
    volumes), others :func:`guided_disparity_torch`; the values are the same (tested)."""
    if numba is not None and volume.device.type == "cpu" and not (volume.requires_grad or guide.requires_grad):
        hwd = volume.detach().float().permute(0, 2, 3, 1).contiguous().numpy()
        centre = guide.detach().float()[:, 0].contiguous().numpy()
        out = np.empty(centre.shape, np.float32)
        _guided_read_out_compiled(hwd, centre, int(radius), bool(subpixel), out)
        return torch.from_numpy(out)[:, None].to(volume.dtype)
    return guided_disparity_torch(volume, guide, radius, subpixel)


def guided_disparity_torch(volume: Tensor, guide: Tensor, radius: int, subpixel: bool = True) -> Tensor:
    """:func:`guided_disparity` in torch (any device, differentiable in the sub-pixel part)."""
    dnum = volume.shape[1]
    centre = guide.round().long().clamp(0, dnum - 1)
    offsets = torch.arange(-radius, radius + 1, device=volume.device).view(1, -1, 1, 1)
    idx = centre + offsets
    inside = (idx >= 0) & (idx < dnum)
    window = torch.gather(volume, 1, idx.clamp(0, dnum - 1)).masked_fill(~inside, float("inf"))
    best = torch.gather(idx, 1, window.argmin(dim=1, keepdim=True)).clamp(0, dnum - 1).to(volume.dtype)
    return parabola_subpixel(volume, best) if subpixel else best


def _guided_read_out(hwd, centre, radius, subpixel, out):  # pragma: no cover - runs compiled
    """``out[n, y, x]``: the first lowest of ``hwd[n, y, x, c - r .. c + r]`` (``c = rint(centre)``, clamped to the
    levels), then the parabola of :func:`~lrcr_ros.model.disparity.parabola_subpixel`, in float32 step by step as
    torch computes it."""
    n_img, h, w, dnum = hwd.shape
    two = np.float32(2.0)
    for job in numba.prange(n_img * h):
        n, y = job // h, job % h
        for x in range(w):
            c = min(max(int(np.rint(centre[n, y, x])), 0), dnum - 1)
            lo, hi = max(c - radius, 0), min(c + radius, dnum - 1)
            best = lo
            best_cost = hwd[n, y, x, lo]
            for d in range(lo + 1, hi + 1):
                if hwd[n, y, x, d] < best_cost:
                    best_cost = hwd[n, y, x, d]
                    best = d
            value = np.float32(best)
            if subpixel and 0 < best < dnum - 1:
                cm, cp = hwd[n, y, x, best - 1], hwd[n, y, x, best + 1]
                curvature = np.float32(np.float32(cp - two * best_cost) + cm)
                if curvature > 1e-9:
                    delta = np.float32(np.float32(cp - cm) / np.float32(two * curvature))
                    value = np.float32(value - min(max(delta, np.float32(-0.5)), np.float32(0.5)))
            out[n, y, x] = value


# compiled lazily on the first call and cached on disk (no fast-math: the values equal the torch path's)
if numba is not None:
    _pool_volume_compiled = numba.njit(parallel=True, cache=True)(_pool_volume)
    _guided_read_out_compiled = numba.njit(parallel=True, cache=True)(_guided_read_out)
