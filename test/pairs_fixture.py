"""A small folder of real-pair layout (NAME/left.png, right.png, disp_left.npy or .pfm) made from synthetic pairs,
for the pairs reader, ``evaluate --dataset pairs`` and training's validation pairs."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from lrcr_ros.data.formats import write_pfm
from lrcr_ros.data.synthetic import SyntheticConfig, generate_pair


def write_pair(folder: Path, seed: int, pfm: bool = False, max_disparity: int = 24) -> np.ndarray:
    """Write pair ``seed`` into ``folder`` with unknown ground truth in its top rows; return that ground truth."""
    s = generate_pair(seed, SyntheticConfig(height=48, width=96, max_disparity=max_disparity))
    folder.mkdir(parents=True)
    cv2.imwrite(str(folder / "left.png"), s.left[:, :, ::-1])
    cv2.imwrite(str(folder / "right.png"), s.right[:, :, ::-1])
    gt = np.where(s.valid, s.disparity, np.nan).astype(np.float32)
    gt[:3] = np.nan  # unknown rows, as real ground truth has
    if pfm:
        write_pfm(folder / "disp_left.pfm", np.where(np.isfinite(gt), gt, np.inf).astype(np.float32))
    else:
        np.save(folder / "disp_left.npy", gt)
    return gt
