"""Left and right matching-cost volumes from one feature pass per view.

Conventions (docs/interfaces.md, "Conventions"), with ``D`` disparity levels ``0 .. D-1``:

* ``C_L[d, y, x] = cost(L(x, y), R(x - d, y))``
* ``C_R[d, y, x] = cost(R(x, y), L(x + d, y)) = C_L[d, y, x + d]``

Costs are ``-similarity`` (lower is better). Entries whose partner pixel falls outside the image get
``invalid_cost`` (by default the worst cost the head can produce), so that a winner-takes-all never picks them.
"""
from __future__ import annotations

import torch
from torch import Tensor

from .cost_net import MatchingCostNet


def dot_cost_volume_naive(left: Tensor, right: Tensor, num_disparities: int, invalid_cost: float = 1.0) -> Tensor:
    """Reference implementation, one slice per disparity: ``-<f_L(x), f_R(x - d)>``. Returns (B, D, H, W)."""
    b, _, h, w = left.shape
    vol = left.new_full((b, num_disparities, h, w), invalid_cost)
    for d in range(min(num_disparities, w)):
        vol[:, d, :, d:] = -(left[:, :, :, d:] * right[:, :, :, : w - d]).sum(dim=1)
    return vol


def dot_cost_volume(
    left: Tensor, right: Tensor, num_disparities: int, invalid_cost: float = 1.0, tile: int | None = None,
    max_chunk_elements: int = 24_000_000,
) -> Tensor:
    """``-<f_L(x), f_R(x - d)>`` for all d, as banded matrix products (compute-bound, no per-disparity temporaries).

    The width is cut into tiles of ``tile`` columns; for each row and tile one (tile x C) @ (C x (tile + D - 1))
    product gives every left/right pair the band needs, and a gather keeps the ``D`` diagonals. Rows are processed
    in chunks so the intermediate stays under ``max_chunk_elements`` values. The products run in the features'
    dtype (bfloat16 features: bfloat16 products with float32 accumulation, :mod:`.precision`) on a channels-last
    view of them (free for channels-last features). The volume is float32 (B, D, H, W) in channels-last memory
    (each pixel's D costs side by side, as SGM scans them; :func:`is_channels_last`). Equal to
    :func:`dot_cost_volume_naive` up to float rounding (tested).
    """
    if left.shape != right.shape:
        raise ValueError(f"feature maps differ in shape: {tuple(left.shape)} vs {tuple(right.shape)}")
    b, c, h, w = left.shape
    dnum = num_disparities
    t = tile or max(16, min(dnum, 64))
    n_tiles = -(-w // t)
    wp = n_tiles * t
    # channels last (B, H, W, C), the left features negated (costs are -similarity); the right padded on the
    # left by D-1 (so x - d >= -(D-1) is addressable) and both on the right up to the tiled width
    left_p = torch.nn.functional.pad(-left.permute(0, 2, 3, 1), (0, 0, 0, wp - w))
    right_p = torch.nn.functional.pad(right.permute(0, 2, 3, 1), (0, 0, dnum - 1, wp - w))
    band = t + dnum - 1
    # gather index: for tile column i and disparity d, right window column j = i + D - 1 - d
    i = torch.arange(t, device=left.device)[:, None]
    d = torch.arange(dnum, device=left.device)[None, :]
    index = (i + dnum - 1 - d).expand(t, dnum)
    out = torch.empty((b, h, n_tiles, t, dnum), dtype=torch.float32, device=left.device)
    rows = max(1, min(h, max_chunk_elements // max(1, b * n_tiles * t * band)))
    for y0 in range(0, h, rows):
        y1 = min(h, y0 + rows)
        lt = left_p[:, y0:y1].reshape(b, y1 - y0, n_tiles, t, c)  # B,h,nT,T,C
        rw = right_p[:, y0:y1].unfold(2, band, t)  # B,h,nT,C,band
        prod = torch.matmul(lt, rw)  # B,h,nT,T,band
        out[:, y0:y1] = torch.gather(prod, 4, index.expand(b, y1 - y0, n_tiles, t, dnum))
    hwd = out.reshape(b, h, wp, dnum)
    if wp != w:
        hwd = hwd[:, :, :w].contiguous()
    return mask_left_border(hwd.permute(0, 3, 1, 2), invalid_cost)


def is_channels_last(volume: Tensor) -> bool:
    """Whether a (B, D, H, W) volume keeps each pixel's D values side by side in memory."""
    return volume.is_contiguous(memory_format=torch.channels_last)


def crop_columns(volume: Tensor, pad: int) -> Tensor:
    """``volume[..., pad:-pad]`` as a compact copy in the volume's own memory layout."""
    fmt = torch.channels_last if is_channels_last(volume) else torch.contiguous_format
    return volume[..., pad:-pad].contiguous(memory_format=fmt)


def cropped_right_volume(left_volume: Tensor, pad: int) -> Tensor:
    """``crop_columns(right_volume_from_left(left_volume), pad)`` by one skewed copy of a channels-last left
    volume: with ``pad >= D - 1`` every partner ``x + d`` of a kept column lies inside the volume."""
    b, dnum, h, w = left_volume.shape
    if pad < dnum - 1 or not is_channels_last(left_volume):
        raise ValueError("cropped_right_volume needs a channels-last volume and pad >= D - 1")
    return _skewed_copy(left_volume.permute(0, 2, 3, 1), pad, w - 2 * pad)


def _skewed_copy(hwd: Tensor, first: int, width: int) -> Tensor:
    """``out[d, y, x] = hwd[y, first + x + d, d]`` for ``x < width``, channels-last: one strided copy of a
    compact (B, H, W, D) tensor (the caller keeps ``first + width - 1 + D - 1`` inside its width)."""
    b, h, _, dnum = hwd.shape
    s = hwd.stride()  # hwd[y, first + x + d, d] sits at y s1 + (first + x) s2 + d (s2 + 1)
    skewed = hwd.as_strided((b, h, width, dnum), (s[0], s[1], s[2], s[2] + 1), hwd.storage_offset() + first * s[2])
    return skewed.contiguous().permute(0, 3, 1, 2)


def mask_left_border(volume: Tensor, invalid_cost: float) -> Tensor:
    """Set ``C_L[d, :, x]`` for ``x < d`` (partner left of the right image) to ``invalid_cost``, in place."""
    w = volume.shape[-1]
    for d in range(1, volume.shape[1]):  # d >= W: the whole slice has no partner
        volume[:, d, :, : min(d, w)] = invalid_cost
    return volume


def right_volume_from_left(left_volume: Tensor, invalid_cost: float) -> Tensor:
    """``C_R[d, y, x] = C_L[d, y, x + d]``; entries with ``x + d >= W`` get ``invalid_cost``. A channels-last
    volume gives a channels-last one, by one skewed copy; others one copy per disparity."""
    b, dnum, h, w = left_volume.shape
    if is_channels_last(left_volume):
        padded = torch.nn.functional.pad(left_volume.permute(0, 2, 3, 1), (0, 0, 0, dnum), value=invalid_cost)
        return _skewed_copy(padded, 0, w)
    right = left_volume.new_full((b, dnum, h, w), invalid_cost)
    for d in range(min(dnum, w)):
        right[:, d, :, : w - d] = left_volume[:, d, :, d:]
    return right


def decision_cost_volume(
    net: MatchingCostNet, left: Tensor, right: Tensor, num_disparities: int, invalid_cost: float = 0.0,
    max_chunk_elements: int = 16_000_000,
) -> Tensor:
    """Cost volume of a decision (hybrid / accurate) head: ``-P(match | f_L(x), f_R(x - d))`` for all d."""
    assert net.decision is not None
    proj_l, proj_r = net.decision.project(left.float(), right.float())
    b, hid, h, w = proj_l.shape
    vol = left.new_full((b, num_disparities, h, w), invalid_cost)
    rows = max(1, min(h, max_chunk_elements // max(1, b * hid * w)))
    for y0 in range(0, h, rows):
        y1 = min(h, y0 + rows)
        pl, pr = proj_l[:, :, y0:y1], proj_r[:, :, y0:y1]
        for d in range(min(num_disparities, w)):
            vol[:, d, y0:y1, d:] = -net.decision.finish(pl[..., d:] + pr[..., : w - d])[:, 0]
    return vol


# the worst cost each head can produce, given to entries without a partner: -(-1) for the cosine (fast) head,
# -(0) for a decision head's probability, their mean for the hybrid head
INVALID_COST = {"fast": 1.0, "decision": 0.0, "hybrid": 0.5}


def cost_volumes(
    net: MatchingCostNet, left_features: Tensor, right_features: Tensor, num_disparities: int, head: str = "auto",
    crop: int = 0,
) -> tuple[Tensor, Tensor]:
    """Both views' cost volumes from one feature map per view. ``head``: fast | decision | hybrid | auto.

    Features of any float dtype and memory format (:mod:`.precision`); the volumes are float32 (the fast
    head's in channels-last memory, :func:`dot_cost_volume`). ``crop`` cuts that many columns off both sides of
    both volumes (the border padding of :meth:`StereoModel.features`). ``hybrid`` (Shaked & Wolf) averages the
    fast and the decision costs; ``auto`` uses the decision head when the network has one (MC-CNN accurate,
    highway hybrid) and the fast head otherwise.
    """
    if head == "auto":
        head = "decision" if net.decision is not None and not net.normalises_features else (
            "hybrid" if net.decision is not None else "fast")
    if head not in INVALID_COST:
        raise ValueError(f"unknown cost head {head!r}; expected fast, decision, hybrid or auto")
    if head == "fast":
        left_vol = dot_cost_volume(left_features, right_features, num_disparities, INVALID_COST["fast"])
    else:
        if net.decision is None:
            raise ValueError(f"head {head!r} needs a cost network with a decision network ({net.spec.kind} has none)")
        left_vol = decision_cost_volume(net, left_features, right_features, num_disparities, INVALID_COST["decision"])
        if head == "hybrid":
            fast = dot_cost_volume(left_features, right_features, num_disparities, INVALID_COST["fast"])
            left_vol = mask_left_border(0.5 * (left_vol + fast), INVALID_COST["hybrid"])
    if crop and crop >= num_disparities - 1 and is_channels_last(left_vol):
        return crop_columns(left_vol, crop), cropped_right_volume(left_vol, crop)
    right_vol = right_volume_from_left(left_vol, INVALID_COST[head])
    return (crop_columns(left_vol, crop), crop_columns(right_vol, crop)) if crop else (left_vol, right_vol)
