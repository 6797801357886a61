"""Surface textures for the synthetic generator: real photographs from scikit-image and procedural patterns.

Every texture is a float32 (h, w, 3) array in [0, 255]. Photographs are the images that scikit-image ships
inside its wheel (they load offline); ``stereo_motorcycle`` is deliberately absent: that pair is evaluation data.
"""
from __future__ import annotations

import functools
import warnings

import cv2
import numpy as np

# images inside the scikit-image wheel (no download); never add "stereo_motorcycle" (kept for evaluation)
PHOTO_NAMES: tuple[str, ...] = (
    "astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "hubble_deep_field", "retina",
    "brick", "grass", "gravel", "camera", "coins", "moon", "page", "text", "clock", "cell",
)
EXCLUDED_PHOTOS = frozenset({"stereo_motorcycle"})
PHOTO_MAX_SIDE = 512
PROCEDURAL_KINDS: tuple[str, ...] = ("noise", "stripes", "checkers", "gradient", "weak", "dots")


def _as_rgb_uint8(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype == bool:
        img = img.astype(np.uint8) * 255
    elif img.dtype != np.uint8:
        img = np.clip(img.astype(np.float64) * (255.0 if img.max() <= 1.0 else 1.0), 0, 255).astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return np.ascontiguousarray(img[..., :3])


@functools.lru_cache(maxsize=None)
def load_photo(name: str) -> np.ndarray:
    """One scikit-image photograph as uint8 RGB, longest side at most ``PHOTO_MAX_SIDE`` (cached)."""
    if name in EXCLUDED_PHOTOS:
        raise ValueError(f"{name} is evaluation data and must not be used as a training texture")
    import skimage.data

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        img = _as_rgb_uint8(getattr(skimage.data, name)())
    scale = PHOTO_MAX_SIDE / max(img.shape[:2])
    if scale < 1.0:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return img


@functools.lru_cache(maxsize=1)
def available_photos() -> tuple[str, ...]:
    """Names of ``PHOTO_NAMES`` that load here (one that would need a download is skipped, never fetched)."""
    names = []
    for name in PHOTO_NAMES:
        try:
            load_photo(name)
        except Exception:  # noqa: BLE001 - an image that needs a download is simply not used
            continue
        names.append(name)
    if not names:
        raise RuntimeError("no scikit-image photograph could be loaded for synthetic textures")
    return tuple(names)


def photo_bank() -> tuple[np.ndarray, ...]:
    """All available photographs, uint8 RGB, in the order of :func:`available_photos`."""
    return tuple(load_photo(name) for name in available_photos())


def random_affine(rng: np.random.Generator, src_shape: tuple[int, ...], height: int, width: int,
                  max_rotation_deg: float = 30.0, scale_range: tuple[float, float] = (0.5, 2.0)
                  ) -> tuple[np.ndarray, bool]:
    """A random rotation + scale + translation (2x3 matrix) mapping a source of ``src_shape`` onto a
    (height, width) output, and whether to flip the output horizontally."""
    sh, sw = src_shape[:2]
    cover = max(height / sh, width / sw)  # the scale at which the source just covers the output
    scale = cover * float(np.exp(rng.uniform(np.log(scale_range[0]), np.log(scale_range[1]))))
    matrix = cv2.getRotationMatrix2D((sw / 2.0, sh / 2.0), rng.uniform(-max_rotation_deg, max_rotation_deg), scale)
    px, py = rng.uniform(0.25, 0.75) * sw, rng.uniform(0.25, 0.75) * sh  # source point put at the centre
    matrix[:, 2] += np.array([width / 2.0, height / 2.0]) - matrix @ np.array([px, py, 1.0])
    return matrix, bool(rng.random() < 0.5)


def apply_affine(src: np.ndarray, matrix: np.ndarray, flip: bool, height: int, width: int,
                 interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
    """Warp ``src`` by ``matrix`` into (height, width), reflecting at the borders, then optionally flip."""
    out = cv2.warpAffine(src, matrix, (width, height), flags=interpolation, borderMode=cv2.BORDER_REFLECT_101)
    return np.ascontiguousarray(out[:, ::-1]) if flip else out


def random_affine_crop(rng: np.random.Generator, src: np.ndarray, height: int, width: int) -> np.ndarray:
    """A (height, width) view of ``src`` under a random rotation, scale, flip and translation."""
    matrix, flip = random_affine(rng, src.shape, height, width)
    return apply_affine(src, matrix, flip, height, width)


def photo_texture(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """A random crop of a random photograph, randomly rotated, scaled and colour-shifted, float32 RGB."""
    bank = photo_bank()
    src = bank[int(rng.integers(len(bank)))]
    tex = random_affine_crop(rng, src, height, width).astype(np.float32)
    return _recolour(rng, tex)


def _recolour(rng: np.random.Generator, tex: np.ndarray) -> np.ndarray:
    """Random contrast, brightness and channel mixing, so a few photographs give many surfaces."""
    if rng.random() < 0.3:  # gray photo tinted
        gray = tex.mean(axis=2, keepdims=True)
        tint = rng.uniform(0.5, 1.2, size=3).astype(np.float32)
        tex = gray * tint
    if rng.random() < 0.5:
        tex = tex[..., rng.permutation(3)]
    contrast = rng.uniform(0.6, 1.3)
    mean = tex.mean()
    tex = (tex - mean) * contrast + mean + rng.uniform(-30, 30)
    return np.clip(tex, 0, 255).astype(np.float32)


def _coords(height: int, width: int, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates rotated by ``angle`` (radians): (u, v) float32 grids."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    c, s = np.float32(np.cos(angle)), np.float32(np.sin(angle))
    return x * c + y * s, -x * s + y * c


def multiscale_noise(rng: np.random.Generator, height: int, width: int, octaves: int = 4,
                     base_cells: float | None = None) -> np.ndarray:
    """Value noise in [0, 1]: bicubic-upsampled random grids at several scales, amplitudes falling by half."""
    out = np.zeros((height, width), np.float32)
    cells = base_cells or rng.uniform(2.0, 8.0)
    amplitude, total = 1.0, 0.0
    for _ in range(octaves):
        gh, gw = max(2, int(round(height / max(height, width) * cells)) + 1), max(2, int(round(width / max(height, width) * cells)) + 1)
        grid = rng.random((gh, gw), dtype=np.float32)
        out += amplitude * cv2.resize(grid, (width, height), interpolation=cv2.INTER_CUBIC)
        total += amplitude
        amplitude *= rng.uniform(0.4, 0.7)
        cells *= 2.0
    out /= total
    lo, hi = float(out.min()), float(out.max())
    return (out - lo) / max(hi - lo, 1e-6)


def _colourise(rng: np.random.Generator, t: np.ndarray, contrast: float = 1.0) -> np.ndarray:
    """Map a scalar field in [0, 1] to RGB between two random colours."""
    c0 = rng.uniform(0, 255, size=3).astype(np.float32)
    c1 = rng.uniform(0, 255, size=3).astype(np.float32)
    mid = (c0 + c1) / 2
    c0 = mid + (c0 - mid) * contrast
    c1 = mid + (c1 - mid) * contrast
    return (c0 + t[..., None] * (c1 - c0)).astype(np.float32)


def procedural_texture(rng: np.random.Generator, height: int, width: int, kind: str | None = None) -> np.ndarray:
    """A procedural pattern, float32 RGB in [0, 255].

    Kinds: ``noise`` (value noise at several scales), ``stripes`` (sine or square, any orientation),
    ``checkers``, ``gradient`` (smooth ramp), ``weak`` (nearly flat, low-contrast noise: the hard case for
    matching), ``dots`` (random blobs).
    """
    kind = kind or PROCEDURAL_KINDS[int(rng.integers(len(PROCEDURAL_KINDS)))]
    if kind == "noise":
        t = multiscale_noise(rng, height, width, octaves=int(rng.integers(2, 6)), base_cells=rng.uniform(2, 40))
        tex = _colourise(rng, t)
    elif kind == "stripes":
        u, _ = _coords(height, width, rng.uniform(0, np.pi))
        period = rng.uniform(4.0, 40.0)
        t = 0.5 + 0.5 * np.sin(u * np.float32(2 * np.pi / period))
        if rng.random() < 0.5:
            t = (t > 0.5).astype(np.float32)
        tex = _colourise(rng, t)
    elif kind == "checkers":
        u, v = _coords(height, width, rng.uniform(0, np.pi / 2))
        size = rng.uniform(4.0, 32.0)
        t = ((np.floor(u / size) + np.floor(v / size)) % 2).astype(np.float32)
        tex = _colourise(rng, t)
    elif kind == "gradient":
        u, _ = _coords(height, width, rng.uniform(0, 2 * np.pi))
        t = (u - u.min()) / max(float(u.max() - u.min()), 1e-6)
        tex = _colourise(rng, t)
    elif kind == "weak":
        t = multiscale_noise(rng, height, width, octaves=3, base_cells=rng.uniform(2, 10))
        tex = _colourise(rng, t, contrast=rng.uniform(0.02, 0.12))
    elif kind == "dots":
        t = multiscale_noise(rng, height, width, octaves=2, base_cells=rng.uniform(10, 40))
        t = (t > rng.uniform(0.5, 0.7)).astype(np.float32)
        tex = _colourise(rng, cv2.GaussianBlur(t, (0, 0), 0.7))
    else:
        raise ValueError(f"unknown procedural texture kind {kind!r}; use one of {', '.join(PROCEDURAL_KINDS)}")
    if kind != "weak" and rng.random() < 0.5:  # fine grain so flat-looking patterns still have some signal
        tex = tex + rng.normal(0.0, rng.uniform(1.0, 6.0), size=(height, width, 1)).astype(np.float32)
    return np.clip(tex, 0, 255).astype(np.float32)


def random_texture(rng: np.random.Generator, height: int, width: int, photo_fraction: float = 0.5) -> np.ndarray:
    """A photograph texture with probability ``photo_fraction``, else a procedural one."""
    if rng.random() < photo_fraction:
        return photo_texture(rng, height, width)
    return procedural_texture(rng, height, width)
