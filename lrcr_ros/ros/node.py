"""``stereo_node``: learned stereo disparity and LRCR attention as a ROS 2 node over :class:`StereoPipeline`.

Topics (relative, remappable) follow stereo_image_proc: ``left/image_rect``, ``right/image_rect``,
``left/camera_info``, ``right/camera_info`` in; ``disparity`` (stereo_msgs/DisparityImage), ``attention`` and
optionally ``right/disparity``, ``right/attention``, ``depth``, ``points2`` out; ``/diagnostics``.

Callbacks only synchronise and hand the newest set to one worker thread (:class:`LatestWorker`); the worker
decodes, runs the pipeline and publishes. Bad inputs are logged (throttled), counted, and skipped.

Run: ``python -m lrcr_ros stereo_node --ros-args --params-file config/stereo_node.yaml`` or
``ros2 run lrcr_ros stereo_node --ros-args ...``.
"""
from __future__ import annotations

import argparse
import re
import threading
import time
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from ..errors import InputError

NODE_NAME = "stereo_node"
INPUT_TOPICS = {"left_image": "left/image_rect", "right_image": "right/image_rect",
                "left_info": "left/camera_info", "right_info": "right/camera_info"}


@dataclass
class StereoSet:
    """One synchronised input set; ``synced_at`` is when it completed (monotonic seconds)."""

    left: Any
    right: Any
    left_info: Any | None
    right_info: Any | None
    synced_at: float


def scaled_size(height: int, width: int, scale: float) -> tuple[int, int]:
    """(h, w) of an image downscaled by ``scale`` (at least 12 pixels a side, the pipeline's minimum)."""
    return max(12, round(height * scale)), max(12, round(width * scale))


def silence_hint(topic: str, publishers: list[tuple[str, str]], subscribed_reliable: bool) -> str:
    """Why ``topic`` may be silent, from its publishers' (node name, reliability) pairs."""
    if not publishers:
        return (f"no publisher on {topic}: check the node's namespace and remappings "
                "(e.g. -r left/image_rect:=/camera/left/image_rect)")
    best_effort = [n for n, rel in publishers if rel == "best_effort"]
    if subscribed_reliable and best_effort:
        return (f"{len(best_effort)} publisher(s) on {topic} offer best-effort QoS ({', '.join(best_effort)}) "
                "but this node subscribes reliable: set input_qos:=sensor_data")
    return (f"{len(publishers)} publisher(s) on {topic} ({', '.join(n for n, _ in publishers)}) but no "
            "messages: is the driver running, and are its QoS settings compatible?")


def _build_node_class():
    """The rclpy node class (built lazily so ``--help`` does not import rclpy or torch)."""
    import rclpy.qos as qos
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.node import Node
    from sensor_msgs.msg import CameraInfo, Image, PointCloud2
    from stereo_msgs.msg import DisparityImage

    from ..pipeline import StereoPipeline, to_gray
    from . import messages
    from .diagnostics import NodeStats, Throttle, diagnostic_array, status_level
    from .disparity_fields import calibration_for_images
    from .image_codec import ImageError, decode_image_message
    from .outputs import FrameIds, OutputSelection, PipelineFacts, build_outputs
    from .params import STATIC_PARAMS, declare, live_params
    from .sync import StereoSynchronizer, stamp_to_ns
    from .worker import LatestWorker

    class StereoNode(Node):
        """The stereo node; parameters in :mod:`lrcr_ros.ros.params`."""

        def __init__(self, **node_kwargs: Any) -> None:
            super().__init__(NODE_NAME, **node_kwargs)
            log = self.get_logger()
            self.cfg = declare(self, STATIC_PARAMS)
            cfg = self.cfg
            self.pipeline = StereoPipeline.from_model(
                cfg["model"], device=cfg["device"], max_disparity=cfg["max_disparity"] or None,
                threads=cfg["threads"] or None)
            self.live_specs = {s.name: s for s in live_params(self.pipeline.steps,
                                                              self.pipeline.postprocess.to_dict())}
            self.live = declare(self, tuple(self.live_specs.values()))
            self._live_lock = threading.Lock()
            self._live_dirty = True
            self.add_on_set_parameters_callback(self._check_parameters)
            self.add_post_set_parameters_callback(self._parameters_changed)

            self.stats = NodeStats()
            self.throttle = Throttle(period_s=5.0)
            self._silence_throttle = Throttle(period_s=float(cfg["silent_input_timeout"]))
            self._warned: set[str] = set()
            self._previous_errors = 0
            self._started = time.monotonic()
            self._last_message: dict[str, float] = {}
            self._last_set_time: float | None = None

            out_qos = qos.QoSProfile(depth=int(cfg["output_qos_depth"]),
                                     reliability=qos.ReliabilityPolicy.RELIABLE,
                                     history=qos.HistoryPolicy.KEEP_LAST)
            self.pub_disparity = self.create_publisher(DisparityImage, "disparity", out_qos)
            self.pub_attention = (self.create_publisher(Image, "attention", out_qos)
                                  if cfg["publish.attention"] else None)
            self.pub_right_disparity = (self.create_publisher(DisparityImage, "right/disparity", out_qos)
                                        if cfg["publish.right"] else None)
            self.pub_right_attention = (self.create_publisher(Image, "right/attention", out_qos)
                                        if cfg["publish.right"] and cfg["publish.attention"] else None)
            self.pub_depth = self.create_publisher(Image, "depth", out_qos) if cfg["publish.depth"] else None
            self.pub_points = (self.create_publisher(PointCloud2, "points2", out_qos)
                               if cfg["publish.points2"] else None)
            self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)

            tolerance = float(cfg["approximate_sync_tolerance_seconds"]) if cfg["approximate_sync"] else 0.0
            self.sync = StereoSynchronizer(required=("left_image", "right_image"),
                                           optional=("left_info", "right_info"),
                                           queue_size=int(cfg["queue_size"]),
                                           tolerance_ns=int(round(tolerance * 1e9)))
            self.worker: LatestWorker[StereoSet] = LatestWorker(self._process, self._failed)

            self.reliable_inputs = cfg["input_qos"] == "reliable"
            in_qos = (qos.QoSProfile(depth=int(cfg["queue_size"]), reliability=qos.ReliabilityPolicy.RELIABLE,
                                     history=qos.HistoryPolicy.KEEP_LAST)
                      if self.reliable_inputs else qos.qos_profile_sensor_data)
            self.subscriptions_by_slot = {}
            for slot, topic in INPUT_TOPICS.items():
                msg_type = Image if slot.endswith("image") else CameraInfo
                events = SubscriptionEventCallbacks(
                    incompatible_qos=lambda status, slot=slot: self._incompatible_qos(slot, status))
                self.subscriptions_by_slot[slot] = self.create_subscription(
                    msg_type, topic, lambda msg, slot=slot: self._received(slot, msg), in_qos,
                    event_callbacks=events)

            self.create_timer(float(cfg["diagnostics_period"]), self._publish_diagnostics)
            self.create_timer(1.0, self._check_silence)
            self.worker.start()
            p = self.pipeline
            log.info(f"ready: model {p.name!r} ({'LRCR' if p.is_learned else 'WTA'}, max disparity "
                     f"{p.max_disparity}, steps {p.steps}) on {cfg['device']}; inputs "
                     f"{', '.join(s.topic_name for s in self.subscriptions_by_slot.values())} "
                     f"({cfg['input_qos']} QoS, {'approximate' if cfg['approximate_sync'] else 'exact'} sync); "
                     f"output {self.pub_disparity.topic_name}")

        # -- parameters -------------------------------------------------------------------------------------
        def _check_parameters(self, params: list) -> SetParametersResult:
            for param in params:
                spec = self.live_specs.get(param.name)
                if spec is None:
                    continue  # static ones are read-only (rclpy refuses them); others are not ours
                problem = spec.check(param.value)
                if problem:
                    return SetParametersResult(successful=False, reason=problem)
            return SetParametersResult(successful=True)

        def _parameters_changed(self, params: list) -> None:
            changed = {p.name: p.value for p in params if p.name in self.live_specs}
            if changed:
                with self._live_lock:
                    self.live.update(changed)
                    self._live_dirty = True
                self.get_logger().info("live parameters changed: "
                                       + ", ".join(f"{k}={v}" for k, v in sorted(changed.items())))

        def _apply_live_settings(self) -> dict[str, Any]:
            """In the worker thread, before a pair: push changed steps / post-processing into the pipeline."""
            with self._live_lock:
                live, dirty, self._live_dirty = dict(self.live), self._live_dirty, False
            if dirty:
                self.pipeline.set_steps(int(live["steps"]))
                self.pipeline.set_postprocess(subpixel=bool(live["postprocess.subpixel"]),
                                              lr_check=bool(live["postprocess.lr_check"]),
                                              lr_threshold=float(live["postprocess.lr_threshold"]),
                                              lr_fill=str(live["postprocess.lr_fill"]),
                                              median=bool(live["postprocess.median"]),
                                              bilateral=bool(live["postprocess.bilateral"]),
                                              weighted_median=bool(live["postprocess.weighted_median"]))
            return live

        # -- inputs -----------------------------------------------------------------------------------------
        def _received(self, slot: str, msg: Any) -> None:
            now = time.monotonic()
            self._last_message[slot] = now
            self.stats.count("messages_received")
            found = self.sync.add(slot, stamp_to_ns(msg.header.stamp), msg, now)
            if found is not None:
                self._last_set_time = now
                self.worker.submit(StereoSet(found["left_image"].msg, found["right_image"].msg,
                                             found["left_info"].msg if "left_info" in found else None,
                                             found["right_info"].msg if "right_info" in found else None, now))

        def _incompatible_qos(self, slot: str, status: Any) -> None:
            topic = self.subscriptions_by_slot[slot].topic_name if slot in self.subscriptions_by_slot else slot
            policy = str(status.last_policy_kind).rsplit("_POLICY_", 1)[-1].lower()
            self.get_logger().error(
                f"a publisher on {topic} offers QoS incompatible with this node's {self.cfg['input_qos']} "
                f"subscription ({policy}), so none of its messages arrive; "
                + ("set input_qos:=sensor_data" if self.reliable_inputs else "check the publisher's QoS"))

        def _check_silence(self) -> None:
            """Warn (throttled) about input topics that have been silent, with a hint why."""
            now = time.monotonic()
            limit = float(self.cfg["silent_input_timeout"])
            for slot, sub in self.subscriptions_by_slot.items():
                last = self._last_message.get(slot, self._started)
                if now - last < limit or (slot.endswith("info") and slot not in self._last_message):
                    continue  # camera_info is optional: only a stream that stopped is reported
                if not self._silence_throttle.ready(slot)[0]:
                    continue
                pubs = [(i.node_name, "best_effort" if i.qos_profile.reliability
                         == qos.ReliabilityPolicy.BEST_EFFORT else "reliable")
                        for i in self.get_publishers_info_by_topic(sub.topic_name)]
                self.get_logger().warning(f"no message on {sub.topic_name} for {now - last:.0f} s: "
                                          + silence_hint(sub.topic_name, pubs, self.reliable_inputs))
            images = [self._last_message.get(s) for s in ("left_image", "right_image")]
            if all(t is not None and now - t < limit for t in images) and \
                    now - (self._last_set_time or self._started) > limit and self.throttle.ready("unmatched")[0]:
                pending = self.sync.pending()
                self.get_logger().warning(
                    f"images arrive but no synchronised set for {limit:.0f} s (waiting per input: {pending}); "
                    "left/right (and camera_info) stamps must be equal, or set approximate_sync:=true")

        # -- worker -----------------------------------------------------------------------------------------
        def _bad_input(self, kind: str, message: str) -> None:
            self.stats.error(kind, message)
            ready, suppressed = self.throttle.ready(kind)
            if ready:
                more = f" ({suppressed} more like it suppressed)" if suppressed else ""
                self.get_logger().warning(f"skipping a stereo pair: {message}{more}")

        def _warn_once(self, key: str, message: str) -> None:
            if key not in self._warned:
                self._warned.add(key)
                self.get_logger().warning(message)

        def _failed(self, pair: StereoSet, exc: BaseException) -> None:
            self._bad_input("inference", f"inference failed: {type(exc).__name__}: {exc}")

        def _process(self, pair: StereoSet) -> None:
            live = self._apply_live_settings()
            topics = {s: sub.topic_name for s, sub in self.subscriptions_by_slot.items()}
            decoded = {}
            for side, msg in (("left", pair.left), ("right", pair.right)):
                try:
                    decoded[side] = decode_image_message(msg)
                except ImageError as exc:
                    self._bad_input(exc.kind, f"{side} image on {topics[side + '_image']}: {exc}")
                    return
            left, right = decoded["left"].pixels, decoded["right"].pixels
            if left.shape[:2] != right.shape[:2]:
                self._bad_input("size_mismatch", f"left image is {left.shape[1]}x{left.shape[0]} but right is "
                                f"{right.shape[1]}x{right.shape[0]}")
                return
            h, w = left.shape[:2]
            gray_l = to_gray(left, decoded["left"].channel_order)
            gray_r = to_gray(right, decoded["right"].channel_order)
            scale = float(self.cfg["input_scale"])
            work_l, work_r = gray_l, gray_r
            if scale != 1.0:
                sh, sw = scaled_size(h, w, scale)
                work_l = cv2.resize(gray_l, (sw, sh), interpolation=cv2.INTER_AREA)
                work_r = cv2.resize(gray_r, (sw, sh), interpolation=cv2.INTER_AREA)
            want_right = self.pub_right_disparity is not None
            try:
                result = self.pipeline(work_l, work_r, channel_order="gray", right_view=want_right)
            except InputError as exc:
                self._bad_input("invalid_image", str(exc))
                return
            self._publish(pair, result, gray_l, h, w, live)

        def _output_publishers(self) -> dict[str, Any]:
            """Output topic -> its publisher (None where that output is switched off)."""
            return {"disparity": self.pub_disparity, "attention": self.pub_attention,
                    "right/disparity": self.pub_right_disparity, "right/attention": self.pub_right_attention,
                    "depth": self.pub_depth, "points2": self.pub_points}

        def _publish(self, pair: StereoSet, result: Any, gray_left: np.ndarray, h: int, w: int,
                     live: dict[str, Any]) -> None:
            calib, problem = calibration_for_images(pair.left_info, pair.right_info, h, w)
            if problem:
                self.stats.error("camera_info_mismatch", problem)
                self._warn_once("camera_info_mismatch", f"{problem}: publishing disparity with f = t = 0 and no "
                                "depth / points2 until they match (resized images need a matching camera_info)")
            elif not calib.valid:
                self._warn_once("no_camera_info", "no usable camera_info (right P matrix) with the images: "
                                "publishing disparity with f = t = 0; depth and points2 need camera_info")
            publishers = self._output_publishers()
            select = OutputSelection(attention=publishers["attention"] is not None,
                                     right=publishers["right/disparity"] is not None,
                                     depth=publishers["depth"] is not None,
                                     points2=publishers["points2"] is not None)
            outputs = build_outputs(result, calib, PipelineFacts.of(self.pipeline),
                                    FrameIds(pair.left.header.frame_id, pair.right.header.frame_id), select,
                                    size=(h, w), intensity=gray_left,
                                    points_threshold=float(live["points2_attention_threshold"]))
            for topic, out in outputs.items():
                publishers[topic].publish(messages.output_message(out, pair.left.header))
            self.stats.count("pairs_published")
            self.stats.output(time.monotonic() - pair.synced_at)

        # -- diagnostics ------------------------------------------------------------------------------------
        def _publish_diagnostics(self) -> None:
            snap = self.stats.snapshot()
            snap.counters.update(pairs_synchronised=self.sync.matched, messages_unmatched=self.sync.unmatched,
                                 pairs_dropped=self.worker.dropped)
            snap.extra.update(model=self.pipeline.name, device=str(self.cfg["device"]),
                              steps=str(self.pipeline.steps), input_qos=str(self.cfg["input_qos"]),
                              sync="approximate" if self.cfg["approximate_sync"] else "exact")
            level, message = status_level(snap, self._previous_errors, float(self.cfg["silent_input_timeout"]))
            self._previous_errors = snap.errors_total
            self.pub_diagnostics.publish(diagnostic_array(
                snap, f"lrcr_ros: {self.get_fully_qualified_name()}", f"lrcr_ros/{self.cfg['device']}",
                self.get_clock().now().to_msg(), level, message))

        def destroy_node(self) -> None:
            self.worker.stop()
            super().destroy_node()

    return StereoNode


def _rcl_message(exc: BaseException) -> str:
    """An rcl error without its C source locations (", at /project/src/...c:123")."""
    return re.sub(r",? at /\S+?:\d+", "", str(exc)).strip()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = ("The ROS 2 stereo node: disparity (stereo_msgs/DisparityImage) and LRCR attention from "
                          "rectified stereo images. Configure it with ROS parameters: --ros-args --params-file "
                          "config/stereo_node.yaml -p model:=fast -r left/image_rect:=/cam/left/image_rect")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="exit after this many seconds (0: run until Ctrl-C / SIGTERM)")


def run(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    ros_args = list(getattr(args, "ros_args", []))
    try:
        rclpy.init(args=[NODE_NAME, *ros_args])
    except Exception as exc:  # noqa: BLE001 - rclpy's RCLError: a bad --ros-args block or params file
        raise InputError(f"bad ROS arguments ({' '.join(ros_args)}): {_rcl_message(exc)}") from None
    node = None
    try:
        node = _build_node_class()()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        deadline = time.monotonic() + args.duration if args.duration > 0 else None
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
