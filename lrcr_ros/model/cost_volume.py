"""Left and right matching-cost volumes from one feature pass per view.

Conventions (docs/interfaces.md, "Conventions"), with ``D`` disparity levels ``0 .. D-1``:

* ``C_L[d, y, x] = cost(L(x, y), R(x - d, y))``
* ``C_R[d, y, x] = cost(R(x, y), L(x + d, y)) = C_L[d, y, x + d]``

Costs are ``-similarity`` (lower is better). Entries whose partner pixel falls outside the image get
``invalid_cost`` (by default the worst cost the head can produce), so that a winner-takes-all never picks them.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch
from torch import Tensor

try:
    import numba
except ImportError:  # pragma: no cover - numba is a pinned requirement; the torch path is the fallback
    numba = None

from ..runtime import volume_buffer
from .cost_net import MatchingCostNet
from .precision import bfloat16_bits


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


@lru_cache(maxsize=64)  # pure in two ints, asked for twice per frame (features and volume)
def one_sided_layout(width: int, num_disparities: int) -> tuple[int, int]:
    """(tile, feature width) of the one-sided layout of :func:`one_sided_cost_volumes` for images ``width``
    wide: tiles of at least ``D - 1`` columns, as many as cover the ``W + D - 1`` left columns the two volumes
    read, chosen to waste the fewest feature columns (weighed against the products' cost, which grows with
    the tile)."""
    lead = num_disparities - 1
    span = width + lead
    best = None
    for tile in range(max(lead, 16), 2 * max(lead, 16) + 1):
        n_tiles = -(-span // tile)
        cost = n_tiles * tile + n_tiles * tile * tile / 2300.0  # feature columns + the products, as columns
        if best is None or cost < best[0]:
            best = (cost, tile, n_tiles * tile)
    return best[1], best[2]


def one_sided_cost_volumes(left: Tensor, right: Tensor, num_disparities: int, width: int,
                           invalid_cost: float = 1.0) -> tuple[Tensor, Tensor]:
    """Both views' fast-head volumes ``-<f_L, f_R>`` of images ``width`` wide, from features with one-sided
    border padding: ``left`` column ``c`` is ``x = c`` (the left image extended on its right), ``right``
    column ``c`` is ``x = c - (D - 1)`` (the right image extended on its left); both (B, C, H, Wf) with
    ``Wf >= W + D - 1``. Every partner of a pixel then lies inside the other view's features (StereoSGBM's
    border handling, :meth:`StereoModel.features`). Returns float32 (B, D, H, W) channels-last volumes.

    CPU tensors without gradients take the fused path (:func:`_fused_one_sided_volumes`), others
    :func:`dot_cost_volume` on the two-sided frame; the values are equal (tested).
    """
    lead = num_disparities - 1
    if left.shape != right.shape:
        raise ValueError(f"feature maps differ in shape: {tuple(left.shape)} vs {tuple(right.shape)}")
    if left.shape[-1] < width + lead:
        raise ValueError(f"one-sided features of {left.shape[-1]} columns are narrower than {width} + {lead}")
    if numba is not None and left.device.type == "cpu" and not (left.requires_grad or right.requires_grad):
        return _fused_one_sided_volumes(left, right, num_disparities, width)
    both_l, both_r = two_sided_frame(left, right, num_disparities, width)
    vol = dot_cost_volume(both_l, both_r, num_disparities, invalid_cost)
    return crop_columns(vol, lead), cropped_right_volume(vol, lead)


def two_sided_frame(left: Tensor, right: Tensor, num_disparities: int, width: int) -> tuple[Tensor, Tensor]:
    """One-sided features (:func:`one_sided_cost_volumes`) -> both views over ``x = -(D-1) .. W + D - 2``,
    zeros in the columns no kept entry reads: the frame :func:`cost_volumes` ``(crop=D-1)`` takes."""
    lead = num_disparities - 1
    both_l = torch.nn.functional.pad(left[..., : width + lead], (lead, 0))
    both_r = torch.nn.functional.pad(right[..., : width + lead], (0, lead))
    return both_l, both_r


def _fused_one_sided_volumes(left: Tensor, right: Tensor, dnum: int, width: int,
                             max_chunk_elements: int = 2_000_000) -> tuple[Tensor, Tensor]:
    """:func:`one_sided_cost_volumes` as aligned tile products and one compiled pass that writes both volumes.

    With tiles of ``T >= D - 1`` columns, the right columns a left tile ``k`` needs (``x - d``) lie in the
    right tiles ``k`` and ``k + 1``. All tiles of a view form one flat batch (free for channels-last features
    as wide as :func:`one_sided_layout` makes them; others are copied into that layout once): two batched
    (T x C) @ (C x T) products, tile ``g`` with right tile ``g`` and ``g + 1``, give every similarity (the
    second half of a row's last tile, which pairs with the next row, is never read). The compiled pass reads
    the diagonals out of them straight into the left and the right channels-last volumes (no gather, crop
    or skewed copy)."""
    b, c, h, wf = left.shape
    w = width
    t, tiled = one_sided_layout(w, dnum)
    row_tiles = tiled // t
    lt, rt = (v.permute(0, 2, 3, 1) for v in (left, right))  # B,H,Wf,C: views of channels-last features
    if wf != tiled or not (lt.is_contiguous() and rt.is_contiguous()):
        lt, rt = (_tile_rows(v[:, :, : w + dnum - 1], tiled) for v in (lt, rt))
    lt, rt = lt.reshape(-1, t, c), rt.reshape(-1, t, c).transpose(1, 2)  # (B H nT, T, C), (B H nT, C, T)
    n_flat = lt.shape[0]
    vol_l, vol_r = volume_buffer((b, h, w, dnum)), volume_buffer((b, h, w, dnum))  # lrcr_ros/runtime.py
    flat_l, flat_r = vol_l.view(b * h, w, dnum), vol_r.view(b * h, w, dnum)
    rows = max(1, min(b * h, max_chunk_elements // max(1, row_tiles * 2 * t * t)))
    chunk = torch.empty((2, rows * row_tiles, t, t), dtype=left.dtype)  # one buffer for every chunk
    for r0 in range(0, b * h, rows):
        r1 = min(b * h, r0 + rows)
        g0, g1 = r0 * row_tiles, r1 * row_tiles
        prod = chunk[:, : g1 - g0]
        torch.bmm(lt[g0:g1], rt[g0:g1], out=prod[0])
        g2 = min(g1, n_flat - 1)  # the very last tile has no g + 1 (its second half is never read)
        torch.bmm(lt[g0:g2], rt[g0 + 1:g2 + 1], out=prod[1, : g2 - g0])
        prod[1, g2 - g0:] = 0
        prod = prod.view(2, r1 - r0, row_tiles, t, t)
        out_l, out_r = flat_l[r0:r1].numpy(), flat_r[r0:r1].numpy()
        if left.dtype == torch.bfloat16:
            _band_volumes_bf16_compiled(bfloat16_bits(prod), dnum, out_l, out_r)
        else:
            _band_volumes_compiled(prod.float().numpy(), dnum, out_l, out_r)
    return vol_l.permute(0, 3, 1, 2), vol_r.permute(0, 3, 1, 2)


def _tile_rows(hwc: Tensor, width: int) -> Tensor:
    """A compact (B, H, width, C) copy of ``hwc`` (B, H, w <= width, C), zeros in the columns past ``w``."""
    b, h, w, c = hwc.shape
    out = hwc.new_empty((b, h, width, c))
    out[:, :, :w] = hwc
    out[:, :, w:] = 0
    return out


def _band_row(prod, dnum, out_l, out_r):  # pragma: no cover - runs compiled
    """One image row. ``prod[s, k, i, j]`` = <left column k T + i, right column (k + s) T + j>, the right columns
    counted from ``x - d = -(D-1)``; so the similarity of ``x = k T + i`` at level ``d`` is entry
    ``i + D - 1 - d`` of tile ``k``'s two halves side by side. Writes ``out_l[x, d] = C_L(x, d)`` and
    ``out_r[x, d] = C_L(x + d, d)``, negated (costs are -similarity); no division or branch per entry."""
    t = prod.shape[2]
    w = out_l.shape[0]
    for x in range(w):
        k = x // t
        i = x - k * t
        split = i + dnum - t  # d < split: j = i + D - 1 - d >= T, the second half
        for d in range(max(split, 0)):
            out_l[x, d] = -prod[1, k, i, i + dnum - 1 - d - t]
        for d in range(max(split, 0), dnum):
            out_l[x, d] = -prod[0, k, i, i + dnum - 1 - d]
        # C_L(x + d, d): tile k while x + d < (k + 1) T, where j = i + D - 1 is fixed; then tile k + 1, j - T
        j = i + dnum - 1
        edge = min(t - i, dnum)
        s, jj = (1, j - t) if j >= t else (0, j)
        for d in range(edge):
            out_r[x, d] = -prod[s, k, i + d, jj]
        j -= t
        s, jj = (1, j - t) if j >= t else (0, j)
        for d in range(edge, dnum):
            out_r[x, d] = -prod[s, k + 1, i + d - t, jj]


def _band_volumes(prod, dnum, out_l, out_r):  # pragma: no cover - runs compiled
    """:func:`_band_row` for every row (parallel); ``prod`` (2, rows, tiles, T, T) float32."""
    for y in numba.prange(out_l.shape[0]):
        _band_row_compiled(prod[:, y], dnum, out_l[y], out_r[y])


def _band_volumes_bf16(prod, dnum, out_l, out_r):  # pragma: no cover - runs compiled
    """:func:`_band_volumes` for bfloat16 products given as their uint16 bit patterns (widened exactly).
    ``prod`` may be strided (a chunk of a larger buffer: the two halves are then not adjacent), so each row
    is read element by element, not reshaped."""
    _, rows, tiles, t, _ = prod.shape
    for y in numba.prange(rows):
        bits = np.empty((2, tiles, t, t), np.uint32)
        for s in range(2):
            for k in range(tiles):
                for i in range(t):
                    for j in range(t):
                        bits[s, k, i, j] = np.uint32(prod[s, y, k, i, j]) << 16
        _band_row_compiled(bits.view(np.float32), dnum, out_l[y], out_r[y])


# compiled lazily on the first call and cached on disk
if numba is not None:
    _band_row_compiled = numba.njit(cache=True)(_band_row)
    _band_volumes_compiled = numba.njit(parallel=True, cache=True)(_band_volumes)
    _band_volumes_bf16_compiled = numba.njit(parallel=True, cache=True)(_band_volumes_bf16)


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


def resolve_head(net: MatchingCostNet, head: str) -> str:
    """``auto`` -> the decision head when the network has one (hybrid if it also normalises its features,
    as highway hybrid does), else fast; other names are checked and returned."""
    if head == "auto":
        head = "decision" if net.decision is not None and not net.normalises_features else (
            "hybrid" if net.decision is not None else "fast")
    if head not in INVALID_COST:
        raise ValueError(f"unknown cost head {head!r}; expected fast, decision, hybrid or auto")
    return head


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
    head = resolve_head(net, head)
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
