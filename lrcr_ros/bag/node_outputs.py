"""The messages the stereo node publishes for one frame, built offline (rosbags types) from a :class:`StereoResult`.

The values come from :func:`lrcr_ros.ros.outputs.build_outputs`, the same function the node publishes from (at
``input_scale = 1``, no points2); this module only names the topics and converts to rosbags messages.
bag_replay's test checks that a live node and this module agree field by field.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..ros.disparity_fields import StereoCalibration
from ..ros.outputs import (OUTPUT_TOPICS as NODE_TOPICS, DisparityFields, FrameIds, OutputSelection, PipelineFacts,
                           build_outputs)
from . import messages as M

# the node's image outputs (points2 is not recorded by the bag tools)
OUTPUT_TOPICS = tuple(t for t in NODE_TOPICS if t != "points2")
OUTPUT_TYPES = {t: M.DISPARITY if t.endswith("disparity") else M.IMAGE for t in OUTPUT_TOPICS}


def evaluated_disparity(disparity: np.ndarray, fields: DisparityFields) -> np.ndarray:
    """The disparity as a receiver of the node's message decodes it: NaN (a hole, scored as an error) where the
    value is non-finite or below ``min_disparity``."""
    d = np.asarray(disparity, np.float32)
    return np.where(np.isfinite(d) & (d >= fields.min_disparity), d, np.nan).astype(np.float32)


def node_messages(result: Any, facts: PipelineFacts, calib: StereoCalibration, stamp: int, frame_ids: FrameIds,
                  namespace: str = "", right_view: bool = True, depth: bool = True) -> list[tuple[str, Any]]:
    """(absolute topic, rosbags message) of everything the node would publish for this result."""
    select = OutputSelection(attention=True, right=right_view, depth=depth, points2=False)
    outputs = build_outputs(result, calib, facts, frame_ids, select)
    return [(f"{namespace}/{topic}", M.output_message(out, stamp)) for topic, out in outputs.items()]
