"""Stereo rectification from camera_info, as image_proc's rectify node does it (pure functions over OpenCV).

A calibrated stereo camera's camera_info carries, per side, the intrinsics ``K``, the distortion ``D``
(``distortion_model`` plumb_bob, rational_polynomial or equidistant), the rectifying rotation ``R`` and the
rectified projection ``P``. The rectified image is the raw one sampled at, for each rectified pixel, where
``P``'s ray (rotated back by ``R^T``) lands through ``K`` and ``D``: ``cv2.initUndistortRectifyMap`` (or its
fisheye twin for equidistant). Rectified pairs have their epipolar lines on image rows, which the matcher
needs; disparity, ``f`` and ``t`` then come from the ``P`` matrices as for any rectified pair.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np

from ..errors import InputError

PINHOLE_MODELS = ("plumb_bob", "rational_polynomial")
FISHEYE_MODELS = ("equidistant",)


@dataclass(frozen=True)
class CameraModel:
    """The parts of a sensor_msgs/CameraInfo rectification needs (row-major arrays as numpy)."""

    width: int
    height: int
    distortion_model: str
    k: np.ndarray  # 3x3
    d: np.ndarray  # n
    r: np.ndarray  # 3x3
    p: np.ndarray  # 3x4

    @staticmethod
    def of(info: Any, side: str) -> "CameraModel":
        """From a CameraInfo of any message library; :class:`InputError` when it cannot rectify."""
        def matrix(name: str, shape: tuple[int, int]) -> np.ndarray:
            values = np.asarray(list(getattr(info, name)), np.float64)
            if values.size != shape[0] * shape[1]:
                raise InputError(f"{side} camera_info {name.upper()} has {values.size} values, not "
                                 f"{shape[0] * shape[1]}")
            return values.reshape(shape)

        k, r, p = matrix("k", (3, 3)), matrix("r", (3, 3)), matrix("p", (3, 4))
        if k[0, 0] <= 0 or k[1, 1] <= 0:
            raise InputError(f"{side} camera_info has no intrinsics (K[0] = {k[0, 0]:g}): the camera is not "
                             "calibrated, so its images cannot be rectified")
        if p[0, 0] <= 0:
            raise InputError(f"{side} camera_info has no projection (P[0] = {p[0, 0]:g}): it cannot be rectified")
        if not np.any(r):
            r = np.eye(3)  # an unset R (all zero) means no rotation, as image_geometry reads it
        binning = (int(getattr(info, "binning_x", 0) or 0), int(getattr(info, "binning_y", 0) or 0))
        roi = getattr(info, "roi", None)
        if max(binning) > 1 or (roi is not None and int(getattr(roi, "width", 0) or 0) > 0):
            raise InputError(f"{side} camera_info sets binning or a region of interest, which rectify does not "
                             "support: rectify with image_proc, or publish full-resolution images")
        model = str(getattr(info, "distortion_model", "") or "plumb_bob")
        d = np.asarray(list(getattr(info, "d", [])), np.float64)
        if model not in PINHOLE_MODELS + FISHEYE_MODELS:
            raise InputError(f"{side} camera_info distortion_model {model!r} is not supported; supported: "
                             f"{', '.join(PINHOLE_MODELS + FISHEYE_MODELS)}")
        if model in FISHEYE_MODELS and d.size < 4:
            raise InputError(f"{side} camera_info: equidistant distortion needs 4 coefficients, got {d.size}")
        return CameraModel(int(info.width), int(info.height), model, k, d, r, p)

    def key(self) -> bytes:
        """Identifies the maps this model gives (a camera_info stream repeats the same one)."""
        parts = [np.array([self.width, self.height], np.float64), self.k, self.d, self.r, self.p]
        return self.distortion_model.encode() + b"|" + b"".join(a.tobytes() for a in parts)


def rectify_maps(model: CameraModel, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(map_x, map_y), float32 (height, width): for each rectified pixel, where to sample the raw image."""
    size = (int(width), int(height))
    new_k = model.p[:, :3]
    if model.distortion_model in FISHEYE_MODELS:
        return cv2.fisheye.initUndistortRectifyMap(model.k, model.d[:4], model.r, new_k, size, cv2.CV_32FC1)
    return cv2.initUndistortRectifyMap(model.k, model.d, model.r, new_k, size, cv2.CV_32FC1)


class Rectifier:
    """Rectifies the images of a stereo stream, building each side's maps once per camera_info (and size)."""

    def __init__(self) -> None:
        self._maps: dict[str, tuple[bytes, tuple[int, int], np.ndarray, np.ndarray]] = {}
        self.builds = 0

    def __call__(self, side: str, image: np.ndarray, info: Any | None) -> np.ndarray:
        """``image`` rectified by ``info``; :class:`InputError` without camera_info or when it cannot rectify."""
        if info is None:
            raise InputError(f"rectify needs the {side} camera_info, and none came with this pair")
        model = CameraModel.of(info, side)
        h, w = image.shape[:2]
        if model.width and model.height and (model.width, model.height) != (w, h):
            raise InputError(f"{side} camera_info describes a {model.width}x{model.height} image but the image is "
                             f"{w}x{h}")
        key = model.key()
        cached = self._maps.get(side)
        if cached is None or cached[0] != key or cached[1] != (h, w):
            map_x, map_y = rectify_maps(model, h, w)
            self._maps[side] = cached = (key, (h, w), map_x, map_y)
            self.builds += 1
        return cv2.remap(image, cached[2], cached[3], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def read_calibration_yaml(path: str | Path) -> SimpleNamespace:
    """A camera_calibration / camera_info_manager YAML file (``image_width``, ``image_height``,
    ``distortion_model``, ``camera_matrix``, ``distortion_coefficients``, ``rectification_matrix``,
    ``projection_matrix``, each matrix as ``{rows, cols, data}``) as a CameraInfo-like object for
    :class:`Rectifier`; :class:`InputError` naming the file and what is wrong with it."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise InputError(f"calibration file {path} does not exist")
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(f"calibration file {path} is not readable YAML: {str(exc).splitlines()[0]}") from None

    def data(key: str, size: int | None) -> list[float]:
        entry = doc.get(key) if isinstance(doc, dict) else None
        values = entry.get("data") if isinstance(entry, dict) else None
        if not isinstance(values, list) or (size is not None and len(values) != size):
            want = f"{size} numbers" if size else "a list of numbers"
            raise InputError(f"calibration file {path}: '{key}' needs a 'data' list of {want} (camera_calibration's "
                             "format)")
        return [float(v) for v in values]

    if not isinstance(doc, dict) or "image_width" not in doc or "image_height" not in doc:
        raise InputError(f"calibration file {path} has no image_width / image_height: is it a camera_calibration "
                         "YAML file?")
    return SimpleNamespace(width=int(doc["image_width"]), height=int(doc["image_height"]),
                           distortion_model=str(doc.get("distortion_model", "plumb_bob")),
                           k=data("camera_matrix", 9), d=data("distortion_coefficients", None),
                           r=data("rectification_matrix", 9), p=data("projection_matrix", 12),
                           binning_x=0, binning_y=0, roi=None)
