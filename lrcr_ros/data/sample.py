"""One stereo pair with whatever ground truth its source has: the type every reader and the generator return."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class StereoSample:
    """A rectified stereo pair, optional ground truth for both views, masks and calibration.

    Images are (H, W, 3) RGB (uint8, or uint16 for real sets that store 16 bits). Disparities are (H, W) float32
    in pixels, 0 where unknown; ``valid`` is where the left disparity is known (KITTI's ALL mask), ``valid_noc``
    the non-occluded subset of it (left pixels that are visible in the right view) where the source defines one.
    """

    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray | None = None
    valid: np.ndarray | None = None
    disparity_right: np.ndarray | None = None
    valid_right: np.ndarray | None = None
    valid_noc: np.ndarray | None = None
    name: str = ""
    calibration: dict | None = None
    max_disparity: int | None = None
    valid_noc_right: np.ndarray | None = None  # right pixels visible in the left view (synthetic data has it)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the pair."""
        return int(self.left.shape[0]), int(self.left.shape[1])

    def visible_labelled(self, view: str = "left") -> np.ndarray | None:
        """Labelled pixels of ``view`` that are visible in the other view: ``valid & valid_noc`` (either alone
        where the other is unknown, None where both are)."""
        valid, noc = (self.valid, self.valid_noc) if view == "left" else (self.valid_right, self.valid_noc_right)
        if noc is None or valid is None:
            return valid if noc is None else noc
        return valid & noc

    @property
    def has_ground_truth(self) -> bool:
        """Whether the left disparity is known somewhere."""
        return self.disparity is not None and self.valid is not None and bool(self.valid.any())
