"""The numbers of a stereo_msgs/DisparityImage and of depth, from camera_info and the pipeline (pure functions).

Conventions of stereo_image_proc: ``f`` is the (right) camera's fx = P[0], the baseline ``t = -P_right[3] /
P_right[0]`` in metres, depth ``Z = f * t / d``; invalid disparities are below ``min_disparity`` (we publish
them as ``min_disparity - 1``, never NaN), so its point_cloud node drops them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class StereoCalibration:
    """fx (pixels) and baseline (metres) from the right camera's projection matrix P (row-major 3x4)."""

    f: float
    t: float
    cx: float = 0.0
    cy: float = 0.0
    cx_right: float = 0.0

    @property
    def valid(self) -> bool:
        return self.f > 0.0 and self.t > 0.0

    @staticmethod
    def from_projections(p_left: list[float] | np.ndarray | None, p_right: list[float] | np.ndarray | None
                         ) -> "StereoCalibration":
        """From the two camera_info P arrays (either may be missing: then f = t = 0)."""
        if p_right is None or len(p_right) != 12 or float(p_right[0]) == 0.0:
            return StereoCalibration(0.0, 0.0)
        pr = [float(v) for v in p_right]
        pl = [float(v) for v in p_left] if p_left is not None and len(p_left) == 12 else pr
        return StereoCalibration(f=pr[0], t=-pr[3] / pr[0], cx=pl[2], cy=pl[6], cx_right=pr[2])

    @staticmethod
    def from_infos(left_info: Any | None, right_info: Any | None) -> "StereoCalibration":
        """From the ``p`` arrays of two sensor_msgs/CameraInfo messages (rclpy or rosbags; either may be
        missing: then f = t = 0 without the right one)."""
        return StereoCalibration.from_projections(None if left_info is None else list(left_info.p),
                                                  None if right_info is None else list(right_info.p))


def camera_info_size_problem(info: Any | None, height: int, width: int, side: str) -> str | None:
    """Why a sensor_msgs/CameraInfo does not describe a ``width`` x ``height`` image, or None if it does.

    The expected image size is the info's region of interest (the full ``width`` x ``height`` when ``roi`` is
    unset) divided by its ``binning_x`` / ``binning_y`` (REP 104). An info without a size (0 x 0) is not
    checked: it carries no claim about the image.
    """
    if info is None:
        return None
    full_w, full_h = int(getattr(info, "width", 0) or 0), int(getattr(info, "height", 0) or 0)
    if full_w == 0 or full_h == 0:
        return None
    roi = getattr(info, "roi", None)
    roi_w, roi_h = (int(getattr(roi, "width", 0) or 0), int(getattr(roi, "height", 0) or 0)) if roi else (0, 0)
    base_w, base_h = (roi_w, roi_h) if roi_w and roi_h else (full_w, full_h)
    bin_x, bin_y = max(int(getattr(info, "binning_x", 0) or 0), 1), max(int(getattr(info, "binning_y", 0) or 0), 1)
    want_w, want_h = base_w // bin_x, base_h // bin_y
    if (want_w, want_h) == (width, height):
        return None
    how = f"{full_w}x{full_h}" + (f", roi {roi_w}x{roi_h}" if roi_w and roi_h else "") + \
        (f", binning {bin_x}x{bin_y}" if (bin_x, bin_y) != (1, 1) else "")
    return f"{side} camera_info describes a {want_w}x{want_h} image ({how}) but the images are {width}x{height}"


def calibration_for_images(left_info: Any | None, right_info: Any | None, height: int, width: int
                           ) -> tuple[StereoCalibration, str | None]:
    """The calibration of a ``width`` x ``height`` stereo pair from its camera_info messages, and the problem
    if they describe images of another size: then f = t = 0 (disparity stays right; depth and points2, which
    would be wrong by the size ratio, are not made), as without camera_info."""
    for info, side in ((left_info, "left"), (right_info, "right")):
        problem = camera_info_size_problem(info, height, width, side)
        if problem:
            return StereoCalibration(0.0, 0.0), problem
    return StereoCalibration.from_infos(left_info, right_info), None


@dataclass(frozen=True)
class ValidWindow:
    x_offset: int
    y_offset: int
    width: int
    height: int


def valid_window(height: int, width: int, max_disparity: int, border: int = 5, view: str = "left") -> ValidWindow:
    """Region where every disparity of the range had a partner pixel, clipped to the image (never negative).

    Columns left of ``max_disparity`` could only see part of the range (right of ``width - max_disparity`` for
    the right view), and the cost network's 11x11 footprint is padded within ``border`` pixels of the edges.
    """
    if view not in ("left", "right"):
        raise ValueError(f"view must be 'left' or 'right', got {view!r}")
    y0 = min(height, border)
    if view == "left":
        x0 = min(width, max_disparity + border)
        return ValidWindow(x0, y0, max(0, width - border - x0), max(0, height - 2 * y0))
    x0 = min(width, border)
    return ValidWindow(x0, y0, max(0, width - max_disparity - border - x0), max(0, height - 2 * y0))


def disparity_range(num_disparities: int, scale: float) -> tuple[float, float]:
    """(min_disparity, max_disparity) in input pixels of a search over ``num_disparities`` levels (0 .. D-1)
    made at ``scale`` times the input resolution."""
    if num_disparities < 1 or not scale > 0:
        raise ValueError(f"need num_disparities >= 1 and scale > 0, got {num_disparities}, {scale}")
    return 0.0, (int(num_disparities) - 1) / float(scale)


def invalid_value(min_disparity: float) -> float:
    """The value written into invalid pixels: below ``min_disparity``, as stereo_image_proc expects."""
    return float(min_disparity) - 1.0


def depth_from_disparity(disparity: np.ndarray, calib: StereoCalibration, min_disparity: float = 0.0
                         ) -> np.ndarray:
    """Depth in metres ``f * t / (d - (cx - cx'))`` (``f t / d`` for equal principal points), NaN where the
    disparity is invalid (``<= max(min_disparity, 0)``) or the calibration is unknown."""
    d = np.asarray(disparity, np.float32)
    out = np.full(d.shape, np.nan, np.float32)
    if not calib.valid:
        return out
    dd = d - (calib.cx - calib.cx_right)
    ok = np.isfinite(d) & (d > max(float(min_disparity), 0.0)) & (dd > 0)
    out[ok] = calib.f * calib.t / dd[ok]
    return out


def points_from_disparity(disparity: np.ndarray, calib: StereoCalibration, min_disparity: float = 0.0
                          ) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) xyz in the left optical frame and the (N,) flat pixel indices they come from.

    As stereo_image_proc's point_cloud node (via the stereo camera model): ``Z = f t / (d - (cx - cx'))``,
    ``X = (u - cx) Z / f``, ``Y = (v - cy) Z / f``.
    """
    d = np.asarray(disparity, np.float32)
    h, w = d.shape
    if not calib.valid:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.int64)
    dd = d - (calib.cx - calib.cx_right)
    ok = np.isfinite(d) & (d > max(float(min_disparity), 0.0)) & (dd > 0)
    idx = np.flatnonzero(ok)
    v, u = np.divmod(idx, w)
    z = calib.f * calib.t / dd.ravel()[idx]
    x = (u - calib.cx) * z / calib.f
    y = (v - calib.cy) * z / calib.f
    return np.stack([x, y, z], axis=1).astype(np.float32), idx


def mark_invalid(disparity: np.ndarray, min_disparity: float) -> np.ndarray:
    """A float32 copy with non-finite values and values below ``min_disparity`` set to
    :func:`invalid_value` (the DisparityImage convention; never NaN)."""
    d = np.array(disparity, np.float32, copy=True)
    d[~np.isfinite(d) | (d < float(min_disparity))] = invalid_value(min_disparity)
    return d
