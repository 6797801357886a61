"""Post-processing of disparity maps (the paper's "sub-pixel enhancement plus median and bilateral filtering")."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor


@dataclass
class PostProcessConfig:
    """Each step is switchable; sub-pixel enhancement itself lives in :mod:`lrcr_ros.model.disparity`."""

    subpixel: bool = True
    median: bool = True
    median_size: int = 5
    bilateral: bool = True
    bilateral_radius: int = 2
    bilateral_sigma_space: float = 2.0
    bilateral_sigma_intensity: float = 0.1

    @staticmethod
    def from_dict(d: dict) -> "PostProcessConfig":
        unknown = sorted(set(d) - set(PostProcessConfig.__dataclass_fields__))
        if unknown:
            raise ValueError(f"unknown post-processing settings: {', '.join(unknown)}")
        return PostProcessConfig(**d)

    def to_dict(self) -> dict:
        return asdict(self)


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


def filter_disparity(disp: np.ndarray, guide: np.ndarray, cfg: PostProcessConfig) -> np.ndarray:
    """Median then joint bilateral filtering, as switched on in ``cfg``."""
    out = disp
    if cfg.median:
        out = median_filter(out, cfg.median_size)
    if cfg.bilateral:
        out = joint_bilateral_filter(out, guide, cfg.bilateral_radius, cfg.bilateral_sigma_space,
                                     cfg.bilateral_sigma_intensity)
    return out
