"""Disparity planes for synthetic layers: depth-ordered centres with a flat pixel distribution, bounded slants."""
from __future__ import annotations

import numpy as np


def equalized_centres(rng: np.random.Generator, areas: np.ndarray, low: float, high: float) -> np.ndarray:
    """Centre disparity of each layer, given in depth order (far to near) with its visible area.

    The range [low, high] is cut into consecutive intervals whose lengths are proportional to the areas, and each
    layer's centre is drawn uniformly inside its own interval. A layer then contributes ``area * (1 / area)`` of
    density over its interval, so the expected per-pixel disparity distribution is uniform over the whole range
    whatever the scene (exactly so for fronto-parallel layers; slants only smooth it). The order is preserved:
    nearer layers get larger disparities.
    """
    areas = np.asarray(areas, np.float64)
    total = float(areas.sum())
    frac = areas / total if total > 0 else np.full(len(areas), 1.0 / max(len(areas), 1))
    starts = np.concatenate([[0.0], np.cumsum(frac)[:-1]])
    t = np.clip(starts + rng.random(len(frac)) * frac, 0.0, 1.0)
    return low + t * (high - low)


def bounded_slant(rng: np.random.Generator, centre: float, half_width: float, half_height: float,
                  low: float, high: float, max_slope: float, slant_probability: float) -> tuple[float, float]:
    """Slopes (a, b) of a plane through ``centre`` at a rectangle's middle that stays inside [low, high] over it.

    With probability ``1 - slant_probability`` the plane is fronto-parallel. Otherwise each slope is uniform in
    [-max_slope, max_slope] and both are scaled down together if the plane would leave the range at a corner.
    """
    if rng.random() >= slant_probability or max_slope <= 0:
        return 0.0, 0.0
    a, b = rng.uniform(-max_slope, max_slope, size=2)
    spread = abs(a) * half_width + abs(b) * half_height
    room = max(min(centre - low, high - centre), 0.0)
    if spread > room:
        scale = 0.999 * room / spread if spread > 0 else 0.0
        a, b = a * scale, b * scale
    return float(a), float(b)


def plane_through(centre: float, a: float, b: float, u_mid: float, v_mid: float) -> tuple[float, float, float]:
    """Coefficients (a, b, c) of d = a u + b v + c that equals ``centre`` at (u_mid, v_mid)."""
    return a, b, centre - a * u_mid - b * v_mid
