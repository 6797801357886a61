"""Object silhouettes for the synthetic generator: polygons, ellipses, blobs and rings as uint8 masks (0 / 255)."""
from __future__ import annotations

import cv2
import numpy as np

SHAPE_KINDS: tuple[str, ...] = ("polygon", "rectangle", "ellipse", "blob", "ring")
_SHIFT = 4  # sub-pixel vertex precision for cv2 drawing (1/16 px)


def _fill(canvas: np.ndarray, points: np.ndarray) -> None:
    pts = np.round(points * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(canvas, [pts], 255, lineType=cv2.LINE_8, shift=_SHIFT)


def _radial_outline(rng: np.random.Generator, centre: float, radius: float, n: int, harmonics: int,
                    roughness: float) -> np.ndarray:
    """Vertices of a star-shaped outline r(theta) = radius * (1 + sum of random low harmonics)."""
    theta = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = np.ones(n)
    for k in range(1, harmonics + 1):
        r += roughness / k * rng.uniform(-1, 1) * np.cos(k * theta + rng.uniform(0, 2 * np.pi))
    r = radius * np.clip(r, 0.3, None) / max(float(r.max()), 1e-6)
    return np.stack([centre + r * np.cos(theta), centre + r * np.sin(theta)], axis=1)


def shape_mask(rng: np.random.Generator, radius: float, kind: str | None = None) -> np.ndarray:
    """A square uint8 mask (0 / 255) of side about 2 * radius holding one random shape centred in it."""
    kind = kind or SHAPE_KINDS[int(rng.integers(len(SHAPE_KINDS)))]
    side = int(np.ceil(2 * radius)) + 3
    centre = (side - 1) / 2.0
    canvas = np.zeros((side, side), np.uint8)
    if kind == "polygon":
        n = int(rng.integers(3, 9))
        theta = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = radius * rng.uniform(0.55, 1.0, n)
        _fill(canvas, np.stack([centre + r * np.cos(theta), centre + r * np.sin(theta)], axis=1))
    elif kind == "rectangle":
        aspect = rng.uniform(0.25, 1.0)
        angle = rng.uniform(0, np.pi)
        hx, hy = radius * np.cos(np.arctan(aspect)), radius * np.sin(np.arctan(aspect))
        corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        _fill(canvas, centre + corners @ rot.T)
    elif kind in ("ellipse", "ring"):
        axes = (radius, radius * rng.uniform(0.3, 1.0))
        angle = rng.uniform(0, 180)
        cv2.ellipse(canvas, ((centre, centre), (2 * axes[0], 2 * axes[1]), angle), 255, -1, cv2.LINE_8)
        if kind == "ring":  # a hole to see the background through
            inner = rng.uniform(0.35, 0.7)
            cv2.ellipse(canvas, ((centre, centre), (2 * axes[0] * inner, 2 * axes[1] * inner), angle), 0, -1,
                        cv2.LINE_8)
    elif kind == "blob":
        _fill(canvas, _radial_outline(rng, centre, radius, 48, harmonics=5, roughness=rng.uniform(0.2, 0.6)))
    else:
        raise ValueError(f"unknown shape kind {kind!r}; use one of {', '.join(SHAPE_KINDS)}")
    return canvas
