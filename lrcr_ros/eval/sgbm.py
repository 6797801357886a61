"""OpenCV StereoSGBM, the classical reference every report and benchmark shows beside the model."""
from __future__ import annotations

import cv2
import numpy as np

from ..model.postprocess import fill_holes_from_left


def sgbm_matcher(max_disparity: int, block_size: int = 5) -> cv2.StereoSGBM:
    """StereoSGBM 3-way, the given block size, ``max_disparity`` rounded up to a multiple of 16.

    OpenCV's recommended smoothness penalties for one channel (P1 = 8 b^2, P2 = 32 b^2), no uniqueness or
    speckle filtering: the plain semi-global matcher.
    """
    return cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=sgbm_num_disparities(max_disparity), blockSize=block_size,
        P1=8 * block_size * block_size, P2=32 * block_size * block_size,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)


def sgbm_num_disparities(max_disparity: int) -> int:
    return int(np.ceil(max_disparity / 16.0) * 16)


def _gray_u8(img: np.ndarray) -> np.ndarray:
    x = np.asarray(img)
    if x.ndim == 3:
        x = cv2.cvtColor(x[:, :, :3].astype(np.float32), cv2.COLOR_RGB2GRAY)
    if x.dtype != np.uint8:
        x = x.astype(np.float32)
        lo, hi = float(x.min()), float(x.max())
        x = ((x - lo) / (hi - lo if hi > lo else 1.0) * 255.0).round().astype(np.uint8)
    return x


def sgbm_disparity(left: np.ndarray, right: np.ndarray, max_disparity: int, block_size: int = 5,
                   fill: bool = True) -> np.ndarray:
    """Float32 disparity of the left view; invalid pixels NaN, or filled from the left when ``fill``.

    Both images are padded on the left by the disparity range (border replicated) and the result cropped, so
    the first ``numDisparities`` columns, which OpenCV leaves invalid, get a disparity too.
    """
    pad = sgbm_num_disparities(max_disparity)
    gl = cv2.copyMakeBorder(_gray_u8(left), 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    gr = cv2.copyMakeBorder(_gray_u8(right), 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = sgbm_matcher(max_disparity, block_size).compute(gl, gr)[:, pad:]
    disp = raw.astype(np.float32) / 16.0
    disp[raw < 0] = np.nan
    return fill_holes_from_left(disp) if fill else disp
