"""stereo_node in its own process over real DDS: outputs equal StereoPipeline's, fields, live parameters."""
from __future__ import annotations

import numpy as np
import pytest

from ros_harness import (BASELINE, FOCAL, FRAME_LEFT, FRAME_RIGHT, Tester, assert_disparity_close,
                         assert_disparity_reply, disparity_array, gray, running_node)

DOMAIN_ID = 40
H, W = 120, 160


@pytest.fixture(scope="module")
def node(tmp_path_factory, tiny, tester):
    params = {"model": str(tiny), "threads": 1, "diagnostics_period": 0.2,
              "publish": {"attention": True, "right": True, "depth": True, "points2": True},
              "points2_attention_threshold": 0.5,
              "qos_overrides": {"/left/image_rect": {"subscription": {"reliability": "reliable"}}}}
    with running_node(tester, tmp_path_factory.mktemp("node"), params, DOMAIN_ID) as proc:
        yield proc
    assert proc.proc.returncode in (0, -15), f"stereo_node exited with {proc.proc.returncode}"


@pytest.fixture(scope="module")
def expected(pipe, pair):
    return pipe(pair[0], pair[1], channel_order="rgb")


def test_a_qos_override_in_the_params_file_reaches_one_subscription(node, tester):
    import rclpy.qos as qos

    def reliability(topic: str) -> list:
        return [i.qos_profile.reliability for i in tester.node.get_subscriptions_info_by_topic(topic)
                if i.node_name == "stereo_node"]
    assert reliability("/left/image_rect") == [qos.ReliabilityPolicy.RELIABLE]  # qos_overrides
    assert reliability("/right/image_rect") == [qos.ReliabilityPolicy.BEST_EFFORT]  # input_qos: sensor_data


def test_disparity_matches_pipeline(node, tester, pair, expected):
    stamp_ns = tester.send(pair, 100)
    msg = tester.reply_to(stamp_ns)
    assert msg.header.stamp.sec == 100 and msg.header.stamp.nanosec == 0
    assert_disparity_reply(msg, expected.disparity)
    assert msg.f == pytest.approx(FOCAL) and msg.t == pytest.approx(BASELINE)
    # tiny preset: 16 px searched at half resolution = 8 levels 0..7 -> 0..14 input pixels, sub-pixel 1/16
    assert (msg.min_disparity, msg.max_disparity, msg.delta_d) == (0.0, 14.0, 1.0 / 16.0)
    win = msg.valid_window
    assert win.x_offset >= msg.max_disparity and win.x_offset + win.width <= W and win.width > 0
    assert win.y_offset + win.height <= H and win.height > 0
    disp = disparity_array(msg)
    assert disp.std() > 0.5  # a real disparity map, not a constant

    att = disparity_array(tester.reply_to(stamp_ns, "attention"))
    assert att.shape == (H, W) and att.min() >= 0.0 and att.max() <= 1.0
    np.testing.assert_allclose(att, expected.attention, atol=1e-5)
    assert node.alive()


def test_optional_outputs_consistent_with_disparity(node, tester, pair, expected):
    # leave out the quarter of the points with the highest attention (a live parameter)
    threshold = float(np.quantile(expected.attention[expected.disparity > 0], 0.75))
    assert tester.set_parameters("/stereo_node", {"points2_attention_threshold": threshold})[0].successful
    stamp_ns = tester.send(pair, 101)
    disp = disparity_array(tester.reply_to(stamp_ns))
    att = disparity_array(tester.reply_to(stamp_ns, "attention"))

    depth = disparity_array(tester.reply_to(stamp_ns, "depth"))
    good = disp > 0
    np.testing.assert_allclose(depth[good], FOCAL * BASELINE / disp[good], rtol=1e-5)
    assert np.isnan(depth[~good]).all()

    from lrcr_ros.ros.messages import cloud_array

    cloud_msg = tester.reply_to(stamp_ns, "points2")
    assert cloud_msg.header.frame_id == FRAME_LEFT and cloud_msg.is_dense
    cloud = cloud_array(cloud_msg)
    keep = good & (att <= np.float32(threshold))
    assert 0 < keep.sum() < good.sum()  # high-attention pixels are left out
    assert cloud.shape == (keep.sum(), 4)
    v, u = np.nonzero(keep)  # row-major, the cloud's order
    z = FOCAL * BASELINE / disp[keep]
    cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
    np.testing.assert_allclose(cloud[:, 2], z, rtol=1e-5)
    np.testing.assert_allclose(cloud[:, 0], (u - cx) * z / FOCAL, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(cloud[:, 1], (v - cy) * z / FOCAL, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(cloud[:, 3], gray(pair[0])[keep], atol=1e-3)

    right = tester.reply_to(stamp_ns, "right/disparity")
    assert right.header.frame_id == FRAME_RIGHT and right.f == pytest.approx(FOCAL)
    assert_disparity_close(disparity_array(right), expected.disparity_right)
    assert right.valid_window.x_offset + right.valid_window.width <= W - right.max_disparity
    att_r = disparity_array(tester.reply_to(stamp_ns, "right/attention"))
    np.testing.assert_allclose(att_r, expected.attention_right, atol=1e-5)


def test_live_parameters_change_postprocessing(node, tester, tiny, pair):
    results = tester.set_parameters("/stereo_node", {"postprocess.median": False})
    assert results[0].successful, results[0].reason
    stamp_ns = tester.send(pair, 102)
    disp = disparity_array(tester.reply_to(stamp_ns))
    from lrcr_ros.pipeline import StereoPipeline

    pipe = StereoPipeline.from_model(str(tiny), threads=1)
    pipe.set_postprocess(median=False)
    unfiltered = pipe(pair[0], pair[1], channel_order="rgb", right_view=False).disparity
    assert_disparity_close(disp, unfiltered)
    pipe.set_postprocess(median=True)
    filtered = pipe(pair[0], pair[1], channel_order="rgb", right_view=False).disparity
    assert np.abs(filtered - unfiltered).max() > 0.5  # the switch visibly changed the output

    rejected = tester.set_parameters("/stereo_node", {"steps": 99})
    assert not rejected[0].successful
    read_only = tester.set_parameters("/stereo_node", {"model": "default"})
    assert not read_only[0].successful
    restored = tester.set_parameters("/stereo_node", {"postprocess.median": True, "steps": 3})
    assert all(r.successful for r in restored)
    stamp_ns = tester.send(pair, 103)
    assert_disparity_close(disparity_array(tester.reply_to(stamp_ns)), filtered)
    assert tester.wait_for(lambda: tester.diagnostics and tester.diagnostics[-1].get("steps") == "3", 10,
                           "steps=3 in diagnostics")
    assert node.alive()


@pytest.fixture(scope="module")
def lrcr_checkpoint(tmp_path_factory):
    from ros_harness import write_random_lrcr_checkpoint

    return write_random_lrcr_checkpoint(tmp_path_factory.mktemp("lrcr"))


def test_live_steps_reach_a_learned_model(tmp_path_factory, lrcr_checkpoint, pair):
    """With an LRCR checkpoint, `steps` set at run time changes the node's output to the pipeline's at that
    many steps (the random weights make each step's output differ slightly but deterministically)."""
    from lrcr_ros.pipeline import StereoPipeline

    domain = DOMAIN_ID + 1
    pipe = StereoPipeline.from_model(str(lrcr_checkpoint), threads=1)
    by_steps = {n: pipe(pair[0], pair[1], channel_order="rgb", right_view=False, steps=n) for n in (1, 2)}
    assert np.abs(by_steps[1].disparity - by_steps[2].disparity).max() > 1e-4
    tester = Tester(domain)
    try:
        with running_node(tester, tmp_path_factory.mktemp("lrcr_node"),
                          {"model": str(lrcr_checkpoint), "threads": 1, "diagnostics_period": 0.2}, domain):
            for sec, steps in ((200, None), (201, 1), (202, 2)):
                if steps is not None:
                    assert tester.set_parameters("/stereo_node", {"steps": steps})[0].successful
                msg = tester.reply_to(tester.send(pair, sec), timeout=60)
                assert msg.delta_d == pytest.approx(1.0 / 16.0) and msg.max_disparity == pytest.approx(30.0)
                want = by_steps[steps or 2]  # the checkpoint's own default is 2 steps
                assert_disparity_close(disparity_array(msg), want.disparity, atol=1e-5)
                att = disparity_array(tester.reply_to(msg.header.stamp.sec * 1_000_000_000, "attention"))
                np.testing.assert_allclose(att, want.attention, atol=1e-6)
    finally:
        tester.close()
