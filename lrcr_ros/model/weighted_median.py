"""Image-guided weighted median of chosen pixels, compiled: the left-right fill's last step.

Each chosen pixel ``p`` takes the weighted median of the disparities ``d(q)`` over its ``(2r+1)^2`` window
(borders replicated), weights ``exp(-|I(q) - I(p)| / sigma_intensity - |q - p| / sigma_space)``: the smallest
value ``v`` of the window whose cumulative weight ``W(<= v)`` reaches half the window's total. A weighted
quickselect finds it in linear time per pixel, where a sort takes ``n log n`` (the torch reference in
:func:`lrcr_ros.model.postprocess.weighted_median_fill_torch` sorts every window).
"""
from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a pinned requirement; the torch reference is the fallback
    numba = None


def spatial_penalty(radius: int, sigma_space: float) -> np.ndarray:
    """``|q - p| / sigma_space`` over the window, row by row (dy outer, dx inner), float32."""
    dy, dx = (a.ravel() for a in np.mgrid[-radius: radius + 1, -radius: radius + 1])
    return (np.hypot(dy, dx) / sigma_space).astype(np.float32)


def _weighted_median_of_pixels(disp, guide, ys, xs, radius, inv_sigma_intensity, spatial, out):  # pragma: no cover
    """``out[i]`` = the weighted median of pixel (ys[i], xs[i])'s window (runs compiled, parallel over pixels)."""
    h, w = disp.shape
    n = (2 * radius + 1) ** 2
    for i in numba.prange(ys.shape[0]):
        y, x = ys[i], xs[i]
        values = np.empty(n, np.float32)
        weights = np.empty(n, np.float64)
        centre = guide[y, x]
        j = 0
        total = 0.0
        for dy in range(-radius, radius + 1):
            yy = min(max(y + dy, 0), h - 1)
            for dx in range(-radius, radius + 1):
                xx = min(max(x + dx, 0), w - 1)
                values[j] = disp[yy, xx]
                wt = np.exp(-abs(guide[yy, xx] - centre) * inv_sigma_intensity - spatial[j])
                weights[j] = wt
                total += wt
                j += 1
        half = total / 2.0
        lo, hi = 0, n  # the candidates: values[lo:hi], every value below them already counted in `below`
        below = 0.0
        result = values[0]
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
        out[i] = result


_compiled = (numba.njit(parallel=True, cache=True)(_weighted_median_of_pixels) if numba is not None else None)


def weighted_median_of_pixels(disp: np.ndarray, guide: np.ndarray, ys: np.ndarray, xs: np.ndarray, radius: int,
                              sigma_intensity: float, sigma_space: float) -> np.ndarray | None:
    """The weighted median of each pixel (ys[i], xs[i]) of ``disp``; None where numba is missing (the caller
    then takes the torch reference)."""
    if _compiled is None:
        return None
    out = np.empty(len(ys), np.float32)
    _compiled(np.ascontiguousarray(disp, dtype=np.float32), np.ascontiguousarray(guide, dtype=np.float32),
              np.ascontiguousarray(ys, dtype=np.int64), np.ascontiguousarray(xs, dtype=np.int64), int(radius),
              float(1.0 / sigma_intensity), spatial_penalty(radius, sigma_space), out)
    return out
