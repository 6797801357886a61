"""Semi-global aggregation of a cost volume (Hirschmueller 2008), the aggregation MC-CNN's own pipeline uses.

For each path direction r the aggregated cost is
``L_r(p, d) = C(p, d) + min(L_r(p-r, d), L_r(p-r, d+-1) + P1, min_k L_r(p-r, k) + P2) - min_k L_r(p-r, k)``
and the result is the mean over the four paths (left, right, up, down). P2 is divided by ``1 + |dI| / gradient_scale`` across image edges
(when a guide image is given), so disparity jumps are cheap where the image has an edge.

Two implementations of the same recurrence: a compiled one (numba, CPU tensors: inference and the training
volumes) and one in torch, vectorised across the scanlines of each direction (CUDA tensors, and the
reference the compiled one is tested against).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch
from torch import Tensor

from ..runtime import volume_buffer
from ..settings import Settings

try:
    import numba
except ImportError:  # pragma: no cover - numba is a pinned requirement; torch is the fallback
    numba = None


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
    """(B, D, H, W) cost -> aggregated cost of the same shape (mean over the path directions).

    CPU tensors take the compiled path (:func:`sgm_aggregate_compiled`), others torch's (neither passes
    gradients: the volumes the LRCR trains on are computed once, without them).
    """
    if numba is not None and cost.device.type == "cpu":
        return sgm_aggregate_compiled(cost, cfg, guide)
    return sgm_aggregate_torch(cost, cfg, guide)


def edge_penalties(guide: Tensor | None, cfg: SGMConfig, shape: tuple[int, int, int]) -> tuple[Tensor, Tensor]:
    """(B, H, W) P2 of entering each pixel from its left neighbour and from the one above."""
    p2x = _edge_penalty(guide, cfg.p2, cfg.gradient_scale, -1)
    p2y = _edge_penalty(guide, cfg.p2, cfg.gradient_scale, -2)
    full = torch.full(shape, float(cfg.p2))
    return (full if p2x is None else p2x.float().cpu()), (full if p2y is None else p2y.float().cpu())


def sgm_aggregate_compiled(cost: Tensor, cfg: SGMConfig, guide: Tensor | None = None) -> Tensor:
    """:func:`sgm_aggregate_torch` as one compiled pass (numba, parallel over scanlines), on the CPU."""
    if numba is None:
        raise RuntimeError("numba is not installed")
    b, dnum, h, w = cost.shape
    pen_x, pen_y = edge_penalties(guide, cfg, (b, h, w))
    hwd = cost.detach().float().permute(0, 2, 3, 1).contiguous().numpy()  # (B, H, W, D): free if channels-last
    total = volume_buffer(hwd.shape)  # (B, H, W, D), written by the kernel (lrcr_ros/runtime.py)
    _sgm_kernel()(hwd, np.ascontiguousarray(pen_x.numpy()), np.ascontiguousarray(pen_y.numpy()),
                  np.float32(cfg.p1), total.numpy())
    return total.permute(0, 3, 1, 2).to(cost.dtype)  # (B, D, H, W), channels-last memory


def _add_path(total, values, mode):  # pragma: no cover - runs compiled
    """``total`` (D,) takes one path's ``values``: ``mode`` 0 assigns them (the first path: no zeroed array to
    add to), 1 adds them, 2 adds them and takes the mean of the four paths (``* 0.25``, the last path)."""
    if mode == 0:
        for d in range(total.shape[0]):
            total[d] = values[d]
    elif mode == 1:
        for d in range(total.shape[0]):
            total[d] += values[d]
    else:
        for d in range(total.shape[0]):
            total[d] = (total[d] + values[d]) * np.float32(0.25)


def _path_step(prev, cur, cost, p1, p2, pmin):  # pragma: no cover - runs compiled
    """One pixel of a path: ``cur = cost + min(prev, prev(d +- 1) + p1, pmin + p2) - pmin``; returns
    ``min(cur)``. All arrays are the (D,) vectors of that pixel."""
    dnum = prev.shape[0]
    new_min = np.float32(np.inf)
    for d in range(dnum):
        v = min(prev[d], pmin + p2)
        if d > 0:
            v = min(v, prev[d - 1] + p1)
        if d < dnum - 1:
            v = min(v, prev[d + 1] + p1)
        nv = cost[d] + v - pmin
        cur[d] = nv
        new_min = min(new_min, nv)
    return new_min


def _scan_line(cost, pen, total, p1, first_mode, second_mode):  # pragma: no cover - runs compiled
    """Both directions along one scanline: ``cost``, ``total``: (L, D) views of one row or column; ``pen[i]``:
    P2 of stepping between i - 1 and i; each direction enters ``total`` by :func:`_add_path` with its mode."""
    length, dnum = cost.shape
    prev = np.empty(dnum, np.float32)
    cur = np.empty(dnum, np.float32)
    for direction in range(2):
        mode = first_mode if direction == 0 else second_mode
        i = 0 if direction == 0 else length - 1
        prev[:] = cost[i]
        _add_path_compiled(total[i], prev, mode)
        pmin = prev.min()
        for _ in range(length - 1):
            p2 = pen[i + 1] if direction == 0 else pen[i]
            i = i + 1 if direction == 0 else i - 1
            pmin = _path_step_compiled(prev, cur, cost[i], p1, p2, pmin)
            _add_path_compiled(total[i], cur, mode)
            prev, cur = cur, prev


def _column_band(cost, pen, total, p1, x0, x1):  # pragma: no cover - runs compiled
    """The top-down then bottom-up paths of the columns ``x0 .. x1 - 1`` (cost, total: (H, W, D) of one
    image), row by row: every column's path advances one row at a time, so the volume is read in row order
    (contiguous runs of ``(x1 - x0) D`` values) instead of one column at a time. Same recurrence and order of
    additions as :func:`_scan_line` (modes 1 and 2 of :func:`_add_path`)."""
    h = cost.shape[0]
    dnum = cost.shape[2]
    n = x1 - x0
    prev = np.empty((n, dnum), np.float32)
    cur = np.empty((n, dnum), np.float32)
    pmin = np.empty(n, np.float32)
    for direction in range(2):
        mode = 1 if direction == 0 else 2
        y = 0 if direction == 0 else h - 1
        for j in range(n):
            prev[j] = cost[y, x0 + j]
            _add_path_compiled(total[y, x0 + j], prev[j], mode)
            pmin[j] = prev[j].min()
        for _ in range(h - 1):
            p2_row = y + 1 if direction == 0 else y
            y = y + 1 if direction == 0 else y - 1
            for j in range(n):
                pmin[j] = _path_step_compiled(prev[j], cur[j], cost[y, x0 + j], p1, pen[p2_row, x0 + j], pmin[j])
                _add_path_compiled(total[y, x0 + j], cur[j], mode)
            prev, cur = cur, prev


def _four_paths(cost, pen_x, pen_y, p1, total):  # pragma: no cover - runs compiled
    """(N, H, W, D) cost, (N, H, W) penalties -> ``total``: the mean over the 4 paths, (N, H, W, D) float32.
    ``pen_x[n, y, x]``: P2 of stepping between x - 1 and x; ``pen_y`` likewise between rows. The paths are
    summed in the order left-to-right, right-to-left, top-down, bottom-up, then scaled by 1/4, written into
    the result as they come (no zeroed array, no separate scaling pass: the volume is large)."""
    n_img, h, w, _ = cost.shape
    for job in numba.prange(n_img * h):  # rows
        n, y = job // h, job % h
        _scan_line_compiled(cost[n, y], pen_x[n, y], total[n, y], p1, 0, 1)
    band = 16  # columns advanced together by the vertical paths
    n_bands = -(-w // band)
    for job in numba.prange(n_img * n_bands):
        n, k = job // n_bands, job % n_bands
        _column_band_compiled(cost[n], pen_y[n], total[n], p1, k * band, min(w, k * band + band))


def sgm_aggregate_planes(cost: np.ndarray, pen_x: np.ndarray, pen_y: np.ndarray, p1: float) -> np.ndarray:
    """:func:`sgm_aggregate_compiled` for one image whose few levels are planes: ``cost`` (K, H, W) float32,
    ``pen_x`` / ``pen_y`` (H, W) the P2 of stepping between x - 1 and x / between rows (as
    :func:`edge_penalties`) -> the mean over the four paths, (K, H, W). No transposes: the horizontal paths walk
    each row with the K planes as K streams, the vertical ones advance bands of columns row by row, one plane
    after the other (loops over contiguous runs of columns). The same recurrence and order of additions as
    :func:`_four_paths`; for the full-resolution step's few offsets (lrcr_ros/model/full_res_step.py)."""
    if numba is None:
        raise RuntimeError("numba is not installed")
    if p1 < 0:
        raise ValueError("p1 must be >= 0")  # the kernels take min(prev(d-1), prev(d+1)) + p1 at the ends too
    cost = np.ascontiguousarray(cost, dtype=np.float32)
    total = np.zeros_like(cost)  # every path adds into it
    _plane_paths_compiled(cost, np.ascontiguousarray(pen_x, dtype=np.float32),
                          np.ascontiguousarray(pen_y, dtype=np.float32), np.float32(p1), total,
                          numba.get_num_threads())
    return total


def _plane_rows(cost, pen_x, p1, total):  # pragma: no cover - runs compiled
    """The left-to-right and right-to-left paths of every row of (K, H, W) planes, added into ``total``
    (zeros on entry)."""
    k_num, h, w = cost.shape
    for y in numba.prange(h):
        prev = np.empty(k_num, np.float32)
        cur = np.empty(k_num, np.float32)
        for direction in range(2):
            x = 0 if direction == 0 else w - 1
            pmin = np.float32(np.inf)
            for k in range(k_num):
                v = cost[k, y, x]
                prev[k] = v
                pmin = min(pmin, v)
                total[k, y, x] += v
            for _ in range(w - 1):
                p2 = pen_x[y, x + 1] if direction == 0 else pen_x[y, x]
                x = x + 1 if direction == 0 else x - 1
                jump = pmin + p2
                new_min = np.float32(np.inf)
                for k in range(k_num):
                    # at the ends prev(d -+ 1) is prev(d) itself, which p1 >= 0 never makes smaller
                    near = min(prev[max(k - 1, 0)], prev[min(k + 1, k_num - 1)]) + p1
                    v = cost[k, y, x] + min(min(prev[k], jump), near) - pmin
                    cur[k] = v
                    new_min = min(new_min, v)
                    total[k, y, x] += v
                prev, cur = cur, prev
                pmin = new_min


def _plane_column_band(cost, pen_y, p1, total, x0, x1):  # pragma: no cover - runs compiled
    """The top-down (added) and bottom-up (added, then the four paths' sum times 1/4) paths of the columns
    ``x0 .. x1 - 1`` of (K, H, W) planes, row by row; every inner loop runs over the band's columns."""
    k_num, h, _ = cost.shape
    n = x1 - x0
    prev = np.empty((k_num, n), np.float32)
    cur = np.empty((k_num, n), np.float32)
    pmin = np.empty(n, np.float32)
    new_min = np.empty(n, np.float32)
    jump = np.empty(n, np.float32)
    quarter = np.float32(0.25)
    for direction in range(2):
        y = 0 if direction == 0 else h - 1
        pmin[:] = np.inf
        for k in range(k_num):
            src, dst, first = cost[k, y, x0:x1], total[k, y, x0:x1], prev[k]
            for j in range(n):
                first[j] = src[j]
                pmin[j] = min(pmin[j], src[j])
            if direction == 0:
                for j in range(n):
                    dst[j] += src[j]
            else:
                for j in range(n):
                    dst[j] = (dst[j] + src[j]) * quarter
        for _ in range(h - 1):
            pen = pen_y[y + 1 if direction == 0 else y, x0:x1]
            y = y + 1 if direction == 0 else y - 1
            for j in range(n):
                jump[j] = pmin[j] + pen[j]
                new_min[j] = np.inf
            for k in range(k_num):
                same, below, above = prev[k], prev[max(k - 1, 0)], prev[min(k + 1, k_num - 1)]
                src, out = cost[k, y, x0:x1], cur[k]
                for j in range(n):
                    out[j] = src[j] + min(min(same[j], jump[j]), min(below[j], above[j]) + p1) - pmin[j]
                for j in range(n):
                    new_min[j] = min(new_min[j], out[j])
                dst = total[k, y, x0:x1]
                if direction == 0:
                    for j in range(n):
                        dst[j] += out[j]
                else:
                    for j in range(n):
                        dst[j] = (dst[j] + out[j]) * quarter
            prev, cur = cur, prev
            pmin[:] = new_min


def _plane_paths(cost, pen_x, pen_y, p1, total, threads):  # pragma: no cover - runs compiled
    """The four paths over (K, H, W) planes into ``total``: rows in parallel, then one band of columns per
    thread of ``threads``, at least 64 columns wide (the longer a band's inner loops, the faster: 1.9 against
    2.8 ms for bands of 64 at 640x480, K = 5, two threads)."""
    _plane_rows_compiled(cost, pen_x, p1, total)
    w = cost.shape[2]
    band = max(64, -(-w // max(threads, 1)))
    n_bands = -(-w // band)
    for b in numba.prange(n_bands):
        _plane_column_band_compiled(cost, pen_y, p1, total, b * band, min(w, b * band + band))


# compiled lazily on the first call; module-level functions (no closures), so numba's on-disk cache is reused by
# the next process instead of compiling again (seconds at every start)
if numba is not None:
    _add_path_compiled = numba.njit(fastmath=True, cache=True)(_add_path)
    _path_step_compiled = numba.njit(fastmath=True, cache=True)(_path_step)
    _scan_line_compiled = numba.njit(fastmath=True, cache=True)(_scan_line)
    _column_band_compiled = numba.njit(fastmath=True, cache=True)(_column_band)
    _four_paths_compiled = numba.njit(parallel=True, fastmath=True, cache=True)(_four_paths)
    _plane_rows_compiled = numba.njit(parallel=True, fastmath=True, cache=True)(_plane_rows)
    _plane_column_band_compiled = numba.njit(fastmath=True, cache=True)(_plane_column_band)
    _plane_paths_compiled = numba.njit(parallel=True, fastmath=True, cache=True)(_plane_paths)


def _sgm_kernel():
    """The compiled four-path kernel."""
    return _four_paths_compiled


def sgm_aggregate_torch(cost: Tensor, cfg: SGMConfig, guide: Tensor | None = None) -> Tensor:
    """(B, D, H, W) cost -> aggregated cost, in torch (any device, differentiable)."""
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

