"""Camera differences between the two views: gain, per-channel gain, gamma, brightness, blur and noise."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class PhotometricRanges:
    """How far each view's camera may deviate; each view draws its own values independently."""

    gain: float = 0.2  # gain in [1 - gain, 1 + gain]
    channel_gain: float = 0.05  # extra per-channel gain in [1 - x, 1 + x] (white balance)
    gamma: float = 0.2  # gamma in [1 - gamma, 1 + gamma]
    brightness: float = 10.0  # offset in [-b, b] grey levels
    noise_std_max: float = 4.0  # Gaussian noise std in [0, max] grey levels
    blur_sigma_max: float = 1.0  # Gaussian blur sigma in [0, max] px (below 0.3: no blur)


@dataclass(frozen=True)
class CameraResponse:
    """One camera's fixed response; noise is drawn fresh for every image."""

    blur_sigma: float = 0.0
    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    gamma: float = 1.0
    brightness: float = 0.0
    noise_std: float = 0.0

    @classmethod
    def draw(cls, rng: np.random.Generator, ranges: PhotometricRanges) -> "CameraResponse":
        """A random camera within ``ranges``."""
        gain = rng.uniform(1 - ranges.gain, 1 + ranges.gain) * rng.uniform(1 - ranges.channel_gain,
                                                                            1 + ranges.channel_gain, size=3)
        return cls(blur_sigma=float(rng.uniform(0.0, ranges.blur_sigma_max)), gain=tuple(float(g) for g in gain),
                   gamma=float(rng.uniform(1 - ranges.gamma, 1 + ranges.gamma)),
                   brightness=float(rng.uniform(-ranges.brightness, ranges.brightness)),
                   noise_std=float(rng.uniform(0.0, ranges.noise_std_max)))

    def apply(self, rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
        """Render float32 RGB [0, 255] through this camera to uint8: blur, then gamma, gain and offset (one
        look-up table per channel on the rounded image), then noise."""
        img = image.astype(np.float32, copy=False)
        if self.blur_sigma >= 0.3:
            img = cv2.GaussianBlur(img, (0, 0), self.blur_sigma)
        levels = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        if self == IDEAL_CAMERA:
            return levels
        response = 255.0 * (np.arange(256, dtype=np.float64) / 255.0) ** self.gamma
        table = response[:, None] * np.asarray(self.gain)[None, :] + self.brightness  # (256, 3)
        if self.noise_std <= 0:
            lut = np.clip(np.rint(table), 0, 255).astype(np.uint8).reshape(256, 1, 3)
            return cv2.LUT(levels, lut)
        out = cv2.LUT(levels, table.astype(np.float32).reshape(256, 1, 3))
        # triangular noise (sum of two uniforms, variance matched): near-Gaussian at a third of the cost
        noise = rng.random(out.shape, dtype=np.float32)
        noise += rng.random(out.shape, dtype=np.float32)
        noise -= np.float32(1.0)
        out += np.float32(self.noise_std * np.sqrt(6.0)) * noise
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)


IDEAL_CAMERA = CameraResponse()


def draw_stereo_cameras(rng: np.random.Generator, ranges: PhotometricRanges | None
                        ) -> tuple[CameraResponse, CameraResponse]:
    """Independent left and right cameras (both ideal when ``ranges`` is None)."""
    if ranges is None:
        return IDEAL_CAMERA, IDEAL_CAMERA
    return CameraResponse.draw(rng, ranges), CameraResponse.draw(rng, ranges)
