"""Image-guided weighted median of chosen pixels, compiled: the left-right fill's last step and the filter at
depth edges.

Each chosen pixel ``p`` takes the weighted median of the disparities ``d(q)`` over its ``(2r+1)^2`` window
(borders replicated), weights ``exp(-|I(q) - I(p)| / sigma_intensity - |q - p| / sigma_space)``: the smallest
value ``v`` of the window whose cumulative weight ``W(<= v)`` reaches half the window's total (the torch
reference in :func:`lrcr_ros.model.postprocess.weighted_median_fill_torch` sorts every window).

Two things keep it fast without changing what it computes:

- No exponential per window element. With ``k = 1 / sigma_intensity``, ``exp(-k |I(q) - I(p)|)`` is the
  smaller of ``exp(-k I(q)) exp(k I(p))`` and ``exp(k I(q)) exp(-k I(p))``, so two maps of the image,
  ``exp(-k I)`` and ``exp(k I)``, are computed once a call and each weight is two products and a minimum. The
  guide is centred on its mid-range first; where ``k`` times half its range would overflow (sigma_intensity
  below about 1/1400 of a [0, 1] guide) the weights take the exponential directly.
- No quickselect over the whole window. One pass sorts the window's values into ``BINS`` equal buckets between
  its minimum and maximum and sums each bucket's weight; the bucket where the cumulative weight reaches half is
  the only one searched, by a weighted quickselect, with the weight below it carried in. A window with a
  non-finite value is searched whole.
"""
from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a pinned requirement; the torch reference is the fallback
    numba = None

BINS = 128  # buckets of a window's value range (64-256 time within 10 % of each other at radius 3-7)
CHUNK = 256  # pixels per parallel task (each task allocates its scratch arrays once)
MAX_EXPONENT = 700.0  # exp(700) ~ 1e304: the product form of the weights stays finite below it


def spatial_penalty(radius: int, sigma_space: float) -> np.ndarray:
    """``|q - p| / sigma_space`` over the window, row by row (dy outer, dx inner), float32."""
    dy, dx = (a.ravel() for a in np.mgrid[-radius: radius + 1, -radius: radius + 1])
    return (np.hypot(dy, dx) / sigma_space).astype(np.float32)


def _weighted_quickselect(values, weights, lo, hi, below, half):  # pragma: no cover - runs compiled
    """The smallest ``v`` of ``values[lo:hi]`` with ``below + W(<= v) >= half``, where ``below`` is the weight
    of everything smaller than ``values[lo:hi]``; reorders both arrays in place."""
    result = values[lo]
    while lo < hi:
        pivot = values[(lo + hi) // 2]
        # three-way partition of [lo, hi): < pivot | == pivot | > pivot
        lt, k, gt = lo, lo, hi
        while k < gt:
            v = values[k]
            if v < pivot:
                values[k], values[lt] = values[lt], values[k]
                weights[k], weights[lt] = weights[lt], weights[k]
                lt += 1
                k += 1
            elif v > pivot:
                gt -= 1
                values[k], values[gt] = values[gt], values[k]
                weights[k], weights[gt] = weights[gt], weights[k]
            else:
                k += 1
        w_less = 0.0
        for m in range(lo, lt):
            w_less += weights[m]
        w_equal = 0.0
        for m in range(lt, gt):
            w_equal += weights[m]
        if below + w_less >= half and lt > lo:
            hi = lt
        elif below + w_less + w_equal >= half:
            result = pivot
            break
        else:
            below += w_less + w_equal
            lo = gt
            result = pivot  # only reached at the top end through rounding: the largest value so far
    return result


def _exp_maps(guide, centre, k, e_neg, e_pos):  # pragma: no cover - runs compiled
    """``e_neg = exp(-k (guide - centre))``, ``e_pos = exp(k (guide - centre))``, parallel over rows."""
    h, w = guide.shape
    for y in numba.prange(h):
        for x in range(w):
            g = k * (np.float64(guide[y, x]) - centre)
            e_neg[y, x] = np.exp(-g)
            e_pos[y, x] = np.exp(g)


def _weighted_median_of_pixels(disp, guide, e_neg, e_pos, product_form, ys, xs, radius, k, spatial_weight,
                               bins, chunk, out):  # pragma: no cover - runs compiled
    """``out[i]`` = the weighted median of pixel (ys[i], xs[i])'s window (parallel over chunks of pixels)."""
    h, w = disp.shape
    n = (2 * radius + 1) ** 2
    count = ys.shape[0]
    for c in numba.prange((count + chunk - 1) // chunk):
        values = np.empty(n, np.float32)
        weights = np.empty(n, np.float64)
        bucket = np.empty(n, np.int32)
        bucket_weight = np.empty(bins, np.float64)
        for i in range(c * chunk, min(count, (c + 1) * chunk)):
            y, x = ys[i], xs[i]
            g_p, en_p, ep_p = guide[y, x], e_neg[y, x], e_pos[y, x]
            total = 0.0
            v_min, v_max = np.inf, -np.inf
            finite = True
            j = 0
            for dy in range(-radius, radius + 1):
                yy = min(max(y + dy, 0), h - 1)
                for dx in range(-radius, radius + 1):
                    xx = min(max(x + dx, 0), w - 1)
                    v = disp[yy, xx]
                    values[j] = v
                    if product_form:
                        wt = spatial_weight[j] * min(e_neg[yy, xx] * ep_p, e_pos[yy, xx] * en_p)
                    else:
                        wt = spatial_weight[j] * np.exp(-abs(np.float64(guide[yy, xx]) - g_p) * k)
                    weights[j] = wt
                    total += wt
                    if v - v != 0.0:
                        finite = False
                    v_min = min(v_min, v)
                    v_max = max(v_max, v)
                    j += 1
            half = total / 2.0
            if not finite:
                out[i] = _weighted_quickselect(values, weights, 0, n, 0.0, half)
                continue
            if not v_max > v_min:
                out[i] = v_min
                continue
            scale = bins / (np.float64(v_max) - v_min)
            bucket_weight[:] = 0.0
            for j in range(n):
                b = min(int((np.float64(values[j]) - v_min) * scale), bins - 1)
                bucket[j] = b
                bucket_weight[b] += weights[j]
            below = 0.0
            chosen = bins - 1
            for b in range(bins):
                if below + bucket_weight[b] >= half:
                    chosen = b
                    break
                below += bucket_weight[b]
            m = 0
            for j in range(n):
                if bucket[j] == chosen:
                    values[m] = values[j]
                    weights[m] = weights[j]
                    m += 1
            out[i] = _weighted_quickselect(values, weights, 0, m, below, half)


if numba is not None:
    _weighted_quickselect = numba.njit(cache=True)(_weighted_quickselect)
    _exp_maps = numba.njit(parallel=True, cache=True)(_exp_maps)
    _compiled = numba.njit(parallel=True, cache=True)(_weighted_median_of_pixels)
else:  # pragma: no cover
    _compiled = None


def weighted_median_of_pixels(disp: np.ndarray, guide: np.ndarray, ys: np.ndarray, xs: np.ndarray, radius: int,
                              sigma_intensity: float, sigma_space: float) -> np.ndarray | None:
    """The weighted median of each pixel (ys[i], xs[i]) of ``disp``; None where numba is missing (the caller
    then takes the torch reference)."""
    if _compiled is None:
        return None
    guide = np.ascontiguousarray(guide, dtype=np.float32)
    k = float(1.0 / sigma_intensity)
    lo, hi = (float(guide.min()), float(guide.max())) if guide.size else (0.0, 0.0)
    product_form = bool(np.isfinite(lo) and np.isfinite(hi) and k * (hi - lo) / 2.0 < MAX_EXPONENT)
    e_neg = np.empty(guide.shape, np.float64)
    e_pos = np.empty(guide.shape, np.float64)
    if product_form:
        _exp_maps(guide, (lo + hi) / 2.0, k, e_neg, e_pos)
    spatial_weight = np.exp(-spatial_penalty(radius, sigma_space).astype(np.float64))
    out = np.empty(len(ys), np.float32)
    _compiled(np.ascontiguousarray(disp, dtype=np.float32), guide, e_neg, e_pos, product_form,
              np.ascontiguousarray(ys, dtype=np.int64), np.ascontiguousarray(xs, dtype=np.int64), int(radius), k,
              spatial_weight, BINS, CHUNK, out)
    return out
