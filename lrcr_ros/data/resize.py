"""Ground truth at another resolution: nearest neighbour, so that no value blends across a disparity edge."""
from __future__ import annotations

import cv2
import numpy as np


def ground_truth_at(disp: np.ndarray, valid: np.ndarray, size: tuple[int, int], scale: float, offset: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Ground truth resized to (h, w) ``size``: nearest neighbour, values ``d * scale - offset`` (``scale``: the
    resize's factor in disparity units; ``offset``: where a pooled level's centre sits, see
    :func:`lrcr_ros.train.volumes.lrcr_ground_truth`), and its valid mask resized the same way."""
    h, w = size
    if disp.shape == (h, w) and scale == 1.0 and offset == 0.0:
        return disp.astype(np.float32), valid.astype(bool)
    d = cv2.resize(disp.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST) * scale - offset
    v = cv2.resize(valid.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
    return d, v
