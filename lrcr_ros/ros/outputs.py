"""What the stereo node publishes for one :class:`StereoResult`, as numpy arrays and numbers (no message library).

:func:`build_outputs` is the one place that turns a result and a calibration into the values of every output:
the DisparityImage numbers (``f``, ``t``, ``min/max_disparity``, ``delta_d``, ``valid_window``), invalid pixels
at ``min_disparity - 1``, attention clipped to [0, 1], depth ``f t / d``, points2 without the high-attention
pixels, the frame ids (the right view keeps the right image's frame). The pipeline returns its maps at the
input size whatever its ``input_scale``. The node (rclpy) and ``bag_eval``
(rosbags) only convert these into their message types, so a live node and an offline evaluation agree field by
field. The formulas themselves live in :mod:`lrcr_ros.ros.disparity_fields`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .disparity_fields import (StereoCalibration, ValidWindow, depth_from_disparity, disparity_range, mark_invalid,
                               points_from_disparity, valid_window)

# every topic the node can publish (relative names), in the order it publishes them
OUTPUT_TOPICS = ("disparity", "attention", "right/disparity", "right/attention", "depth", "points2")


@dataclass(frozen=True)
class PipelineFacts:
    """What the outputs need to know about a pipeline: the search's levels and working scale, and ``delta_d``
    (all in the pipeline's input pixels)."""

    num_disparities: int
    scale: float
    delta_d: float

    @staticmethod
    def of(pipeline: Any, height: int, width: int) -> "PipelineFacts":
        """Read from a :class:`~lrcr_ros.pipeline.StereoPipeline` for inputs of ``height`` x ``width`` (the
        working scale can depend on the size: ``small_images``), now (``delta_d`` follows live settings)."""
        sized = pipeline.at_size(height, width)
        return PipelineFacts(int(sized.preset.num_disparities), float(sized.working_scale), float(sized.delta_d))


@dataclass(frozen=True)
class DisparityFields:
    """The DisparityImage numbers of one pipeline at one input size."""

    min_disparity: float
    max_disparity: float
    delta_d: float

    @property
    def max_pixels(self) -> int:
        """The range as whole pixels (what :func:`valid_window` is computed for)."""
        return int(np.ceil(self.max_disparity))


def disparity_fields(facts: PipelineFacts) -> DisparityFields:
    """The search range in input pixels and ``delta_d``."""
    min_d, max_d = disparity_range(facts.num_disparities, facts.scale)
    return DisparityFields(min_d, max_d, facts.delta_d)


@dataclass(frozen=True)
class OutputSelection:
    """Which optional outputs to build (``disparity`` always is; ``right/attention`` needs right and
    attention; depth and points2 also need a usable calibration)."""

    attention: bool = True
    right: bool = True
    depth: bool = True
    points2: bool = False


@dataclass(frozen=True)
class FrameIds:
    """frame_id of the left-view outputs (the left image's) and of the right-view ones (the right image's)."""

    left: str
    right: str


@dataclass(frozen=True)
class DisparityOutput:
    """A stereo_msgs/DisparityImage: 32FC1 ``disparity`` (invalid pixels already below ``min_disparity``)."""

    frame_id: str
    disparity: np.ndarray
    f: float
    t: float
    min_disparity: float
    max_disparity: float
    delta_d: float
    window: ValidWindow


@dataclass(frozen=True)
class ImageOutput:
    """A 32FC1 sensor_msgs/Image (attention in [0, 1], or depth in metres with NaN where unknown)."""

    frame_id: str
    pixels: np.ndarray


@dataclass(frozen=True)
class CloudOutput:
    """An unorganised sensor_msgs/PointCloud2: (N, 3) float32 ``xyz`` and (N,) ``intensity``."""

    frame_id: str
    xyz: np.ndarray
    intensity: np.ndarray


Output = DisparityOutput | ImageOutput | CloudOutput


def disparity_output(disparity: np.ndarray, frame_id: str, calib: StereoCalibration, fields: DisparityFields,
                     view: str = "left") -> DisparityOutput:
    """One view's DisparityImage values: invalid pixels marked, the valid window of that view."""
    h, w = disparity.shape
    return DisparityOutput(frame_id, mark_invalid(disparity, fields.min_disparity), float(calib.f), float(calib.t),
                           fields.min_disparity, fields.max_disparity, fields.delta_d,
                           valid_window(h, w, fields.max_pixels, view=view))


def attention_output(attention: np.ndarray, frame_id: str) -> ImageOutput:
    return ImageOutput(frame_id, np.clip(attention, 0.0, 1.0).astype(np.float32))


def build_outputs(result: Any, calib: StereoCalibration, facts: PipelineFacts, frame_ids: FrameIds,
                  select: OutputSelection = OutputSelection(), intensity: np.ndarray | None = None,
                  points_threshold: float = 1.0) -> dict[str, Output]:
    """Every selected output for ``result`` (a :class:`StereoResult`), keyed by relative topic, in the order the
    node publishes them.

    ``intensity``: the gray left image at the result's size, the points' intensity (needed for points2). Points
    whose attention is above ``points_threshold`` are left out. Depth and points2 need ``calib.valid``.
    """
    h, w = result.disparity.shape
    fields = disparity_fields(facts)
    disparity = disparity_output(result.disparity, frame_ids.left, calib, fields)
    attention = attention_output(result.attention, frame_ids.left)
    out: dict[str, Output] = {"disparity": disparity}
    if select.attention:
        out["attention"] = attention
    if select.right and result.disparity_right is not None:
        out["right/disparity"] = disparity_output(result.disparity_right, frame_ids.right, calib, fields,
                                                  view="right")
        if select.attention and result.attention_right is not None:
            out["right/attention"] = attention_output(result.attention_right, frame_ids.right)
    if calib.valid and select.depth:
        out["depth"] = ImageOutput(frame_ids.left,
                                   depth_from_disparity(disparity.disparity, calib, fields.min_disparity))
    if calib.valid and select.points2:
        if intensity is None or intensity.shape[:2] != (h, w):
            raise ValueError(f"points2 needs a {w}x{h} intensity image")
        xyz, idx = points_from_disparity(disparity.disparity, calib, fields.min_disparity)
        keep = attention.pixels.ravel()[idx] <= float(points_threshold)
        out["points2"] = CloudOutput(frame_ids.left, xyz[keep],
                                     np.asarray(intensity, np.float32).ravel()[idx][keep])
    return out
