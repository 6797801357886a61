"""Post-processing of disparity maps (the paper's "sub-pixel enhancement plus median and bilateral filtering")."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from ..settings import Settings
from .weighted_median import spatial_penalty, weighted_median_of_pixels


LR_FILLS = ("background", "weighted_median")


@dataclass
class PostProcessConfig(Settings):
    """Each step is switchable; sub-pixel enhancement itself lives in :mod:`lrcr_ros.model.disparity`.

    ``lr_check``: pixels whose left and right disparities disagree by more than ``lr_threshold`` (working
    resolution pixels) are refilled from their nearest consistent neighbour towards the background side (left
    in the left view, right in the right view), the classic occlusion filling. With ``lr_fill:
    weighted_median`` the refilled pixels then take the weighted median of their ``(2 fill_radius + 1)^2``
    window, weights falling with the intensity difference (``fill_sigma_intensity``, guide in [0, 1]) and the
    distance (``fill_sigma_space``): the fill follows image edges instead of running straight along the row.
    ``attention_fill`` > 0 (with ``lr_check``): the pixels whose attention map (the LRCR's learned error map
    of the last step, resampled to the working resolution; at ``--steps 0`` the hand-made consistency map of
    the coarse winners) exceeds it are refilled too, as if they had failed the check.
    ``error_refill`` > 0: after the working-resolution LRCR (``fine_lrcr``), the pixels whose learned error map
    of its last step exceeds it are refilled by ``lr_fill`` (the map trained to flag errors over a few pixels:
    the training's ``error_weight``); no effect without that LRCR or at ``--steps 0``.
    ``full_res_step``: after upsampling to the input resolution, each pixel's disparity is corrected by ZNCC
    matching of the full-resolution images within ``+-full_res_radius`` pixels (:mod:`.full_res_step`), before
    the median; with ``full_res_p2 > 0`` the offsets' costs are aggregated semi-globally first.
    """

    SECTION: ClassVar[str] = "post-processing"

    subpixel: bool = True
    lr_check: bool = False
    lr_threshold: float = 1.0
    lr_fill: str = "background"  # "background" | "weighted_median"
    fill_radius: int = 13
    fill_sigma_intensity: float = 0.05
    fill_sigma_space: float = 13.0
    attention_fill: float = 0.0  # 0: off; else the attention above which a pixel is refilled too
    error_refill: float = 0.0  # 0: off; else the working-resolution LRCR's error map above which its output is refilled
    full_res_step: bool = False
    full_res_radius: int = 4
    full_res_window: int = 4
    full_res_p1: float = 0.0
    full_res_p2: float = 0.0
    full_res_gradient_scale: float = 0.25
    median: bool = True
    median_size: int = 5
    bilateral: bool = True
    bilateral_radius: int = 2
    bilateral_sigma_space: float = 2.0
    bilateral_sigma_intensity: float = 0.1
    weighted_median: bool = False  # image-guided weighted median over every pixel (after median / bilateral)
    weighted_median_edge: float = 0.0  # > 0: only at depth edges, the pixels whose 3x3 disparity range exceeds it
    weighted_median_radius: int = 5
    weighted_median_sigma_intensity: float = 0.1
    weighted_median_sigma_space: float = 5.0

    def __post_init__(self) -> None:
        if self.lr_fill not in LR_FILLS:
            raise ValueError(f"lr_fill must be one of {', '.join(LR_FILLS)}, not {self.lr_fill!r}")
        if self.fill_radius < 1 or self.fill_sigma_intensity <= 0 or self.fill_sigma_space <= 0:
            raise ValueError("fill_radius must be >= 1 and the fill sigmas > 0")
        if (self.weighted_median_radius < 1 or self.weighted_median_sigma_intensity <= 0
                or self.weighted_median_sigma_space <= 0):
            raise ValueError("weighted_median_radius must be >= 1 and the weighted-median sigmas > 0")
        if self.weighted_median_edge < 0:
            raise ValueError(f"weighted_median_edge must be >= 0 (0: every pixel), got {self.weighted_median_edge}")
        if not 0.0 <= self.attention_fill < 1.0:
            raise ValueError(f"attention_fill must be in [0, 1) (0: off), got {self.attention_fill}")
        if not 0.0 <= self.error_refill < 1.0:
            raise ValueError(f"error_refill must be in [0, 1) (0: off), got {self.error_refill}")
        if self.full_res_radius < 1 or self.full_res_window < 1:
            raise ValueError("full_res_radius and full_res_window must be >= 1")
        if self.full_res_p1 < 0 or self.full_res_p2 < 0 or self.full_res_gradient_scale < 0:
            raise ValueError("full_res_p1, full_res_p2 and full_res_gradient_scale must be >= 0")


def median_filter(disp: np.ndarray, size: int = 5) -> np.ndarray:
    """Median filter of a float32 disparity map (OpenCV supports 3 and 5 for float; larger sizes fall back to 5)."""
    size = 3 if size <= 3 else 5
    return cv2.medianBlur(np.ascontiguousarray(disp, dtype=np.float32), size)


def joint_bilateral_filter(disp: np.ndarray, guide: np.ndarray, radius: int = 2, sigma_space: float = 2.0,
                           sigma_intensity: float = 0.1) -> np.ndarray:
    """Edge-preserving smoothing of ``disp`` with weights from the guide image (gray, values in [0, 1]).

    ``w(p, q) = exp(-|p - q|^2 / 2 s_s^2) * exp(-(I(p) - I(q))^2 / 2 s_i^2)``, a (2r+1)^2 window, borders
    replicated. Disparity edges that follow image edges stay sharp.
    """
    if disp.shape != guide.shape:
        raise ValueError(f"bilateral guide {guide.shape} differs from disparity {disp.shape}")
    r = radius
    d_pad = np.pad(disp.astype(np.float32), r, mode="edge")
    g_pad = np.pad(guide.astype(np.float32), r, mode="edge")
    h, w = disp.shape
    num = np.zeros((h, w), np.float32)
    den = np.zeros((h, w), np.float32)
    inv_s = -0.5 / (sigma_space ** 2)
    inv_i = -0.5 / (sigma_intensity ** 2)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            g = g_pad[r + dy: r + dy + h, r + dx: r + dx + w]
            weight = np.exp(inv_s * (dx * dx + dy * dy) + inv_i * (g - guide) ** 2).astype(np.float32)
            num += weight * d_pad[r + dy: r + dy + h, r + dx: r + dx + w]
            den += weight
    return num / den


def upsample_disparity(disp: Tensor, size: tuple[int, int]) -> Tensor:
    """Bilinear upsampling of a (B, 1, h, w) disparity to (H, W), values scaled by the width ratio."""
    if tuple(disp.shape[-2:]) == tuple(size):
        return disp
    factor = size[1] / disp.shape[-1]
    return F.interpolate(disp, size=size, mode="bilinear", align_corners=False) * factor


def upsample_map(x: Tensor, size: tuple[int, int]) -> Tensor:
    """Bilinear resize of a (B, 1, h, w) map (attention) to (H, W), values unchanged."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


def disparity_edges(disp: np.ndarray, threshold: float) -> np.ndarray:
    """Boolean map of the pixels whose 3x3 neighbourhood (borders replicated) spans more than ``threshold``
    in disparity: both sides of every depth edge."""
    d = np.asarray(disp, np.float32)
    kernel = np.ones((3, 3), np.uint8)
    spread = cv2.dilate(d, kernel, borderType=cv2.BORDER_REPLICATE) - cv2.erode(d, kernel,
                                                                             borderType=cv2.BORDER_REPLICATE)
    return spread > threshold


def filter_disparity(disp: np.ndarray, guide: np.ndarray, cfg: PostProcessConfig) -> np.ndarray:
    """Median, joint bilateral, then image-guided weighted median filtering, as switched on in ``cfg``; the
    weighted median at every pixel, or with ``weighted_median_edge`` > 0 only at depth edges
    (:func:`disparity_edges`), where it moves a disparity edge onto the image's edge."""
    out = disp
    if cfg.median:
        out = median_filter(out, cfg.median_size)
    if cfg.bilateral:
        out = joint_bilateral_filter(out, guide, cfg.bilateral_radius, cfg.bilateral_sigma_space,
                                     cfg.bilateral_sigma_intensity)
    if cfg.weighted_median:
        mask = (disparity_edges(out, cfg.weighted_median_edge) if cfg.weighted_median_edge > 0
                else np.ones(out.shape, bool))
        out = weighted_median_fill(out, mask, guide, cfg.weighted_median_radius,
                                   cfg.weighted_median_sigma_intensity, cfg.weighted_median_sigma_space)
    return out



def _fill_rows_from_left(a: np.ndarray) -> np.ndarray:
    """Non-finite pixels take the nearest finite value to their left; those with none stay non-finite."""
    invalid = ~np.isfinite(a)
    idx = np.where(invalid, 0, np.arange(a.shape[1])[None, :])
    np.maximum.accumulate(idx, axis=1, out=idx)
    return np.where(invalid, a[np.arange(a.shape[0])[:, None], idx], a)


def fill_holes_from_left(disp: np.ndarray) -> np.ndarray:
    """Replace each non-finite pixel by the nearest finite value to its left in the row; holes at the start of
    a row take the nearest finite value to their right (0 in a row without any)."""
    out = _fill_rows_from_left(np.asarray(disp, np.float32))
    out = _fill_rows_from_left(out[:, ::-1])[:, ::-1]
    return np.ascontiguousarray(np.where(np.isfinite(out), out, 0.0).astype(np.float32))


def weighted_median_fill(disp: np.ndarray, mask: np.ndarray, guide: np.ndarray, radius: int,
                         sigma_intensity: float, sigma_space: float) -> np.ndarray:
    """Each pixel of ``mask`` takes the weighted median of ``disp`` over its (2r+1)^2 window (borders
    replicated), weights ``exp(-|I(q) - I(p)| / sigma_intensity - |q - p| / sigma_space)``; others unchanged.
    With every pixel in ``mask`` this is the image-guided weighted median filter of cost-volume filtering
    stereo: a disparity edge moves onto the nearest image edge, and no new values are invented. Compiled
    (:mod:`.weighted_median`); :func:`weighted_median_fill_torch` without numba."""
    if disp.shape != mask.shape or disp.shape != guide.shape:
        raise ValueError(f"weighted median: disparity {disp.shape}, mask {mask.shape}, guide {guide.shape} differ")
    ys, xs = np.nonzero(mask)
    values = weighted_median_of_pixels(disp, guide, ys, xs, radius, sigma_intensity, sigma_space) if len(ys) else None
    if values is None:
        return weighted_median_fill_torch(disp, mask, guide, radius, sigma_intensity, sigma_space)
    out = np.array(disp, dtype=np.float32, copy=True)
    out[ys, xs] = values
    return out


def weighted_median_fill_torch(disp: np.ndarray, mask: np.ndarray, guide: np.ndarray, radius: int,
                               sigma_intensity: float, sigma_space: float, chunk: int = 4096) -> np.ndarray:
    """:func:`weighted_median_fill` by sorting each window in torch (the reference of the compiled one)."""
    if disp.shape != mask.shape or disp.shape != guide.shape:
        raise ValueError(f"weighted median: disparity {disp.shape}, mask {mask.shape}, guide {guide.shape} differ")
    out = np.array(disp, dtype=np.float32, copy=True)
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return out
    h, w = disp.shape
    dy, dx = (a.ravel() for a in np.mgrid[-radius: radius + 1, -radius: radius + 1])
    spatial = spatial_penalty(radius, sigma_space)
    src = np.asarray(disp, np.float32)
    g = np.asarray(guide, np.float32)
    for i in range(0, len(ys), chunk):
        y, x = ys[i: i + chunk, None], xs[i: i + chunk, None]
        yy, xx = np.clip(y + dy, 0, h - 1), np.clip(x + dx, 0, w - 1)
        values, order = torch.sort(torch.from_numpy(src[yy, xx]), dim=1)
        weights = torch.from_numpy(np.exp(-np.abs(g[yy, xx] - g[y, x]) / sigma_intensity - spatial))
        cum = torch.cumsum(torch.gather(weights, 1, order), dim=1)
        pick = (cum < cum[:, -1:] / 2).sum(dim=1, keepdim=True)
        out[ys[i: i + chunk], xs[i: i + chunk]] = torch.gather(values, 1, pick)[:, 0].numpy()
    return out


def left_right_fill(disp: Tensor, induced: Tensor, threshold: float, view: str, guide: np.ndarray | None = None,
                    cfg: PostProcessConfig | None = None, also: Tensor | None = None) -> Tensor:
    """Refill (1, 1, h, w) ``disp`` where ``|disp - induced| > threshold`` (or where the boolean ``also`` of the
    same shape is set): :func:`refill`."""
    bad_t = (disp - induced).abs() > threshold
    if also is not None:
        bad_t = bad_t | also
    return refill(disp, bad_t, view, guide, cfg)


def error_refill(disp: Tensor, error_map: Tensor, view: str, guide: np.ndarray | None,
                 cfg: PostProcessConfig) -> Tensor:
    """``cfg.error_refill``: :func:`refill` of ``disp`` where the same-shape ``error_map`` exceeds it (``disp``
    itself when it is 0)."""
    if cfg.error_refill <= 0:
        return disp
    return refill(disp, error_map > cfg.error_refill, view, guide, cfg)


def refill(disp: Tensor, bad_t: Tensor, view: str, guide: np.ndarray | None = None,
           cfg: PostProcessConfig | None = None) -> Tensor:
    """Refill (1, 1, h, w) ``disp`` where the boolean ``bad_t`` of the same shape is set, from the background
    side: from the left in the left view, from the right in the right view; then, with ``cfg.lr_fill ==
    'weighted_median'`` and a [0, 1] ``guide`` of the view at this resolution, by :func:`weighted_median_fill`
    of the refilled pixels (see :class:`PostProcessConfig`)."""
    if not bool(bad_t.any()):
        return disp
    bad = bad_t[0, 0].cpu().numpy()
    arr = disp[0, 0].detach().cpu().numpy().copy()
    arr[bad] = np.nan
    filled = fill_holes_from_left(arr) if view == "left" else fill_holes_from_left(arr[:, ::-1])[:, ::-1]
    if cfg is not None and cfg.lr_fill == "weighted_median":
        if guide is None:
            raise ValueError("the weighted-median fill needs the view's guide image")
        filled = weighted_median_fill(filled, bad, guide, cfg.fill_radius, cfg.fill_sigma_intensity,
                                      cfg.fill_sigma_space)
    return torch.from_numpy(np.ascontiguousarray(filled)).to(disp)[None, None]
