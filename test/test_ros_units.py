"""Unit tests of the stereo node's parts: synchroniser, worker, diagnostics, parameters, messages, fields."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from lrcr_ros.cli import split_ros_args
from lrcr_ros.errors import InputError
from lrcr_ros.ros.diagnostics import NodeStats, Throttle, key_values, status_level
from lrcr_ros.ros.disparity_fields import (StereoCalibration, disparity_range, invalid_value, mark_invalid,
                                           valid_window)
from lrcr_ros.ros.image_codec import (ImageError, compressed_image_size, decode_compressed_image, decode_image,
                                     decode_image_message)
from lrcr_ros.ros.stereo_node import silence_hint
from lrcr_ros.ros.params import STATIC_PARAMS, ParamSpec, live_params
from lrcr_ros.ros.sync import StereoSynchronizer
from lrcr_ros.ros.worker import LatestWorker

from ros_harness import mosaic

S = 1_000_000_000


def stereo_sync(**kw) -> StereoSynchronizer:
    return StereoSynchronizer(("left", "right"), **kw)


def calibrated_sync(**kw) -> StereoSynchronizer:
    return StereoSynchronizer(("left", "right", "info"), **kw)


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


# -- synchroniser ----------------------------------------------------------------------------------------------
def test_exact_sync_pairs_equal_stamps_only():
    s = stereo_sync()
    assert s.add("left", 1 * S, "L1") is None
    found = s.add("right", 1 * S, "R1")
    assert {k: v.msg for k, v in found.items()} == {"left": "L1", "right": "R1"}
    assert s.add("left", 2 * S, "L2") is None
    assert s.add("right", 3 * S, "R3") is None
    found = s.add("right", 2 * S, "R2")
    assert (found["left"].msg, found["right"].msg) == ("L2", "R2")
    assert s.pending() == {"left": 0, "right": 1}  # R3 still waits for its partner
    assert s.matched == 2 and s.unmatched == 0


def test_camera_info_is_paired_by_stamp_like_the_images():
    s = calibrated_sync()
    s.add("left", 1 * S, "L1")
    assert s.add("right", 1 * S, "R1") is None  # no camera_info of that stamp yet: no set
    s.add("info", 2 * S, "I2")  # another frame's camera_info does not complete it
    assert s.pending() == {"left": 1, "right": 1, "info": 1}
    found = s.add("info", 1 * S, "I1")  # late camera_info: the waiting pair goes out with it
    assert [found[k].msg for k in ("left", "right", "info")] == ["L1", "R1", "I1"]
    s.add("left", 2 * S, "L2")
    assert s.add("right", 2 * S, "R2")["info"].msg == "I2"
    assert s.unmatched == 0 and s.missing == {"right": 0, "info": 0}


def test_pairs_lost_without_camera_info_are_counted_by_slot():
    s = calibrated_sync(queue_size=2)
    for sec in (1, 2, 3):  # three pairs, no camera_info: the oldest falls out of the queue
        s.add("left", sec * S, f"L{sec}")
        assert s.add("right", sec * S, f"R{sec}") is None
    assert s.missing == {"right": 0, "info": 1}  # L1 left the queue with its right image there, no camera_info
    s.add("left", 4 * S, "L4")  # L4 waits for its right image, which never comes
    s.add("info", 5 * S, "I5")
    s.add("right", 5 * S, "R5")
    found = s.add("left", 5 * S, "L5")
    assert found["info"].msg == "I5"
    # L2 and L3 were evicted with their right images but no camera_info; L4 (no right image, no camera_info)
    # was older than the set
    assert s.missing == {"right": 1, "info": 4}


def test_approximate_camera_info_is_the_nearest_within_tolerance():
    s = calibrated_sync(tolerance_ns=10_000_000)
    s.add("info", 1 * S - 8_000_000, "far")
    s.add("info", 1 * S + 2_000_000, "near")
    s.add("left", 1 * S, "L1")
    assert s.add("right", 1 * S + 1_000_000, "R1")["info"].msg == "near"


def test_approximate_sync_respects_tolerance():
    s = stereo_sync(tolerance_ns=10_000_000)
    s.add("left", 1 * S, "L1")
    assert s.add("right", 1 * S + 4_000_000, "R1")["right"].msg == "R1"
    s.add("left", 2 * S, "L2")
    assert s.add("right", 2 * S + 20_000_000, "R2") is None
    found = s.add("right", 2 * S - 3_000_000, "R2b")
    assert found["right"].msg == "R2b"  # the closest within tolerance


def test_newest_set_wins_and_older_messages_are_dropped():
    s = stereo_sync()
    s.add("left", 1 * S, "L1")
    s.add("left", 2 * S, "L2")
    s.add("right", 3 * S, "R3")
    found = s.add("right", 2 * S, "R2")
    assert found["left"].msg == "L2"
    assert s.unmatched == 1 and s.pending() == {"left": 0, "right": 1}
    assert s.add("right", 1 * S, "R1") is None  # a stale message makes no set


def test_queues_stay_bounded():
    s = stereo_sync(queue_size=3)
    for i in range(10):
        assert s.add("left", i * S, f"L{i}") is None
    assert s.pending()["left"] == 3 and s.unmatched == 7
    assert s.add("right", 9 * S, "R9")["left"].msg == "L9"
    assert s.add("right", 7 * S, "R7") is None  # L7 was discarded as older than the set at 9


def test_sync_rejects_bad_configuration():
    with pytest.raises(ValueError):
        StereoSynchronizer(("a",), queue_size=0)
    with pytest.raises(ValueError):
        StereoSynchronizer(("a",), tolerance_ns=-1)
    with pytest.raises(ValueError, match="pivot"):
        StereoSynchronizer(("a",), pivot="b")
    with pytest.raises(KeyError):
        stereo_sync().add("nope", 0, None)


# -- worker ----------------------------------------------------------------------------------------------------
def test_worker_keeps_only_the_newest_waiting_item():
    gate, started, done = threading.Event(), threading.Event(), []

    def process(item):
        started.set()
        gate.wait(5)
        done.append(item)

    w = LatestWorker(process, lambda item, exc: None)
    w.start()
    try:
        assert w.submit(1) is False
        assert started.wait(5)
        replaced = [w.submit(i) for i in (2, 3, 4)]
        assert replaced == [False, True, True]
        gate.set()
        deadline = time.monotonic() + 5
        while not w.idle() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert done == [1, 4]
        assert (w.submitted, w.dropped, w.processed) == (4, 2, 2)
    finally:
        w.stop()


def test_worker_survives_a_failing_item():
    errors, done = [], []

    def process(item):
        if item == "bad":
            raise RuntimeError("boom")
        done.append(item)

    w = LatestWorker(process, lambda item, exc: errors.append((item, str(exc))))
    w.start()
    try:
        for item in ("bad", "good"):
            w.submit(item)
            deadline = time.monotonic() + 5
            while not w.idle() and time.monotonic() < deadline:
                time.sleep(0.01)
        assert errors == [("bad", "boom")] and done == ["good"] and w.failed == 1
    finally:
        w.stop()
    assert not w._thread.is_alive()


# -- diagnostics -----------------------------------------------------------------------------------------------
def test_stats_latency_rate_and_errors():
    clock = FakeClock()
    stats = NodeStats(window=3, rate_window_s=2.0, clock=clock)
    for i, latency in enumerate((0.1, 0.2, 0.3, 0.4)):
        clock.t = 1.0 + 0.5 * i
        stats.count("messages_received")
        stats.output(latency)
    stats.error("size_mismatch", "left 10x10, right 12x10")
    clock.t = 3.0
    snap = stats.snapshot()
    assert snap.latency_ms_last == pytest.approx(400.0)
    assert snap.latency_ms_mean == pytest.approx(300.0)  # window of 3: 200, 300, 400
    assert snap.latency_ms_max == pytest.approx(400.0)
    assert snap.output_rate_hz == pytest.approx(4 / 2.0)  # outputs at 1.0, 1.5, 2.0, 2.5 all within 2 s of 3.0
    assert snap.errors["size_mismatch"] == 1 and snap.errors_total == 1
    assert snap.seconds_since_input == pytest.approx(0.5)
    kv = dict(key_values(snap))
    assert kv["errors.size_mismatch"] == "1" and kv["messages_received"] == "4"
    assert kv["last_error"].startswith("size_mismatch")
    assert status_level(snap, previous_errors=0, silent_after_s=5)[0] == 1
    assert kv["sync_wait_ms_last"] == "0.00" and kv["sync_last_slot"] == ""  # no set yet
    assert status_level(snap, previous_errors=1, silent_after_s=5)[0] == 0
    clock.t = 20.0
    level, message = status_level(stats.snapshot(), previous_errors=1, silent_after_s=5)
    assert level == 1 and "no input" in message


def test_stats_name_the_input_that_completed_the_last_set_and_its_wait():
    stats = NodeStats(clock=FakeClock())
    stats.synced({"left_image": 10.0, "right_image": 10.02, "left_info": 10.01, "right_info": 12.71})
    kv = dict(key_values(stats.snapshot()))
    assert kv["sync_wait_ms_last"] == "2710.00" and kv["sync_last_slot"] == "right_info"
    stats.synced({"left_image": 20.0, "right_image": 20.0})
    kv = dict(key_values(stats.snapshot()))
    assert kv["sync_wait_ms_last"] == "0.00" and kv["sync_last_slot"] in ("left_image", "right_image")


def test_throttle_counts_suppressed_calls_per_key():
    clock = FakeClock()
    th = Throttle(period_s=5.0, clock=clock)
    assert th.ready("a") == (True, 0)
    assert th.ready("b") == (True, 0)
    assert th.ready("a") == (False, 0)
    clock.t = 2.0
    assert th.ready("a") == (False, 0)
    clock.t = 5.0
    assert th.ready("a") == (True, 2)
    assert th.ready("a") == (False, 0)


# -- parameters ------------------------------------------------------------------------------------------------
def test_param_specs_check_ranges_and_choices():
    specs = {s.name: s for s in STATIC_PARAMS}
    assert specs["input_qos"].check("reliable") is None
    assert "one of" in specs["input_qos"].check("best_effort")
    assert specs["queue_size"].check(0) is not None and specs["queue_size"].check(100) is None
    assert specs["input_scale"].check(1.5) is not None
    from lrcr_ros.model.postprocess import PostProcessConfig

    pp = PostProcessConfig(median=False, lr_check=True, lr_threshold=2.0).to_dict()
    live = {s.name: s for s in live_params(4, pp)}
    assert live["steps"].default == 4 and live["steps"].live
    assert live["steps"].check(0) is None and live["steps"].check(-1) is not None  # 0: the refinement skipped
    assert specs["max_disparity"].check(512) is None and specs["max_disparity"].check(513) is not None
    assert live["postprocess.median"].default is False
    assert live["postprocess.full_res_step"].default is False and live["postprocess.full_res_step"].live
    from lrcr_ros.presets import resolve_model

    fast = {s.name: s for s in live_params(5, PostProcessConfig.from_dict(resolve_model("fast").postprocess).to_dict())}
    assert fast["postprocess.full_res_step"].default is True
    default = {s.name: s for s in live_params(4, PostProcessConfig.from_dict(
        resolve_model("default").postprocess).to_dict())}
    assert default["postprocess.weighted_median"].default is True  # at depth edges only:
    edge = default["postprocess.weighted_median_edge"]
    assert edge.default == 1.0 and edge.live
    assert fast["postprocess.weighted_median"].default is True and fast["postprocess.weighted_median_edge"].default == 1.0
    assert edge.check(-0.5) is not None and edge.check(0.0) is None  # 0: every pixel
    assert live["postprocess.lr_check"].default is True and live["postprocess.lr_threshold"].default == 2.0
    assert live["postprocess.lr_threshold"].check(0.0) is not None
    assert live["postprocess.lr_fill"].default == "background"
    assert live["postprocess.lr_fill"].check("weighted_median") is None
    assert live["postprocess.lr_fill"].check("nearest") is not None
    assert not any(s.live for s in STATIC_PARAMS)
    assert len({s.name for s in STATIC_PARAMS} | set(live)) == len(STATIC_PARAMS) + len(live)


def test_declare_turns_bad_overrides_into_input_errors():
    import rclpy
    from rclpy.parameter import Parameter

    from lrcr_ros.ros.params import declare

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=43)
    try:
        def node_with(**overrides):
            return rclpy.create_node("params_test", context=ctx, parameter_overrides=[
                Parameter(k, value=v) for k, v in overrides.items()])

        node = node_with(queue_size=7, input_qos="reliable")
        values = declare(node, STATIC_PARAMS)
        assert values["queue_size"] == 7 and values["input_qos"] == "reliable" and values["model"] == "default"
        desc = node.describe_parameter("queue_size")
        assert desc.read_only and (desc.integer_range[0].from_value, desc.integer_range[0].to_value) == (1, 100)
        node.destroy_node()
        for bad, text in (({"queue_size": 500}, "queue_size"), ({"input_scale": 1}, "input_scale"),
                          ({"input_qos": "fast"}, "one of")):
            node = node_with(**bad)
            with pytest.raises(InputError, match=text):
                declare(node, STATIC_PARAMS)
            node.destroy_node()
        node = node_with()
        declare(node, (ParamSpec("steps", 2, "x", live=True, int_range=(1, 32)),))
        assert not node.describe_parameter("steps").read_only
        node.destroy_node()
    finally:
        ctx.try_shutdown()


# -- messages and fields ---------------------------------------------------------------------------------------
def test_messages_round_trip():
    from sensor_msgs.msg import CameraInfo
    from std_msgs.msg import Header

    from lrcr_ros.ros import messages
    from lrcr_ros.ros.outputs import DisparityOutput

    header = Header(frame_id="cam")
    header.stamp.sec, header.stamp.nanosec = 5, 7
    values = np.arange(12, dtype=np.float32).reshape(3, 4) - 2.5
    img = messages.float_image(values, header)
    assert (img.encoding, img.step, img.height, img.width, img.is_bigendian) == ("32FC1", 16, 3, 4, 0)
    np.testing.assert_array_equal(messages.image_pixels(img), values)

    right = CameraInfo()
    right.p = [500.0, 0.0, 320.0, -500.0 * 0.2, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    left = CameraInfo()
    left.p = [500.0, 0.0, 318.0, 0.0, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    calib = StereoCalibration.from_infos(left, right)
    assert (calib.f, calib.t, calib.cx, calib.cx_right) == (500.0, pytest.approx(0.2), 318.0, 320.0)
    assert StereoCalibration.from_infos(left, None) == StereoCalibration(0.0, 0.0)

    msg = messages.disparity_image(DisparityOutput("cam", values, calib.f, calib.t, 0.0, 63.0, 0.0625,
                                                   valid_window(3, 4, 1, border=0)), header)
    assert (msg.f, msg.min_disparity, msg.max_disparity, msg.delta_d) == (500.0, 0.0, 63.0, 0.0625)
    assert (msg.valid_window.x_offset, msg.valid_window.width) == (1, 3)
    assert msg.header.stamp.nanosec == 7 and msg.image.header.frame_id == "cam"

    xyz = np.array([[1.0, 2.0, 3.0], [-1.0, 0.5, 9.0]], np.float32)
    cloud = messages.point_cloud(xyz, np.array([10.0, 20.0], np.float32), header)
    assert (cloud.width, cloud.height, cloud.point_step, cloud.row_step) == (2, 1, 16, 32)
    np.testing.assert_array_equal(messages.cloud_array(cloud), [[1, 2, 3, 10], [-1, 0.5, 9, 20]])
    assert messages.point_cloud(np.zeros((0, 3), np.float32), np.zeros(0, np.float32), header).width == 0


def test_image_errors_name_their_kind():
    cases = [
        (("yuv422", 2, 2, 4, 0, bytes(8)), "unsupported_encoding"),
        (("mono8", 0, 2, 2, 0, b""), "zero_size"),
        (("rgb8", 2, 2, 5, 0, bytes(12)), "step_too_small"),
        (("mono16", 2, 2, 4, 0, bytes(5)), "data_too_short"),
        (("32FC1", 1, 2, 8, 0, np.array([1.0, np.inf], np.float32).tobytes()), "non_finite"),
    ]
    for args, kind in cases:
        with pytest.raises(ImageError) as info:
            decode_image(*args)
        assert info.value.kind == kind and isinstance(info.value, InputError)


def test_compressed_images_decode_like_image_transport_writes_them():
    import cv2
    from sensor_msgs.msg import CompressedImage, Image

    rng = np.random.default_rng(0)
    bgr = rng.integers(0, 256, (6, 5, 3), dtype=np.uint8)
    depth16 = rng.integers(0, 65536, (4, 7), dtype=np.uint16)
    png = cv2.imencode(".png", bgr)[1].tobytes()
    got = decode_compressed_image("rgb8; png compressed bgr8", png)
    assert got.channel_order == "bgr" and np.array_equal(got.pixels, bgr)  # PNG: exact, stored as BGR
    got16 = decode_compressed_image("mono16; png compressed mono16", cv2.imencode(".png", depth16)[1].tobytes())
    assert got16.channel_order == "gray" and got16.pixels.dtype == np.uint16 and np.array_equal(got16.pixels, depth16)
    yy, xx = np.mgrid[0:16, 0:24]
    smooth = np.stack([xx * 10, yy * 15, xx * 5 + yy * 5], axis=2).astype(np.uint8)  # JPEG keeps smooth colour
    jpeg = decode_compressed_image("jpeg", cv2.imencode(".jpg", smooth, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes())
    assert jpeg.pixels.shape == (16, 24, 3) and np.abs(jpeg.pixels.astype(int) - smooth).mean() < 3
    for data, kind in ((b"", "zero_size"), (b"\x89PNG garbage", "undecodable")):
        with pytest.raises(ImageError) as err:
            decode_compressed_image("png", data)
        assert err.value.kind == kind
    msg = CompressedImage(format="png")
    msg.data = png
    assert np.array_equal(decode_image_message(msg).pixels, bgr)  # dispatch on the message type
    raw = Image(height=6, width=5, encoding="bgr8", step=15)
    raw.data = bgr.tobytes()
    assert np.array_equal(decode_image_message(raw).pixels, bgr)


def test_compressed_image_size_is_read_from_the_header():
    import cv2

    rng = np.random.default_rng(1)
    for shape in ((6, 5, 3), (37, 81), (480, 640, 3)):
        image = rng.integers(0, 256, shape, dtype=np.uint8)
        for ext, flags in ((".png", []), (".jpg", []), (".jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])):
            data = cv2.imencode(ext, image, flags)[1]
            assert compressed_image_size(data.tobytes()) == shape[:2], (ext, flags, shape)
            assert compressed_image_size(data) == shape[:2]  # a message's data as a numpy array
    depth16 = cv2.imencode(".png", rng.integers(0, 65536, (4, 7), dtype=np.uint16))[1].tobytes()
    assert compressed_image_size(depth16) == (4, 7)
    jpeg = cv2.imencode(".jpg", rng.integers(0, 256, (9, 11), dtype=np.uint8))[1].tobytes()
    # not PNG or JPEG, cut before the frame header, or a JPEG whose first segment is broken: unknown (decode)
    for data in (b"", b"\x89PNG garbage", b"GIF89a....", jpeg[:4], b"\xff\xd8\x00\x00", b"\xff\xd8\xff\xe0\x00\x01"):
        assert compressed_image_size(data) is None, data


def test_valid_window_views_and_disparity_range():
    left = valid_window(100, 200, 64)
    assert (left.x_offset, left.y_offset, left.width, left.height) == (69, 5, 126, 90)
    right = valid_window(100, 200, 64, view="right")
    assert (right.x_offset, right.width) == (5, 126)  # x in [5, 131): columns right of 131 lack partners
    assert valid_window(20, 30, 64, view="right").width == 0
    with pytest.raises(ValueError):
        valid_window(10, 10, 2, view="top")
    assert disparity_range(32, 0.5) == (0.0, 62.0)
    assert disparity_range(64, 1.0) == (0.0, 63.0)
    d = mark_invalid(np.array([[1.5, -0.2, np.nan, np.inf]], np.float32), 0.0)
    np.testing.assert_array_equal(d, [[1.5, invalid_value(0.0), -1.0, -1.0]])


# -- node helpers and argv -------------------------------------------------------------------------------------
def test_node_helpers():
    assert "no publisher" in silence_hint("/l", [], False)
    hint = silence_hint("/l", [("cam", "best_effort")], subscribed_reliable=True)
    assert "input_qos:=sensor_data" in hint and "cam" in hint
    assert "input_qos" not in silence_hint("/l", [("cam", "best_effort")], subscribed_reliable=False)


def test_split_ros_args():
    own, ros = split_ros_args(["--duration", "3", "--ros-args", "-p", "a:=1", "--params-file", "f.yaml", "--",
                               "--x", "--ros-args", "-r", "__node:=n"])
    assert own == ["--duration", "3", "--x"]
    assert ros == ["--ros-args", "-p", "a:=1", "--params-file", "f.yaml", "--ros-args", "-r", "__node:=n"]
    assert split_ros_args(["--help"]) == (["--help"], [])


def test_camera_info_size_must_match_the_images():
    from sensor_msgs.msg import CameraInfo

    from lrcr_ros.ros.disparity_fields import calibration_for_images, camera_info_size_problem

    p_right = [500.0, 0.0, 320.0, -100.0, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    info = CameraInfo(width=640, height=480)
    info.p = p_right
    assert camera_info_size_problem(info, 480, 640, "left") is None
    assert camera_info_size_problem(info, 240, 320, "right") == \
        "right camera_info describes a 640x480 image (640x480) but the images are 320x240"
    info.binning_x = info.binning_y = 2  # REP 104: binned images are smaller by the binning
    assert camera_info_size_problem(info, 240, 320, "left") is None
    info.roi.width, info.roi.height = 200, 100  # a region of interest, binned
    assert camera_info_size_problem(info, 50, 100, "left") is None
    assert "(640x480, roi 200x100, binning 2x2)" in camera_info_size_problem(info, 240, 320, "left")
    assert camera_info_size_problem(CameraInfo(), 10, 20, "left") is None  # no size: no claim to check
    assert camera_info_size_problem(None, 10, 20, "left") is None

    good = CameraInfo(width=640, height=480)
    good.p = p_right
    calib, problem = calibration_for_images(good, good, 480, 640)
    assert problem is None and (calib.f, calib.t) == (500.0, pytest.approx(0.2))
    calib, problem = calibration_for_images(good, good, 240, 320)
    assert not calib.valid and problem.startswith("left camera_info describes a 640x480 image")


def test_warm_up_size_is_parsed_or_refused_clearly():
    from lrcr_ros.errors import InputError
    from lrcr_ros.ros.params import parse_size

    assert parse_size("640x480") == (480, 640) and parse_size("") is None
    for bad in ("640", "640x", "axb", "8x8"):
        with pytest.raises(InputError, match="warm_up_size"):
            parse_size(bad)


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
def test_bayer_mosaics_demosaic_to_the_image_they_came_from(pattern):
    import cv2

    rng = np.random.default_rng(1)
    rgb = cv2.GaussianBlur(rng.integers(0, 256, (40, 48, 3), dtype=np.uint8), (7, 7), 2.0)
    inner = (slice(4, -4), slice(4, -4))
    errors = {}
    for other in ("rggb", "bggr", "gbrg", "grbg"):
        raw = mosaic(rgb, other)
        got = decode_image(f"bayer_{pattern}8", 40, 48, 48, 0, raw.tobytes())
        assert got.channel_order == "rgb" and got.pixels.shape == (40, 48, 3)
        errors[other] = np.abs(got.pixels[inner].astype(int) - rgb[inner].astype(int)).mean()
    assert errors[pattern] < 2.0 and min(v for k, v in errors.items() if k != pattern) > 4.0, errors
    wide = (rgb.astype(np.uint16) * 257)
    got16 = decode_image(f"bayer_{pattern}16", 40, 48, 96, 0, mosaic(wide, pattern).tobytes())
    assert got16.pixels.dtype == np.uint16
    assert np.abs(got16.pixels[inner].astype(int) - wide[inner].astype(int)).mean() < 2.0 * 257
