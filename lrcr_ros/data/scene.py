"""Layered scenes rendered into both views of a rectified stereo pair, with exact disparity for each.

A scene is a list of :class:`Layer`: a silhouette (mask canvas), an optional texture canvas and a disparity plane,
all fixed to the surface. Canvas coordinates ``(u, v)`` relate to LEFT image coordinates by
``u = x + offset_x, v = y + offset_y``; the disparity is ``d = a u + b v + c`` (an affine function, which is what a
plane in 3-D gives under rectified pinhole stereo). A surface point at left column ``x`` is seen in the right view
at ``x - d``, so the right view samples each layer at ``x_l = (x_r + b' y + c') / (1 - a')`` (with the plane
``a' x + b' y + c'`` in image coordinates), i.e. at ``x_r + d_R(x_r)``, where ``d_R = (a' x_r + b' y + c') / (1 - a')``
is the same plane written in right coordinates. Each view is z-buffered independently (larger disparity = nearer
wins), so occlusions and disocclusions are true ones and both disparity maps are exact.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

MASK_THRESHOLD = 128  # a mask canvas covers a point where its bilinear interpolation is >= 0.5


@dataclass
class Layer:
    """One surface: mask (h, w) uint8 0/255, plane (a, b, c) in canvas coordinates, canvas offset, texture."""

    mask: np.ndarray
    plane: tuple[float, float, float]
    offset: tuple[float, float] = (0.0, 0.0)
    texture: np.ndarray | None = None  # (h, w, 3) float32; None when the scene's shader colours the layer

    def image_plane(self) -> tuple[float, float, float]:
        """The plane (a, b, c) in left image coordinates: d = a x + b y + c."""
        a, b, c = self.plane
        ox, oy = self.offset
        return a, b, c + a * ox + b * oy

    def disparity_range(self) -> tuple[float, float]:
        """Smallest and largest disparity over the whole canvas (an affine function peaks at a corner)."""
        a, b, c = self.plane
        h, w = self.mask.shape
        corners = [a * u + b * v + c for u in (0.0, w - 1.0) for v in (0.0, h - 1.0)]
        return float(min(corners)), float(max(corners))


@dataclass
class ViewRender:
    """Per-pixel result of z-buffering the layers in one view."""

    owner: np.ndarray  # (H, W) int32 index of the visible layer, -1 where none
    disparity: np.ndarray  # (H, W) float32 disparity of the visible surface (0 where none)
    source_x: np.ndarray  # (H, W) float32 left-image column of the visible surface point
    windows: list[tuple[int, int, int, int] | None] = field(default_factory=list)  # per layer (y0, y1, x0, x1)


def _window(layer: Layer, view: str, height: int, width: int) -> tuple[int, int, int, int] | None:
    """The image rectangle (y0, y1, x0, x1) where ``layer`` can appear in ``view``; None if off-image."""
    h, w = layer.mask.shape
    ox, oy = layer.offset
    y0, y1 = int(np.floor(-oy)) - 1, int(np.ceil(-oy + h)) + 1
    x0, x1 = int(np.floor(-ox)) - 1, int(np.ceil(-ox + w)) + 1
    if view == "right":
        dmin, dmax = layer.disparity_range()
        x0, x1 = int(np.floor(x0 - dmax)) - 1, int(np.ceil(x1 - dmin)) + 1
    y0, y1, x0, x1 = max(y0, 0), min(y1, height), max(x0, 0), min(x1, width)
    if y0 >= y1 or x0 >= x1:
        return None
    return y0, y1, x0, x1


def _layer_disparity_and_source(layer: Layer, view: str, ys: np.ndarray, xs: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray]:
    """Disparity of ``layer`` at the window's pixels in ``view`` and the left column of those surface points."""
    a, b, c = layer.image_plane()
    # the plane relative to the window's first pixel keeps float32 exact to ~1e-5 px on large images
    x0, y0 = float(xs[0]), float(ys[0])
    scale = 1.0 if view == "left" else 1.0 / (1.0 - a)
    origin = np.float32((a * x0 + b * y0 + c) * scale)
    base = (np.float32(b * scale) * (ys - np.float32(y0))[:, None] + origin) \
        + np.float32(a * scale) * (xs - np.float32(x0))[None, :]
    if view == "left":
        return base, np.broadcast_to(xs[None, :], base.shape)
    return base, xs[None, :] + base


def _sample_mask(layer: Layer, src_x: np.ndarray, ys: np.ndarray) -> np.ndarray:
    ox, oy = layer.offset
    map_x = np.ascontiguousarray(src_x + np.float32(ox), dtype=np.float32)
    map_y = np.ascontiguousarray(np.broadcast_to((ys + np.float32(oy))[:, None], map_x.shape), dtype=np.float32)
    sampled = cv2.remap(layer.mask, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return sampled >= MASK_THRESHOLD


def render_view(layers: list[Layer], height: int, width: int, view: str) -> ViewRender:
    """Z-buffer ``layers`` in the ``"left"`` or ``"right"`` view; on equal disparity the later layer wins."""
    if view not in ("left", "right"):
        raise ValueError(f"view must be 'left' or 'right', not {view!r}")
    zbuf = np.full((height, width), -np.inf, np.float32)
    owner = np.full((height, width), -1, np.int32)
    source_x = np.zeros((height, width), np.float32)
    ys_all = np.arange(height, dtype=np.float32)
    xs_all = np.arange(width, dtype=np.float32)
    windows: list[tuple[int, int, int, int] | None] = []
    for k, layer in enumerate(layers):
        a = layer.image_plane()[0]
        if view == "right" and a >= 0.95:
            raise ValueError(f"layer {k}: plane slope a={a:.3f} would fold the right view (needs a < 1)")
        win = _window(layer, view, height, width)
        windows.append(win)
        if win is None:
            continue
        y0, y1, x0, x1 = win
        ys, xs = ys_all[y0:y1], xs_all[x0:x1]
        d, src = _layer_disparity_and_source(layer, view, ys, xs)
        z = zbuf[y0:y1, x0:x1]
        closer = _sample_mask(layer, src, ys) & (d >= z)
        np.copyto(z, d, where=closer)
        np.copyto(owner[y0:y1, x0:x1], k, where=closer)
        np.copyto(source_x[y0:y1, x0:x1], src, where=closer)
    disparity = np.where(owner >= 0, zbuf, 0).astype(np.float32)
    return ViewRender(owner=owner, disparity=disparity, source_x=source_x, windows=windows)


def visible_in_other_view(this: ViewRender, other: ViewRender, view: str) -> np.ndarray:
    """Pixels of ``this`` view whose surface point is visible in ``other`` (the NOC mask).

    A left pixel at x is seen in the right view at x - d (x + d for a right pixel). It counts as visible when that
    position lies inside the other image and both pixels around it show the same layer there, so interpolating
    the other view between them gives this surface (a strict, discrete definition that tests can rely on).
    """
    h, w = this.owner.shape
    xs = np.arange(w, dtype=np.float32)[None, :]
    pos = xs - this.disparity if view == "left" else xs + this.disparity
    x0 = np.floor(pos)
    x1 = np.where(pos > x0, x0 + 1, x0)
    inside = (x0 >= 0) & (x1 <= w - 1)
    i0 = np.clip(x0, 0, w - 1).astype(np.intp)
    i1 = np.clip(x1, 0, w - 1).astype(np.intp)
    o0 = np.take_along_axis(other.owner, i0, axis=1)
    o1 = np.take_along_axis(other.owner, i1, axis=1)
    return inside & (this.owner >= 0) & (o0 == this.owner) & (o1 == this.owner)


def shade_layer_textures(layers: list[Layer], render: ViewRender) -> np.ndarray:
    """Colour each pixel from its visible layer's texture canvas (bilinear), float32 (H, W, 3)."""
    h, w = render.owner.shape
    image = np.zeros((h, w, 3), np.float32)
    ys_all = np.arange(h, dtype=np.float32)
    for k, (layer, win) in enumerate(zip(layers, render.windows)):
        if win is None or layer.texture is None:
            continue
        y0, y1, x0, x1 = win
        sel = render.owner[y0:y1, x0:x1] == k
        if not sel.any():
            continue
        ox, oy = layer.offset
        map_x = np.ascontiguousarray(render.source_x[y0:y1, x0:x1] + np.float32(ox), dtype=np.float32)
        map_y = np.ascontiguousarray(np.broadcast_to((ys_all[y0:y1] + np.float32(oy))[:, None], map_x.shape),
                                     dtype=np.float32)
        colour = cv2.remap(layer.texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        np.copyto(image[y0:y1, x0:x1], colour, where=sel[..., None])
    return image
