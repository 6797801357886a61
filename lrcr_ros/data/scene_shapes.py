"""FlyingThings-style scenes: textured shapes on slanted planes at different depths over a slanted background."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .planes import bounded_slant, equalized_centres, plane_through
from .scene import Layer, render_view
from .shapes import shape_mask
from .textures import random_texture

if TYPE_CHECKING:
    from .synthetic import SyntheticConfig


def domain_width(cfg: "SyntheticConfig") -> int:
    """Width of the left-coordinate domain the layers must cover: the right view sees up to x + max disparity."""
    return cfg.width + cfg.max_disparity + 2


def _object_radius(rng: np.random.Generator, cfg: "SyntheticConfig") -> float:
    lo, hi = cfg.object_radius
    side = min(cfg.height, cfg.width)
    return float(np.exp(rng.uniform(np.log(lo * side), np.log(hi * side))))


def build_shapes_layers(rng: np.random.Generator, cfg: "SyntheticConfig", background_margin: tuple[int, int] = (0, 0)
                        ) -> list[Layer]:
    """Background layer first, then the objects from far to near, with area-equalized disparity planes.

    ``background_margin`` (mx, my) enlarges the background canvas on every side (for moving sequences).
    """
    height, dom_w = cfg.height, domain_width(cfg)
    mx, my = background_margin
    bg_h, bg_w = height + 2 * my, dom_w + 2 * mx
    layers = [Layer(mask=np.full((bg_h, bg_w), 255, np.uint8), plane=(0.0, 0.0, 0.0), offset=(float(mx), float(my)),
                    texture=random_texture(rng, bg_h, bg_w, cfg.photo_texture_fraction))]
    n_objects = int(rng.integers(cfg.objects_min, cfg.objects_max + 1))
    for _ in range(n_objects):
        mask = shape_mask(rng, _object_radius(rng, cfg))
        side = mask.shape[0]
        cx = rng.uniform(-0.25 * side, dom_w + 0.25 * side)
        cy = rng.uniform(-0.25 * side, height + 0.25 * side)
        mid = (side - 1) / 2.0
        layers.append(Layer(mask=mask, plane=(0.0, 0.0, 0.0), offset=(mid - cx, mid - cy),
                            texture=random_texture(rng, side, side, cfg.photo_texture_fraction)))
    assign_planes(rng, layers, cfg)
    return layers


def assign_planes(rng: np.random.Generator, layers: list[Layer], cfg: "SyntheticConfig") -> None:
    """Give each layer (in far-to-near order) a plane so the left view's disparities are roughly flat."""
    painter = render_view(layers, cfg.height, cfg.width, "left")  # flat planes: later layers win, i.e. list order
    areas = np.bincount(painter.owner[painter.owner >= 0], minlength=len(layers)).astype(np.float64)
    low, high = float(cfg.min_disparity), float(cfg.max_disparity - 1)
    centres = equalized_centres(rng, areas, low, high)
    for layer, centre in zip(layers, centres):
        h, w = layer.mask.shape
        a, b = bounded_slant(rng, float(centre), (w - 1) / 2.0, (h - 1) / 2.0, low, high, cfg.max_slope,
                             cfg.slant_probability)
        layer.plane = plane_through(float(centre), a, b, (w - 1) / 2.0, (h - 1) / 2.0)
