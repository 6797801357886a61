"""The full-resolution sub-pixel step: an upsampled disparity map corrected by matching at the input resolution.

A preset whose costs are computed below the input resolution (``fast``: a quarter) returns disparities whose
error at the input resolution is a few pixels even where the coarse match is right. This step tries, for every
pixel, the offsets ``k = -radius .. radius`` (input pixels) around the upsampled disparity ``D``: the other view
is sampled at ``x -+ (D + k)`` (bilinear), the zero-mean normalised cross-correlation (ZNCC) over a
``(2 window + 1)^2`` box scores each offset, and a parabola through the best interior offset and its neighbours
gives the sub-pixel correction. A pixel keeps ``D`` where its best offset is at the end of the search (the
coarse estimate is off by more than the step can mend) or where a candidate falls outside the other image. ZNCC
ignores gain and offset between the views. (A flatness gate, keeping ``D`` where the local contrast is low, was
measured and made the step worse on real pairs.)

With ``p2 > 0`` the (2 radius + 1)-offset costs are first aggregated semi-globally over the image (the four-path
SGM of :mod:`.sgm`, P2 lowered across image edges): neighbouring pixels then prefer the same offset, which
suppresses the isolated wrong minima of a small ZNCC window.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import torch

from .sgm import SGMConfig, edge_penalties, sgm_aggregate, sgm_aggregate_planes

try:
    import numba
except ImportError:  # pragma: no cover - numba is a pinned requirement
    numba = None


def box_mean(image: np.ndarray, window: int) -> np.ndarray:
    """Mean over the ``(2 window + 1)^2`` box around each pixel (borders replicated)."""
    size = 2 * window + 1
    return cv2.boxFilter(image, cv2.CV_32F, (size, size), normalize=True, borderType=cv2.BORDER_REPLICATE)


def box_moments(image: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`box_mean` of ``image`` and its variance over the same box (floored at 0)."""
    mean = box_mean(image, window)
    return mean, np.maximum(box_mean(image * image, window) - mean * mean, 0.0)


def sample_along_rows(image: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """``image`` sampled at ``(x + shift(y, x), y)`` with bilinear interpolation (borders replicated)."""
    h, w = image.shape
    xs = np.arange(w, dtype=np.float32)[None, :] + shift.astype(np.float32)
    ys = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    return cv2.remap(image, xs, np.ascontiguousarray(ys), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


class ZnccMatcher:
    """``1 - ZNCC`` (0 for a perfect match, up to 2) of each pixel's ``(2 window + 1)^2`` box in ``target``
    against ``source`` sampled at ``x + sign x (disparity + offset)``: the left view's match is at ``x - d`` in
    the right image (``view="left"``), the right view's at ``x + d`` in the left image. OpenCV, one offset at a
    time: the reference of the compiled :func:`zncc_costs` and its path without numba."""

    def __init__(self, target: np.ndarray, source: np.ndarray, window: int, view: str = "left") -> None:
        self.target = np.ascontiguousarray(target, dtype=np.float32)
        self.source = np.ascontiguousarray(source, dtype=np.float32)
        self.window = window
        self.sign = view_sign(view)
        self.mean_t, self.var_t = box_moments(self.target, window)

    def cost(self, disparity: np.ndarray) -> np.ndarray:
        """(H, W) cost of matching each pixel at its own ``disparity`` (float32, input pixels)."""
        warped = sample_along_rows(self.source, np.float32(self.sign) * disparity)
        mean_w, var_w = box_moments(warped, self.window)
        cov = box_mean(self.target * warped, self.window) - self.mean_t * mean_w
        return 1.0 - cov / np.sqrt(np.maximum(self.var_t * var_w, 1e-12))


def view_sign(view: str) -> float:
    """-1 for the left view (its match is at x - d), +1 for the right view (x + d)."""
    if view not in ("left", "right"):
        raise ValueError(f"view must be 'left' or 'right', not {view!r}")
    return -1.0 if view == "left" else 1.0


def zncc_costs(target: np.ndarray, source: np.ndarray, disparity: np.ndarray, offsets: np.ndarray, window: int,
               view: str = "left") -> np.ndarray:
    """The :class:`ZnccMatcher` cost at the disparity plus each offset: (K, H, W); compiled (all offsets in
    one parallel pass) where numba is installed."""
    t = np.ascontiguousarray(target, dtype=np.float32)
    disp = np.ascontiguousarray(disparity, dtype=np.float32)
    offs = np.ascontiguousarray(offsets, dtype=np.float32)
    if _zncc_compiled is not None:
        mean_t, var_t = box_moments(t, window)
        # bands of rows so that the (offset, band) jobs share evenly between the threads (2 for 5 offsets on 2)
        threads = numba.get_num_threads()
        bands = threads // math.gcd(max(offs.shape[0], 1), threads)
        return _zncc_compiled(t, np.ascontiguousarray(source, dtype=np.float32), disp, offs, window,
                              np.float32(view_sign(view)), mean_t, var_t, bands)
    matcher = ZnccMatcher(t, source, window, view)
    return np.stack([matcher.cost(disp + off) for off in offs])


def _box_mean_replicated(a, window, out):  # pragma: no cover - runs compiled
    """``out`` = mean of ``a`` over the (2 window + 1)^2 box, borders replicated (as :func:`box_mean`); running
    sums in float64 (float32 ones drift into the variance of flat regions)."""
    h, w = a.shape
    rows = np.empty((h, w), np.float64)
    for y in range(h):
        acc = 0.0
        for i in range(-window, window + 1):
            acc += a[y, min(max(i, 0), w - 1)]
        for x in range(w):
            rows[y, x] = acc
            acc += a[y, min(x + window + 1, w - 1)] - a[y, max(x - window, 0)]
    area = (2 * window + 1) ** 2
    acc = np.zeros(w, np.float64)  # the vertical pass row by row: every column's running sum advances together
    for i in range(-window, window + 1):
        src = rows[min(max(i, 0), h - 1)]
        for x in range(w):
            acc[x] += src[x]
    for y in range(h):
        enter, leave = rows[min(y + window + 1, h - 1)], rows[max(y - window, 0)]
        for x in range(w):
            out[y, x] = acc[x] / area
            acc[x] += enter[x] - leave[x]


def _zncc_offsets(target, source, disparity, offsets, window, sign, mean_t, var_t, bands):  # pragma: no cover
    """:meth:`ZnccMatcher.cost` for every offset, in parallel over (offset, band of rows) jobs: each of ``bands``
    bands computes its rows from its rows plus ``window`` more on each side (runs compiled). Jobs of a few
    offsets alone leave a thread idle: 5 offsets on 2 threads are 3 offsets' time, 10 jobs are 5."""
    h, w = target.shape
    k_num = offsets.shape[0]
    out = np.empty((k_num, h, w), np.float32)
    rows = -(-h // bands)
    for job in numba.prange(k_num * bands):
        k, band = job // bands, job % bands
        y0, y1 = band * rows, min(h, band * rows + rows)
        if y0 >= y1:
            continue
        a, b = max(0, y0 - window), min(h, y1 + window)  # the band and its halo (replicated only at the image's edges)
        n = b - a
        warped = np.empty((n, w), np.float32)
        squared = np.empty((n, w), np.float32)
        product = np.empty((n, w), np.float32)
        for i in range(n):
            y = a + i
            for x in range(w):
                xs = x + sign * (disparity[y, x] + offsets[k])
                if xs >= w - 1:
                    v = source[y, w - 1]
                elif xs > 0.0:
                    x0 = int(xs)
                    frac = xs - x0
                    v = source[y, x0] * (1.0 - frac) + source[y, x0 + 1] * frac
                else:  # left of the image, or not a number (a hole): the border, never an index from NaN
                    v = source[y, 0]
                warped[i, x] = v
                squared[i, x] = v * v
                product[i, x] = v * target[y, x]
        mean_w = np.empty((n, w), np.float32)
        mean_sq = np.empty((n, w), np.float32)
        mean_tw = np.empty((n, w), np.float32)
        _box_mean_compiled(warped, window, mean_w)
        _box_mean_compiled(squared, window, mean_sq)
        _box_mean_compiled(product, window, mean_tw)
        for y in range(y0, y1):
            i = y - a
            for x in range(w):
                m = mean_w[i, x]
                var_w = max(mean_sq[i, x] - m * m, 0.0)
                cov = mean_tw[i, x] - mean_t[y, x] * m
                out[k, y, x] = 1.0 - cov / np.sqrt(max(var_t[y, x] * var_w, 1e-12))
    return out


def aggregate_offsets(costs: np.ndarray, guide: np.ndarray, p1: float, p2: float, gradient_scale: float
                      ) -> np.ndarray:
    """Four-path semi-global aggregation of (K, H, W) offset costs, guided by ``guide`` (H, W; standardised
    inside, so ``gradient_scale`` is in units of its standard deviation). Compiled on the planes as they are
    (:func:`.sgm.sgm_aggregate_planes`; 8 against 19 ms through the volume kernel's transposes at 640x480 and
    K = 5 here)."""
    g = guide.astype(np.float32)
    g = (g - float(g.mean())) / max(float(g.std()), 1e-6)
    cfg = SGMConfig(enabled=True, p1=p1, p2=p2, gradient_scale=gradient_scale)
    guide_t = torch.from_numpy(g)[None, None]
    if numba is None:  # pragma: no cover - numba is a pinned requirement
        return np.ascontiguousarray(sgm_aggregate(torch.from_numpy(costs)[None], cfg, guide_t)[0].numpy())
    pen_x, pen_y = edge_penalties(guide_t, cfg, (1, *costs.shape[1:]))
    return sgm_aggregate_planes(costs, pen_x[0].numpy(), pen_y[0].numpy(), p1)


def full_res_subpixel(disparity: np.ndarray, target: np.ndarray, source: np.ndarray, radius: int = 3,
                      window: int = 4, view: str = "left", p1: float = 0.0, p2: float = 0.0,
                      gradient_scale: float = 0.25) -> np.ndarray:
    """``disparity`` (H, W, input pixels) of ``target`` corrected by ZNCC matching against ``source`` within
    ``+-radius`` pixels, the offset costs aggregated semi-globally when ``p2 > 0`` (see the module docstring).
    ``target`` / ``source``: gray images of the same size."""
    if disparity.shape != target.shape or target.shape != source.shape:
        raise ValueError(f"disparity {disparity.shape}, target {target.shape} and source {source.shape} must have "
                         "one size")
    if radius < 1 or window < 1:
        raise ValueError("radius and window must be >= 1")
    if p1 < 0 or p2 < 0 or gradient_scale < 0:
        raise ValueError("p1, p2 and gradient_scale must be >= 0")
    sign = view_sign(view)
    disp = np.ascontiguousarray(disparity, dtype=np.float32)
    costs = zncc_costs(target, source, disp, np.arange(-radius, radius + 1, dtype=np.float32), window, view)
    if p2 > 0:
        costs = aggregate_offsets(costs, target, p1, p2, gradient_scale)
    select = _select_compiled if numba is not None else select_offsets
    return select(costs, disp, radius, sign < 0)


def select_offsets(costs: np.ndarray, disparity: np.ndarray, radius: int, left_view: bool) -> np.ndarray:
    """The corrected disparity from the (2 radius + 1, H, W) costs at offsets -radius..radius: the best interior
    offset plus a parabola through it and its neighbours (at most half a pixel); the input disparity where the
    best offset is at an end or a candidate leaves the other image."""
    k_num, h, w = costs.shape
    out = np.empty((h, w), np.float32)
    for y in _prange(h):
        for x in range(w):
            d = disparity[y, x]
            if not np.isfinite(d):  # a hole stays a hole
                out[y, x] = d
                continue
            reach = x - d - radius if left_view else w - 1 - (x + d + radius)
            best_k = 0
            best = costs[0, y, x]
            for k in range(1, k_num):
                if costs[k, y, x] < best:
                    best = costs[k, y, x]
                    best_k = k
            if reach < 0 or best_k == 0 or best_k == k_num - 1:
                out[y, x] = d
                continue
            lo = costs[best_k - 1, y, x]
            hi = costs[best_k + 1, y, x]
            curvature = lo - 2.0 * best + hi
            delta = 0.5 * (lo - hi) / curvature if curvature > 1e-6 else 0.0
            out[y, x] = d + (best_k - radius) + min(0.5, max(-0.5, delta))
    return out


_prange = numba.prange if numba is not None else range  # the selection's rows: parallel where compiled

# compiled on first use and cached on disk like the SGM kernels (numba is a pinned requirement; without it the
# costs take OpenCV's path and the selection runs in plain Python, which is correct but slow)
# fast-math without its no-NaN / no-inf assumptions: a hole's NaN must compare as NaN, never become an index
_FAST_BUT_NAN_SAFE = {"nsz", "arcp", "contract", "afn", "reassoc"}
if numba is not None:
    _box_mean_compiled = numba.njit(fastmath=_FAST_BUT_NAN_SAFE, cache=True)(_box_mean_replicated)
    _zncc_compiled = numba.njit(parallel=True, fastmath=_FAST_BUT_NAN_SAFE, cache=True)(_zncc_offsets)
    _select_compiled = numba.njit(parallel=True, fastmath=_FAST_BUT_NAN_SAFE, cache=True)(select_offsets)
else:  # pragma: no cover
    _zncc_compiled = _select_compiled = None
