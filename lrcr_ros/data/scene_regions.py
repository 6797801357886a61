"""Scenes cut from one real photograph ("learning stereo from single images"): regions on their own planes.

The photograph is segmented into regions that follow its edges (cached SLIC superpixels, merged by colour
similarity); each region becomes a layer with its own disparity plane, so the left view IS the photograph.
Behind each nearer neighbour a region continues for up to the disparity range (the part the left camera cannot
see), textured with a different image: that is what the right view shows where it looks behind an occluder
(disocclusion), so every pixel of both views keeps exact ground truth. A backdrop at the smallest disparity
catches anything left uncovered.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from scipy import ndimage

from .planes import bounded_slant, equalized_centres, plane_through
from .scene import Layer, ViewRender
from .scene_shapes import domain_width
from .textures import apply_affine, available_photos, load_photo, random_affine, random_texture

if TYPE_CHECKING:
    from .synthetic import SyntheticConfig

SEGMENT_MAX_SIDE = 320  # photographs are segmented at this size (once, cached)
SUPERPIXELS = 150
# photographs with objects and edges to cut along (nearly flat ones such as moon, cell or hubble_deep_field give
# grid-like superpixels); they still serve as textures
REGION_PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "camera", "coins", "clock",
                 "brick", "gravel", "grass")


def region_photos() -> tuple[str, ...]:
    """The photographs of ``REGION_PHOTOS`` that load here."""
    names = tuple(n for n in REGION_PHOTOS if n in available_photos())
    return names or available_photos()


@functools.lru_cache(maxsize=None)
def photo_superpixels(name: str) -> np.ndarray:
    """SLIC superpixels of photograph ``name``, uint16 labels at the photograph's size (cached)."""
    from skimage.segmentation import slic

    photo = load_photo(name)
    h, w = photo.shape[:2]
    scale = min(1.0, SEGMENT_MAX_SIDE / max(h, w))
    small = cv2.resize(photo, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    labels = slic(small, n_segments=SUPERPIXELS, compactness=10, start_label=0).astype(np.uint16)
    return cv2.resize(labels, (w, h), interpolation=cv2.INTER_NEAREST)


def compact_labels(labels: np.ndarray) -> np.ndarray:
    """Relabel to 0..K-1 keeping only labels that occur (int32)."""
    lut = np.full(int(labels.max()) + 1, -1, np.int32)
    present = np.flatnonzero(np.bincount(labels.ravel()))
    lut[present] = np.arange(len(present), dtype=np.int32)
    return lut[labels]


def merge_regions(rng: np.random.Generator, labels: np.ndarray, image: np.ndarray, n_regions: int) -> np.ndarray:
    """Merge adjacent regions, most similar mean colour first (with random jitter), until ``n_regions`` remain."""
    n = int(labels.max()) + 1
    if n <= n_regions:
        return labels
    pairs = np.concatenate([
        np.stack([labels[:, :-1].ravel(), labels[:, 1:].ravel()], axis=1),
        np.stack([labels[:-1, :].ravel(), labels[1:, :].ravel()], axis=1),
    ])
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    keys = np.unique(np.minimum(pairs[:, 0], pairs[:, 1]).astype(np.int64) * n + np.maximum(pairs[:, 0], pairs[:, 1]))
    i, j = keys // n, keys % n
    flat = labels.ravel()
    counts = np.maximum(np.bincount(flat, minlength=n), 1)
    means = np.stack([np.bincount(flat, weights=image[..., c].ravel(), minlength=n) / counts for c in range(3)], 1)
    weight = np.linalg.norm(means[i] - means[j], axis=1) * np.exp(rng.normal(0.0, 0.75, size=len(keys)))
    parent = np.arange(n)

    def root(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    remaining = n
    for e in np.argsort(weight):
        if remaining <= n_regions:
            break
        ri, rj = root(int(i[e])), root(int(j[e]))
        if ri != rj:
            parent[rj] = ri
            remaining -= 1
    roots = np.array([root(x) for x in range(n)])
    return compact_labels(roots[labels])


@dataclass
class PhotoShader:
    """Colours a view of a region scene: the photograph where a region shows itself, the filler behind others."""

    photo: np.ndarray  # (H, Wd, 3) float32, left-coordinate domain
    labels: np.ndarray  # (H, Wd) int32 region of each domain pixel
    filler: np.ndarray  # (H, Wd, 3) float32 texture of hidden surface parts
    layer_region: np.ndarray  # (n_layers,) int32 region label of each layer, -1 for the backdrop

    def __call__(self, render: ViewRender) -> np.ndarray:
        """Linear interpolation along the row of the visible region's own texture: the photograph inside the
        region, extended by one pixel past its edge (so edge pixels do not blend in a neighbour's colour), and
        the filler further behind nearer regions."""
        h, w = render.owner.shape
        width = self.labels.shape[1]
        x = np.clip(render.source_x, 0, width - 1)
        x0 = np.floor(x)
        x1 = np.minimum(x0 + 1, width - 1)
        rows = np.arange(h, dtype=np.intp)[:, None] * width
        labels = self.labels.ravel()
        own = np.where(render.owner >= 0, self.layer_region[np.maximum(render.owner, 0)], -1)
        in0 = (labels[rows + x0.astype(np.intp)] == own) & (own >= 0)
        in1 = (labels[rows + x1.astype(np.intp)] == own) & (own >= 0)
        # both neighbours in the region: interpolate; one: take it; none: the filler
        photo_x = np.where(in0 & in1, x, np.where(in0, x0, x1)).astype(np.float32)
        map_y = np.ascontiguousarray(np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w)))
        image = cv2.remap(self.photo, photo_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        hidden = ~(in0 | in1)
        if hidden.any():
            filler = cv2.remap(self.filler, np.ascontiguousarray(x, np.float32), map_y, cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REFLECT_101)
            np.copyto(image, filler, where=hidden[..., None])
        return image


def _depth_order(rng: np.random.Generator, labels: np.ndarray, n: int) -> np.ndarray:
    """Region order far to near: a random mix of a global depth trend (e.g. nearer towards the bottom) and chance."""
    ys, xs = np.indices(labels.shape)
    counts = np.maximum(np.bincount(labels.ravel(), minlength=n), 1)
    cy = np.bincount(labels.ravel(), weights=ys.ravel(), minlength=n) / counts / labels.shape[0]
    cx = np.bincount(labels.ravel(), weights=xs.ravel(), minlength=n) / counts / labels.shape[1]
    angle = rng.uniform(0, 2 * np.pi)
    trend = np.cos(angle) * cx + np.sin(angle) * cy
    trend = (trend - trend.min()) / max(float(np.ptp(trend)), 1e-6)
    mix = rng.uniform(0.5, 1.0)
    return np.argsort(mix * trend + (1 - mix) * rng.random(n))


def build_region_layers(rng: np.random.Generator, cfg: "SyntheticConfig") -> tuple[list[Layer], PhotoShader]:
    """Layers (backdrop first, then one per region) and the shader of a photograph-regions scene."""
    height, width, dom_w = cfg.height, cfg.width, domain_width(cfg)
    reach = cfg.max_disparity - cfg.min_disparity  # how far a right view can look behind an occluder
    low, high = float(cfg.min_disparity), float(cfg.max_disparity - 1)
    names = region_photos()
    name = names[int(rng.integers(len(names)))]
    source = load_photo(name)
    matrix, flip = random_affine(rng, source.shape, height, dom_w, max_rotation_deg=10.0, scale_range=(1.0, 1.6))
    photo = apply_affine(source, matrix, flip, height, dom_w).astype(np.float32)
    labels = compact_labels(apply_affine(photo_superpixels(name), matrix, flip, height, dom_w, cv2.INTER_NEAREST))
    labels = merge_regions(rng, labels, photo, int(rng.integers(cfg.regions_min, cfg.regions_max + 1)))
    n = int(labels.max()) + 1
    # what hidden surface parts look like: mostly another crop of the same photograph (alike, but not matching)
    if rng.random() < 0.7:
        filler = apply_affine(source, *random_affine(rng, source.shape, height, dom_w), height, dom_w).astype(np.float32)
    else:
        filler = random_texture(rng, height, dom_w, cfg.photo_texture_fraction)

    order = _depth_order(rng, labels, n)
    areas = np.bincount(labels[:, :width].ravel(), minlength=n).astype(np.float64)
    centre = np.empty(n)
    centre[order] = equalized_centres(rng, areas[order], low, high)

    boxes = ndimage.find_objects(labels + 1, max_label=n)
    planes = np.zeros((n, 3))
    windows = []
    for k, box in enumerate(boxes):
        ys, xs = box
        y0, y1 = ys.start, ys.stop
        x0, x1 = max(xs.start - reach, 0), min(xs.stop + reach, dom_w)
        u_mid, v_mid = (x0 + x1 - 1) / 2.0, (y0 + y1 - 1) / 2.0
        a, b = bounded_slant(rng, float(centre[k]), (x1 - x0 - 1) / 2.0, (y1 - y0 - 1) / 2.0, low, high,
                             cfg.max_slope, cfg.slant_probability)
        planes[k] = plane_through(float(centre[k]), a, b, u_mid, v_mid)  # in image coordinates
        windows.append((y0, y1, x0, x1))

    yy, xx = np.indices((height, dom_w), dtype=np.float32)
    p = planes.astype(np.float32)[labels]
    visible = p[..., 0] * xx + p[..., 1] * yy + p[..., 2]  # disparity of the surface the left camera sees

    kernel = np.ones((1, 2 * reach + 1), np.uint8)
    layers = [Layer(mask=np.full((height, dom_w), 255, np.uint8), plane=(0.0, 0.0, low))]
    for k, (y0, y1, x0, x1) in enumerate(windows):
        core = (labels[y0:y1, x0:x1] == k).astype(np.uint8)
        a, b, c = planes[k]
        own = (a * xx[y0:y1, x0:x1] + b * yy[y0:y1, x0:x1] + c).astype(np.float32)
        behind = own < visible[y0:y1, x0:x1]
        hidden_part = (cv2.dilate(core, kernel) > 0) & behind
        mask = np.where((core > 0) | hidden_part, 255, 0).astype(np.uint8)
        # canvas u = x - x0, v = y - y0
        layers.append(Layer(mask=mask, plane=(a, b, c + a * x0 + b * y0), offset=(-float(x0), -float(y0))))
    layer_region = np.concatenate([[-1], np.arange(n)]).astype(np.int32)
    return layers, PhotoShader(photo=photo, labels=labels, filler=filler, layer_region=layer_region)
