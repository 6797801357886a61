"""The messages the stereo node publishes for one frame, built offline from a :class:`StereoResult`.

Mirrors ``StereoNode._publish`` (lrcr_ros/ros/node.py) at ``input_scale = 1`` with the same functions of
:mod:`lrcr_ros.ros.disparity_fields`: ``min/max_disparity`` from the preset's range, ``delta_d`` from the
pipeline, invalid pixels at ``min_disparity - 1``, valid windows per view, headers of the left image (the right
view keeps the right image's frame_id), depth only with a usable calibration. bag_replay's test checks that a
live node and this module agree field by field.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..ros.disparity_fields import (StereoCalibration, depth_from_disparity, disparity_range, mark_invalid,
                                    valid_window)
from . import messages as M

OUTPUT_TOPICS = ("disparity", "attention", "right/disparity", "right/attention", "depth")
OUTPUT_TYPES = {"disparity": M.DISPARITY, "attention": M.IMAGE, "right/disparity": M.DISPARITY,
                "right/attention": M.IMAGE, "depth": M.IMAGE}


@dataclass(frozen=True)
class DisparityFields:
    """The DisparityImage numbers of one pipeline at one input size."""

    min_disparity: float
    max_disparity: float
    delta_d: float

    @property
    def max_pixels(self) -> int:
        return int(np.ceil(self.max_disparity))


def disparity_fields(pipeline: Any, factor: float = 1.0) -> DisparityFields:
    """As the node: the preset's search range in input pixels, ``delta_d`` scaled by the input factor."""
    preset = pipeline.preset
    min_d, max_d = disparity_range(preset.num_disparities, float(preset.scale) / factor)
    return DisparityFields(min_d, max_d, float(pipeline.delta_d) * factor)


def published_disparity(disparity: np.ndarray, fields: DisparityFields) -> np.ndarray:
    """The disparity as it goes into the message (invalid pixels at ``min_disparity - 1``)."""
    return mark_invalid(disparity, fields.min_disparity)


def evaluated_disparity(disparity: np.ndarray, fields: DisparityFields) -> np.ndarray:
    """The disparity as a receiver decodes it: NaN (a hole, scored as an error) where the message says invalid."""
    d = published_disparity(disparity, fields)
    return np.where(d >= fields.min_disparity, d, np.nan).astype(np.float32)


def node_messages(result: Any, fields: DisparityFields, calib: StereoCalibration, stamp: int, left_frame_id: str,
                  right_frame_id: str, namespace: str = "", right_view: bool = True, depth: bool = True
                  ) -> list[tuple[str, Any]]:
    """(absolute topic, rosbags message) of everything the node would publish for this result."""
    h, w = result.disparity.shape
    disp = published_disparity(result.disparity, fields)
    out: list[tuple[str, Any]] = [
        (f"{namespace}/disparity", M.disparity_message(
            disp, stamp, left_frame_id, calib, fields.max_disparity, fields.delta_d, fields.min_disparity,
            valid_window(h, w, fields.max_pixels))),
        (f"{namespace}/attention", M.image_message(np.clip(result.attention, 0.0, 1.0).astype(np.float32), stamp,
                                                   left_frame_id, "32FC1")),
    ]
    if right_view and result.disparity_right is not None:
        disp_r = published_disparity(result.disparity_right, fields)
        out.append((f"{namespace}/right/disparity", M.disparity_message(
            disp_r, stamp, right_frame_id, calib, fields.max_disparity, fields.delta_d, fields.min_disparity,
            valid_window(h, w, fields.max_pixels, view="right"))))
        if result.attention_right is not None:
            out.append((f"{namespace}/right/attention", M.image_message(
                np.clip(result.attention_right, 0.0, 1.0).astype(np.float32), stamp, right_frame_id, "32FC1")))
    if depth and calib.valid:
        out.append((f"{namespace}/depth", M.image_message(
            depth_from_disparity(disp, calib, fields.min_disparity), stamp, left_frame_id, "32FC1")))
    return out
