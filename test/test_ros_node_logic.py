"""The stereo node's processing in this process (no DDS traffic): messages are fed to its callbacks and its
publishers are replaced by recorders. Covers input_scale, approximate sync and the bounded hand-off."""
from __future__ import annotations

import time
from contextlib import contextmanager

import cv2
import pytest
import torch

from ros_harness import (FOCAL, FRAME_LEFT, FRAME_RIGHT, assert_disparity_close, camera_infos, disparity_array,
                         image_msg, stamp)

DOMAIN_ID = 48
H, W = 96, 128


class Recorder:
    def __init__(self, topic: str) -> None:
        self.topic_name = topic
        self.messages: list = []

    def publish(self, msg) -> None:
        self.messages.append(msg)


@pytest.fixture(scope="module")
def context():
    import rclpy

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    ctx.try_shutdown()


@contextmanager
def node_with(context, **params):
    """A StereoNode with these parameter overrides whose disparity, attention and depth publishers are
    recorders; destroyed on exit."""
    from rclpy.parameter import Parameter

    from lrcr_ros.ros.node import _build_node_class

    node = _build_node_class()(context=context, parameter_overrides=[Parameter(k, value=v)
                                                                    for k, v in params.items()])
    try:
        for name in ("pub_disparity", "pub_attention", "pub_depth"):
            if getattr(node, name) is not None:
                setattr(node, name, Recorder(name))
        yield node
    finally:
        node.destroy_node()


def wait_idle(node, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not node.worker.idle():
        assert time.monotonic() < deadline, "worker still busy"
        time.sleep(0.01)


def feed(node, pair, st, with_info=True, right_stamp=None):
    if with_info:
        li, ri = camera_infos(st, W, H)
        node._received("left_info", li)
        node._received("right_info", ri)
    node._received("left_image", image_msg(pair[0], "rgb8", st, FRAME_LEFT))
    node._received("right_image", image_msg(pair[1], "rgb8", right_stamp or st, FRAME_RIGHT))


def test_input_scale_downscales_inference_and_restores_the_size(context, tiny, pair):
    torch.set_num_threads(1)
    from lrcr_ros.pipeline import StereoPipeline, to_gray

    with node_with(context, model=str(tiny), threads=1, input_scale=0.5, **{"publish.depth": True}) as node:
        feed(node, pair, stamp(5))
        wait_idle(node)
        (msg,) = node.pub_disparity.messages
        disp = disparity_array(msg)
        assert disp.shape == (H, W)
        small = [cv2.resize(to_gray(img, "rgb"), (W // 2, H // 2), interpolation=cv2.INTER_AREA) for img in pair]
        ref = StereoPipeline.from_model(str(tiny), threads=1)(*small, channel_order="gray", right_view=False)
        want = cv2.resize(ref.disparity, (W, H), interpolation=cv2.INTER_LINEAR) * 2.0
        assert_disparity_close(disp, want, atol=1e-3)
        # 8 levels at a quarter of the input resolution: 0..7 working pixels = 0..28 input pixels
        assert (msg.max_disparity, msg.delta_d, msg.f) == (28.0, 0.125, FOCAL)
        (depth,) = node.pub_depth.messages
        assert disparity_array(depth).shape == (H, W)


def test_approximate_sync_pairs_close_stamps_only(context, tiny, pair):
    with node_with(context, model=str(tiny), threads=1, approximate_sync=True,
                   approximate_sync_tolerance_seconds=0.01) as node:
        feed(node, pair, stamp(7, 0), with_info=False, right_stamp=stamp(7, 4_000_000))  # 4 ms apart: a set
        wait_idle(node)
        feed(node, pair, stamp(8, 0), with_info=False, right_stamp=stamp(8, 30_000_000))  # 30 ms: no set
        wait_idle(node)
        assert [m.header.stamp.sec for m in node.pub_disparity.messages] == [7]
        assert node.pub_disparity.messages[0].header.frame_id == FRAME_LEFT
        assert (node.pub_disparity.messages[0].f, node.pub_disparity.messages[0].t) == (0.0, 0.0)


def test_exact_sync_and_bounded_hand_off(context, tiny, pair):
    with node_with(context, model=str(tiny), threads=1, queue_size=2) as node:
        feed(node, pair, stamp(1, 0), right_stamp=stamp(1, 1))  # 1 ns apart: no exact set
        # a burst: sets arrive faster than the worker runs; only the one in progress and the newest survive
        for sec in range(10, 20):
            feed(node, pair, stamp(sec))
        wait_idle(node)
        published = [m.header.stamp.sec for m in node.pub_disparity.messages]
        assert published[-1] == 19 and published == sorted(published) and 1 not in published
        assert node.worker.dropped == 10 - len(published)
        assert len(published) <= 3
        assert max(node.sync.pending().values()) <= 2


def test_camera_info_of_another_size_publishes_disparity_without_calibration(context, tiny, pair):
    with node_with(context, model=str(tiny), threads=1, **{"publish.depth": True}) as node:
        st = stamp(3)
        li, ri = camera_infos(st, 2 * W, 2 * H)  # full-resolution infos with half-size images
        node._received("left_info", li)
        node._received("right_info", ri)
        node._received("left_image", image_msg(pair[0], "rgb8", st, FRAME_LEFT))
        node._received("right_image", image_msg(pair[1], "rgb8", st, FRAME_RIGHT))
        wait_idle(node)
        feed(node, pair, stamp(4))  # matching infos: calibrated again
        wait_idle(node)
        first, second = node.pub_disparity.messages
        assert (first.f, first.t) == (0.0, 0.0) and disparity_array(first).shape == (H, W)
        assert second.f == FOCAL
        assert [m.header.stamp.sec for m in node.pub_depth.messages] == [4]
        snap = node.stats.snapshot()
        assert snap.errors["camera_info_mismatch"] == 1
        assert f"describes a {2 * W}x{2 * H} image" in snap.last_error
