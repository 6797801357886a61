"""The stereo node's processing in this process (no DDS traffic): messages are fed to its callbacks and its
publishers are replaced by recorders. Covers input_scale, approximate sync, the bounded hand-off, camera_info
in the synchroniser and the checks of each pair's calibration."""
from __future__ import annotations

import time
from contextlib import contextmanager

import cv2
import numpy as np
import pytest
import torch

from ros_harness import (FOCAL, FRAME_LEFT, FRAME_RIGHT, assert_disparity_close, camera_infos, disparity_array,
                         distorted_view, image_msg, mosaic, stamp)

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
def node_with(context, remap: dict[str, str] | None = None, **params):
    """A StereoNode with these parameter overrides (and ``--ros-args -r`` remappings) whose disparity,
    attention and depth publishers are recorders; destroyed on exit."""
    from rclpy.parameter import Parameter

    from lrcr_ros.ros.stereo_node import StereoNode

    cli_args = ["--ros-args", *(a for k, v in (remap or {}).items() for a in ("-r", f"{k}:={v}"))]
    node = StereoNode(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
                      cli_args=cli_args)
    try:
        assert not node.ready and node.subscriptions_by_slot == {}  # nothing subscribed while loading
        node.wait_ready()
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
    from lrcr_ros.pipeline import StereoPipeline

    with node_with(context, model=str(tiny), threads=1, input_scale=0.5, **{"publish.depth": True}) as node:
        feed(node, pair, stamp(5))
        wait_idle(node)
        (msg,) = node.pub_disparity.messages
        disp = disparity_array(msg)
        assert disp.shape == (H, W)
        ref = StereoPipeline.from_model(str(tiny), threads=1, input_scale=0.5)(*pair, right_view=False)
        assert_disparity_close(disp, ref.disparity)
        # the same as running on a half-size copy and doubling (the pipeline filters at the input size, so
        # only close, not equal)
        small = [cv2.resize(img, (W // 2, H // 2), interpolation=cv2.INTER_AREA) for img in pair]
        half = StereoPipeline.from_model(str(tiny), threads=1)(*small, right_view=False).disparity
        doubled = cv2.resize(half, (W, H), interpolation=cv2.INTER_LINEAR) * 2.0
        assert abs(float(np.median(disp - doubled))) < 0.25 and np.mean(np.abs(disp - doubled) < 2.0) > 0.9
        # 8 levels at a quarter of the input resolution: 0..7 working pixels = 0..28 input pixels
        assert (msg.max_disparity, msg.delta_d, msg.f) == (28.0, 0.125, FOCAL)
        (depth,) = node.pub_depth.messages
        assert disparity_array(depth).shape == (H, W)


def test_approximate_sync_pairs_close_stamps_only(context, tiny, pair):
    with node_with(context, model=str(tiny), threads=1, approximate_sync=True, use_camera_info=False,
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


def test_camera_info_of_another_size_is_a_counted_error_for_that_pair(context, tiny, pair):
    with node_with(context, model=str(tiny), threads=1, **{"publish.depth": True}) as node:
        st = stamp(3)
        li, ri = camera_infos(st, 2 * W, 2 * H)  # full-resolution infos with half-size images
        node._received("left_info", li)
        node._received("right_info", ri)
        node._received("left_image", image_msg(pair[0], "rgb8", st, FRAME_LEFT))
        node._received("right_image", image_msg(pair[1], "rgb8", st, FRAME_RIGHT))
        wait_idle(node)
        assert node.pub_disparity.messages == []  # never a DisparityImage without its calibration
        feed(node, pair, stamp(4))  # matching infos: answered
        wait_idle(node)
        (msg,) = node.pub_disparity.messages
        assert msg.header.stamp.sec == 4 and msg.f == FOCAL
        assert [m.header.stamp.sec for m in node.pub_depth.messages] == [4]
        snap = node.stats.snapshot()
        assert snap.errors["camera_info_mismatch"] == 1
        assert f"describes a {2 * W}x{2 * H} image" in snap.last_error


def test_uncalibrated_camera_info_is_a_counted_error(context, tiny, pair):
    with node_with(context, model=str(tiny), threads=1) as node:
        st = stamp(6)
        li, ri = camera_infos(st, W, H)
        ri.p = [0.0] * 12  # what an uncalibrated driver publishes
        for slot, msg in (("left_info", li), ("right_info", ri), ("left_image", image_msg(pair[0], "rgb8", st,
                          FRAME_LEFT)), ("right_image", image_msg(pair[1], "rgb8", st, FRAME_RIGHT))):
            node._received(slot, msg)
        wait_idle(node)
        assert node.pub_disparity.messages == []
        snap = node.stats.snapshot()
        assert snap.errors["no_calibration"] == 1 and "/right/camera_info" in snap.last_error


def test_pairs_wait_for_their_camera_info_and_lost_ones_are_counted(context, tiny, pair):
    with node_with(context, model=str(tiny), threads=1, queue_size=2) as node:
        for sec in (10, 11, 12):  # images only: nothing goes out, the oldest pair falls out of the queue
            feed(node, pair, stamp(sec), with_info=False)
        wait_idle(node)
        assert node.pub_disparity.messages == []
        assert node.stats.snapshot().counters["pairs_without_camera_info"] == 1
        li, ri = camera_infos(stamp(12), W, H)  # the newest pair's camera_info comes late: it goes out with it
        node._received("left_info", li)
        node._received("right_info", ri)
        wait_idle(node)
        (msg,) = node.pub_disparity.messages
        assert msg.header.stamp.sec == 12 and msg.f == FOCAL
        assert node.stats.snapshot().counters["pairs_without_camera_info"] == 2  # 11 was older than the set


class LogRecorder:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str) -> None:
        self.warnings.append(text)

    def info(self, text: str) -> None:
        pass


def test_lost_partners_of_large_images_name_the_shared_memory_segment(context, tiny):
    big = np.zeros((480, 640, 3), np.uint8)  # 0.92 MB: over Fast DDS's 512 KB default segment
    with node_with(context, model=str(tiny), threads=1, queue_size=2) as node:
        log = LogRecorder()
        node.get_logger = lambda: log
        for sec in (20, 21, 22, 23):  # right images whose left partners were lost: they leave the queue alone
            node._received("right_image", image_msg(big, "rgb8", stamp(sec), FRAME_RIGHT))
        node._warn_lost_large_messages()
        (text,) = log.warnings
        assert text.startswith("2 input message(s) found no partner") and "0.9 MB" in text
        assert "512 KB" in text and "fastdds_large_images.xml" in text
        node._warn_lost_large_messages()  # nothing new since: no second warning
        assert len(log.warnings) == 1


def test_lost_partners_of_small_images_get_no_transport_hint(context, tiny, pair):
    with node_with(context, model=str(tiny), threads=1, queue_size=2) as node:
        log = LogRecorder()
        node.get_logger = lambda: log
        for sec in (20, 21, 22, 23):
            node._received("right_image", image_msg(pair[1], "rgb8", stamp(sec), FRAME_RIGHT))
        assert node.sync.unmatched == 2
        node._warn_lost_large_messages()
        assert log.warnings == []


def test_qos_overrides_change_one_input_and_one_output(context, tiny):
    """stereo_image_proc's convention: qos_overrides.<topic>.subscription|publisher.<policy> parameters."""
    import rclpy.qos as qos

    overrides = {"qos_overrides./left/image_rect.subscription.reliability": "reliable",
                 "qos_overrides./left/image_rect.subscription.depth": 3,
                 "qos_overrides./disparity.publisher.depth": 7}
    with node_with(context, model=str(tiny), threads=1, **overrides) as node:
        subs = node.subscriptions_by_slot
        assert subs["left_image"].qos_profile.reliability == qos.ReliabilityPolicy.RELIABLE
        assert subs["left_image"].qos_profile.depth == 3
        assert subs["right_image"].qos_profile.reliability == qos.ReliabilityPolicy.BEST_EFFORT  # input_qos
        assert node.reliable_input == {"left_image": True, "right_image": False, "left_info": False,
                                       "right_info": False}
        assert node.get_parameter("qos_overrides./disparity.publisher.depth").value == 7
        assert node.get_parameter("qos_overrides./attention.publisher.depth").value == 2  # output_qos_depth
    assert qos.qos_profile_sensor_data.reliability == qos.ReliabilityPolicy.BEST_EFFORT  # shared, untouched


def compressed_msg(pixels_rgb: np.ndarray, st, frame_id: str, fmt: str = "png", data: bytes | None = None):
    """A sensor_msgs/CompressedImage as image_transport's compressed plugin writes colour: BGR, then encoded."""
    from sensor_msgs.msg import CompressedImage

    ok, buf = cv2.imencode(f".{fmt}", np.ascontiguousarray(pixels_rgb[:, :, ::-1]))
    assert ok
    msg = CompressedImage(format=f"rgb8; {'jpeg' if fmt == 'jpg' else fmt} compressed bgr8")
    msg.header.stamp, msg.header.frame_id = st, frame_id
    msg.data = buf.tobytes() if data is None else data
    return msg


def test_compressed_transport_subscribes_the_remapped_base_plus_compressed_and_decodes(context, tiny, pair):
    from sensor_msgs.msg import CompressedImage

    from lrcr_ros.pipeline import StereoPipeline

    with node_with(context, remap={"left/image_rect": "/cam/left/image_rect_color"}, model=str(tiny), threads=1,
                   image_transport="compressed") as node:
        subs = node.subscriptions_by_slot
        assert subs["left_image"].topic_name == "/cam/left/image_rect_color/compressed"
        assert subs["right_image"].topic_name == "/right/image_rect/compressed"
        assert subs["left_image"].msg_type is CompressedImage and subs["left_info"].topic_name == "/left/camera_info"
        li, ri = camera_infos(stamp(30), W, H)
        node._received("left_info", li)
        node._received("right_info", ri)
        node._received("left_image", compressed_msg(pair[0], stamp(30), FRAME_LEFT))
        node._received("right_image", compressed_msg(pair[1], stamp(30), FRAME_RIGHT))
        wait_idle(node)
        (msg,) = node.pub_disparity.messages
        assert msg.header.frame_id == FRAME_LEFT and msg.header.stamp.sec == 30
        ref = StereoPipeline.from_model(str(tiny), threads=1)(*pair, channel_order="rgb", right_view=False)
        assert_disparity_close(disparity_array(msg), ref.disparity)  # PNG is lossless: the raw pair's result
        # bytes that are no image: one counted error naming the format, and no output
        for slot, side in (("left_info", li), ("right_info", ri)):
            side.header.stamp = stamp(31)
            node._received(slot, side)
        node._received("left_image", compressed_msg(pair[0], stamp(31), FRAME_LEFT, data=b"not an image"))
        node._received("right_image", compressed_msg(pair[1], stamp(31), FRAME_RIGHT))
        wait_idle(node)
        snap = node.stats.snapshot()
        assert len(node.pub_disparity.messages) == 1 and snap.errors["undecodable"] == 1
        assert "png" in snap.last_error and "12 bytes" in snap.last_error


def test_rectify_subscribes_image_raw_and_matches_the_rectified_pair(context, tiny, pair):
    from lrcr_ros.pipeline import StereoPipeline

    k = np.array([[150.0, 0.0, (W - 1) / 2], [0.0, 150.0, (H - 1) / 2], [0.0, 0.0, 1.0]])
    d = np.array([-0.3, 0.08, 0.0, 0.0, 0.0])
    raw = [distorted_view(img, k, d) for img in pair]
    st = stamp(40)
    infos = camera_infos(st, W, H, f=150.0)
    for info in infos:  # the pair itself is the rectified view: K = P[:, :3], R = I, this distortion
        info.k, info.d = k.ravel().tolist(), d.tolist()
        info.r = np.eye(3).ravel().tolist()
    want = StereoPipeline.from_model(str(tiny), threads=1)(*pair, channel_order="rgb", right_view=False).disparity
    inner = (slice(8, H - 8), slice(24, W - 8))

    def agreement(disparity: np.ndarray) -> float:
        return float(np.mean(np.abs(disparity[inner] - want[inner]) <= 1.0))

    results = {}
    for rectify in (True, False):
        with node_with(context, model=str(tiny), threads=1, rectify=rectify) as node:
            subs = node.subscriptions_by_slot
            topic = "/left/image_raw" if rectify else "/left/image_rect"
            assert subs["left_image"].topic_name == topic and subs["left_info"].topic_name == "/left/camera_info"
            node._received("left_info", infos[0])
            node._received("right_info", infos[1])
            node._received("left_image", image_msg(raw[0], "rgb8", st, FRAME_LEFT))
            node._received("right_image", image_msg(raw[1], "rgb8", st, FRAME_RIGHT))
            wait_idle(node)
            (msg,) = node.pub_disparity.messages
            results[rectify] = agreement(disparity_array(msg))
    assert results[True] > 0.85 and results[True] > results[False] + 0.05, results


def test_rectify_without_camera_info_is_refused_at_start(context, tiny):
    from rclpy.parameter import Parameter

    from lrcr_ros.errors import InputError
    from lrcr_ros.ros.stereo_node import StereoNode

    with pytest.raises(InputError, match="rectify:=true needs the camera_infos"):
        StereoNode(context=context, parameter_overrides=[Parameter("model", value=str(tiny)),
                                                          Parameter("rectify", value=True),
                                                          Parameter("use_camera_info", value=False)])


def test_bayer_images_are_demosaiced_before_matching(context, tiny, pair):
    """image_raw of a colour camera is a Bayer mosaic: the node demosaics it (as image_proc's debayer)."""
    from lrcr_ros.pipeline import StereoPipeline

    want = StereoPipeline.from_model(str(tiny), threads=1)(*pair, channel_order="rgb", right_view=False).disparity
    with node_with(context, model=str(tiny), threads=1) as node:
        st = stamp(50)
        li, ri = camera_infos(st, W, H)
        node._received("left_info", li)
        node._received("right_info", ri)
        for slot, img, frame in (("left_image", pair[0], FRAME_LEFT), ("right_image", pair[1], FRAME_RIGHT)):
            node._received(slot, image_msg(mosaic(img, "rggb"), "bayer_rggb8", st, frame))
        wait_idle(node)
        (msg,) = node.pub_disparity.messages
    inner = (slice(8, H - 8), slice(24, W - 8))
    assert np.mean(np.abs(disparity_array(msg)[inner] - want[inner]) <= 1.0) > 0.9
