"""Values of the node's outputs (lrcr_ros.ros.outputs) for known results and calibrations, and the two message
converters (rclpy for the node, rosbags for bag_eval) carrying them unchanged. No model, no DDS."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from lrcr_ros.ros.disparity_fields import StereoCalibration, ValidWindow, valid_window
from lrcr_ros.ros.outputs import (CloudOutput, DisparityOutput, FrameIds, ImageOutput, OutputSelection,
                                  PipelineFacts, build_outputs, disparity_fields)

F, T = 100.0, 0.2  # fx in pixels, baseline in metres: f * t = 20
CX, CY = 20.0, 10.0
H, W = 20, 40
# the tiny test preset: 16 px searched at half resolution = 8 levels, sub-pixel read-out
TINY = PipelineFacts(num_disparities=8, scale=0.5, delta_d=1.0 / 16.0)
IDS = FrameIds("cam_left", "cam_right")
ALL = OutputSelection(attention=True, right=True, depth=True, points2=True)


def calibration(cx_right: float = CX) -> StereoCalibration:
    p_left = [F, 0.0, CX, 0.0, 0.0, F, CY, 0.0, 0.0, 0.0, 1.0, 0.0]
    p_right = [F, 0.0, cx_right, -F * T, 0.0, F, CY, 0.0, 0.0, 0.0, 1.0, 0.0]
    return StereoCalibration.from_projections(p_left, p_right)


def result(h: int = H, w: int = W, right: bool = True) -> SimpleNamespace:
    """A StereoResult stand-in: disparity 10 with a few invalid pixels, attention rising along the rows."""
    disp = np.full((h, w), 10.0, np.float32)
    disp[0, 0], disp[0, 1], disp[0, 2], disp[0, 3] = np.nan, -0.5, np.inf, 0.0
    disp[1, :] = 4.0
    attention = np.repeat(np.linspace(-0.2, 1.2, h, dtype=np.float32)[:, None], w, axis=1)
    return SimpleNamespace(disparity=disp, attention=attention,
                           disparity_right=disp * 0.5 if right else None,
                           attention_right=(1.0 - attention) if right else None)


def test_disparity_fields_at_the_working_scale():
    fields = disparity_fields(TINY)
    assert (fields.min_disparity, fields.max_disparity, fields.delta_d, fields.max_pixels) == (0.0, 14.0, 0.0625, 14)
    # a quarter of the input resolution (scale 0.5, input_scale 0.5): 8 levels are 0..28 input pixels
    quarter = disparity_fields(PipelineFacts(num_disparities=8, scale=0.25, delta_d=0.125))
    assert (quarter.max_disparity, quarter.delta_d, quarter.max_pixels) == (28.0, 0.125, 28)
    odd = disparity_fields(PipelineFacts(num_disparities=5, scale=0.3, delta_d=1.0))
    assert odd.max_disparity == pytest.approx(4 / 0.3) and odd.max_pixels == 14


def test_pipeline_facts_of_a_pipeline_at_an_input_size():
    sized = {}

    def at_size(height: int, width: int) -> SimpleNamespace:
        sized["size"] = (height, width)
        return SimpleNamespace(preset=SimpleNamespace(num_disparities=8, scale=1.0), working_scale=0.5,
                               delta_d=0.0625)

    assert PipelineFacts.of(SimpleNamespace(at_size=at_size), 20, 40) == TINY
    assert sized["size"] == (20, 40)


def test_disparity_image_numbers_for_a_known_calibration():
    out = build_outputs(result(), calibration(), TINY, IDS, ALL, intensity=np.zeros((H, W), np.float32))
    assert list(out) == ["disparity", "attention", "right/disparity", "right/attention", "depth", "points2"]
    d = out["disparity"]
    assert isinstance(d, DisparityOutput) and d.frame_id == "cam_left"
    assert (d.f, d.t, d.min_disparity, d.max_disparity, d.delta_d) == (F, pytest.approx(T), 0.0, 14.0, 0.0625)
    # 14 px range + 5 px border on the left, 5 px border elsewhere
    assert d.window == ValidWindow(x_offset=19, y_offset=5, width=16, height=10)
    assert d.disparity.dtype == np.float32 and d.disparity.shape == (H, W)
    # NaN, negative and inf become min_disparity - 1 = -1 (never NaN); 0 is a valid disparity
    np.testing.assert_array_equal(d.disparity[0, :5], [-1.0, -1.0, -1.0, 0.0, 10.0])
    assert not np.isnan(d.disparity).any()
    np.testing.assert_array_equal(d.disparity[2:], 10.0)

    r = out["right/disparity"]
    assert r.frame_id == "cam_right" and (r.f, r.max_disparity) == (F, 14.0)
    assert r.window == valid_window(H, W, 14, view="right") == ValidWindow(5, 5, 16, 10)
    np.testing.assert_array_equal(r.disparity[2:], 5.0)
    assert out["right/attention"].frame_id == "cam_right"


def test_attention_is_clipped_to_unit_range():
    res = result()
    out = build_outputs(res, calibration(), TINY, IDS)
    att = out["attention"]
    assert isinstance(att, ImageOutput) and att.frame_id == "cam_left" and att.pixels.dtype == np.float32
    np.testing.assert_array_equal(att.pixels, np.clip(res.attention, 0.0, 1.0))
    assert att.pixels.min() == 0.0 and att.pixels.max() == 1.0
    np.testing.assert_array_equal(out["right/attention"].pixels, np.clip(1.0 - res.attention, 0.0, 1.0))


def test_depth_is_f_t_over_d():
    out = build_outputs(result(), calibration(), TINY, IDS)
    depth = out["depth"].pixels
    assert out["depth"].frame_id == "cam_left"
    assert depth[5, 5] == pytest.approx(F * T / 10.0) and depth[1, 7] == pytest.approx(F * T / 4.0)
    assert np.isnan(depth[0, :4]).all()  # invalid pixels and d = 0 have no depth
    # a principal-point offset cx - cx' is taken off the disparity (Middlebury's doffs)
    shifted = build_outputs(result(), calibration(cx_right=CX + 2.0), TINY, IDS)["depth"].pixels
    assert shifted[5, 5] == pytest.approx(F * T / 12.0)


def test_points_leave_out_high_attention_and_invalid_pixels():
    res = result()
    gray = np.arange(H * W, dtype=np.float32).reshape(H, W)
    threshold = float(np.clip(res.attention[9, 0], 0.0, 1.0))  # about 0.46; a pixel at the threshold is kept
    out = build_outputs(res, calibration(), TINY, IDS, ALL, intensity=gray, points_threshold=threshold)
    cloud = out["points2"]
    assert isinstance(cloud, CloudOutput) and cloud.frame_id == "cam_left"
    disp = out["disparity"].disparity
    keep = (disp > 0) & (np.clip(res.attention, 0, 1) <= np.float32(threshold))
    assert 0 < keep.sum() < (disp > 0).sum()  # some valid pixels were left out for their attention
    assert keep[9].all() and not keep[10].any()
    assert cloud.xyz.shape == (keep.sum(), 3) and cloud.intensity.shape == (keep.sum(),)
    v, u = np.nonzero(keep)  # row-major, the cloud's order
    z = F * T / disp[keep]
    np.testing.assert_allclose(cloud.xyz[:, 2], z, rtol=1e-6)
    np.testing.assert_allclose(cloud.xyz[:, 0], (u - CX) * z / F, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(cloud.xyz[:, 1], (v - CY) * z / F, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(cloud.intensity, gray[keep])
    everything = build_outputs(res, calibration(), TINY, IDS, ALL, intensity=gray, points_threshold=1.0)
    assert everything["points2"].xyz.shape[0] == (disp > 0).sum()


def test_selection_and_calibration_decide_what_is_built():
    res = result()
    only = build_outputs(res, calibration(), TINY, IDS,
                         OutputSelection(attention=False, right=True, depth=False, points2=False))
    assert list(only) == ["disparity", "right/disparity"]  # no right/attention without attention
    no_right = build_outputs(result(right=False), calibration(), TINY, IDS, ALL,
                             intensity=np.zeros((H, W), np.float32))
    assert "right/disparity" not in no_right and "right/attention" not in no_right
    uncalibrated = build_outputs(res, StereoCalibration.from_projections(None, None), TINY, IDS, ALL)
    assert list(uncalibrated) == ["disparity", "attention", "right/disparity", "right/attention"]
    assert (uncalibrated["disparity"].f, uncalibrated["disparity"].t) == (0.0, 0.0)
    with pytest.raises(ValueError, match="intensity"):
        build_outputs(res, calibration(), TINY, IDS, ALL)


# -- the two converters carry the values unchanged -------------------------------------------------------------
def test_rclpy_and_rosbags_messages_carry_the_same_fields():
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header

    from lrcr_ros.bag import messages as M
    from lrcr_ros.ros import messages

    stamp_ns = 1_700_000_000_250_000_000
    stamped = Header(frame_id="ignored")
    stamped.stamp.sec, stamped.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    out = build_outputs(result(), calibration(), TINY, IDS)
    assert "points2" not in out
    for topic, value in out.items():
        node_msg = messages.output_message(value, stamped)
        bag_msg = M.output_message(value, stamp_ns)
        assert node_msg.header.frame_id == value.frame_id and M.stamp_ns(bag_msg.header) == stamp_ns
        # rclpy leaves arbitrary bytes in CDR alignment padding: compare after a rosbags round trip
        from_node = M.deserialize(serialize_message(node_msg), bag_msg.__msgtype__)
        assert M.serialize(from_node) == M.serialize(bag_msg), topic
    disparity, valid = M.decode_disparity_message(M.output_message(out["disparity"], stamp_ns))
    assert valid.sum() == H * W - 3 and np.isnan(disparity[0, :3]).all()


def test_bag_node_messages_and_evaluated_disparity():
    from lrcr_ros.bag import messages as M
    from lrcr_ros.bag.node_outputs import OUTPUT_TOPICS, OUTPUT_TYPES, evaluated_disparity, node_messages

    assert OUTPUT_TOPICS == ("disparity", "attention", "right/disparity", "right/attention", "depth")
    assert [OUTPUT_TYPES[t] for t in OUTPUT_TOPICS] == [M.DISPARITY, M.IMAGE, M.DISPARITY, M.IMAGE, M.IMAGE]
    res = result()
    msgs = dict(node_messages(res, TINY, calibration(), 5, IDS, namespace="/ns", depth=False))
    assert list(msgs) == ["/ns/disparity", "/ns/attention", "/ns/right/disparity", "/ns/right/attention"]
    assert msgs["/ns/right/disparity"].header.frame_id == "cam_right"
    decoded, _ = M.decode_disparity_message(msgs["/ns/disparity"])
    np.testing.assert_array_equal(evaluated_disparity(res.disparity, disparity_fields(TINY)), decoded)
    assert list(dict(node_messages(res, TINY, calibration(), 5, IDS, right_view=False))) == [
        "/disparity", "/attention", "/depth"]
