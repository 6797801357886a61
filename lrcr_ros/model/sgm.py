"""Semi-global aggregation of a cost volume (Hirschmueller 2008), the aggregation MC-CNN's own pipeline uses.

For each path direction r the aggregated cost is
``L_r(p, d) = C(p, d) + min(L_r(p-r, d), L_r(p-r, d+-1) + P1, min_k L_r(p-r, k) + P2) - min_k L_r(p-r, k)``
and the result is the mean over the four paths (left, right, up, down). P2 is divided by ``1 + |dI| / gradient_scale`` across image edges
(when a guide image is given), so disparity jumps are cheap where the image has an edge. Runs on torch tensors,
vectorised across the scanlines of each direction.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import Tensor

from ..settings import Settings


@dataclass
class SGMConfig(Settings):
    """Semi-global aggregation: penalties P1 (one level) and P2 (larger jumps), optionally edge-aware."""

    SECTION: ClassVar[str] = "aggregation"

    enabled: bool = False
    p1: float = 0.2
    p2: float = 1.0
    gradient_scale: float = 0.0  # 0: constant P2; else P2 / (1 + |dI| / gradient_scale) with dI in std units


def _aggregate_rows(cost: Tensor, p1: float, p2: Tensor) -> Tensor:
    """One left-to-right pass over (N, D, W) scanlines; ``p2`` is (N, W) (penalty for entering column x).

    Works on a (W, N, D) copy so that every column is one contiguous block, and updates in place into
    preallocated buffers: the loop runs W small steps, so per-step overhead is what costs.
    """
    n, dnum, w = cost.shape
    cols = cost.permute(2, 0, 1).contiguous()  # (W, N, D)
    pen = p2.t().contiguous().unsqueeze(-1)  # (W, N, 1)
    out = torch.empty_like(cols)
    out[0] = cols[0]
    shifted = cols.new_full((n, dnum + 2), float("inf"))  # prev padded by inf on both sides
    best = torch.empty((n, dnum), dtype=cols.dtype, device=cols.device)
    for x in range(1, w):
        prev = out[x - 1]
        prev_min = prev.min(dim=1, keepdim=True).values
        shifted[:, 1:-1] = prev
        torch.minimum(shifted[:, :-2], shifted[:, 2:], out=best)  # L(d-1), L(d+1)
        best.add_(p1)
        torch.minimum(best, prev, out=best)
        torch.minimum(best, prev_min + pen[x], out=best)
        torch.add(cols[x], best, out=out[x])
        out[x].sub_(prev_min)
    return out.permute(1, 2, 0)


def _edge_penalty(guide: Tensor | None, p2: float, scale: float, axis: int) -> Tensor | None:
    """(B, H, W) P2 map for steps along ``axis`` (-1: x, -2: y)."""
    if guide is None or scale <= 0:
        return None
    g = guide[:, 0]
    diff = (g - g.roll(1, dims=axis)).abs()
    return p2 / (1.0 + diff / scale)


def sgm_aggregate(cost: Tensor, cfg: SGMConfig, guide: Tensor | None = None) -> Tensor:
    """(B, D, H, W) cost -> aggregated cost of the same shape (mean over the path directions)."""
    b, dnum, h, w = cost.shape
    total = torch.zeros_like(cost)
    p2x = _edge_penalty(guide, cfg.p2, cfg.gradient_scale, -1)
    p2y = _edge_penalty(guide, cfg.p2, cfg.gradient_scale, -2)
    # horizontal: scanlines are rows -> (B*H, D, W)
    rows = cost.permute(0, 2, 1, 3).reshape(b * h, dnum, w)
    pen = (p2x if p2x is not None else cost.new_full((b, h, w), cfg.p2)).reshape(b * h, w)
    for flip in (False, True):
        src = rows.flip(-1) if flip else rows
        pn = pen.flip(-1).roll(1, dims=-1) if flip else pen  # penalty of entering x from its predecessor
        agg = _aggregate_rows(src, cfg.p1, pn)
        agg = agg.flip(-1) if flip else agg
        total += agg.reshape(b, h, dnum, w).permute(0, 2, 1, 3)
    # vertical: scanlines are columns -> (B*W, D, H)
    cols = cost.permute(0, 3, 1, 2).reshape(b * w, dnum, h)
    pen = (p2y if p2y is not None else cost.new_full((b, h, w), cfg.p2)).permute(0, 2, 1).reshape(b * w, h)
    for flip in (False, True):
        src = cols.flip(-1) if flip else cols
        pn = pen.flip(-1).roll(1, dims=-1) if flip else pen
        agg = _aggregate_rows(src, cfg.p1, pn)
        agg = agg.flip(-1) if flip else agg
        total += agg.reshape(b, w, dnum, h).permute(0, 2, 3, 1)
    return total / 4.0

