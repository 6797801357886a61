"""The rclpy node class of ``stereo_node`` (imports rclpy; :mod:`lrcr_ros.ros.node` is its command line).

Start-up: the static parameters are declared and ``/diagnostics`` says ``loading`` while a thread loads the
model and runs one warm-up pair; only then are the live parameters declared and the inputs subscribed, so the
first frame is answered as fast as the rest. Callbacks only synchronise (both images and, unless
``use_camera_info`` is false, both camera_infos of the same stamp) and hand the newest set to one worker thread
(:class:`LatestWorker`); the worker decodes, checks, runs the pipeline and publishes. Bad inputs are logged
(throttled), counted, and skipped.
"""
from __future__ import annotations

import copy
import threading
import time
from dataclasses import dataclass
from typing import Any

import rclpy.qos as qos
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2
from stereo_msgs.msg import DisparityImage

from ..errors import InputError
from ..pipeline import StereoPipeline, to_gray
from . import messages
from .diagnostics import NodeStats, Throttle, diagnostic_array, status_level
from .disparity_fields import StereoCalibration, calibration_for_images
from .fastdds_profile import lost_sample_hint, profile_in_force
from .image_codec import DecodedImage, ImageError, decode_image_message
from .node import NODE_NAME
from .outputs import FrameIds, OutputSelection, PipelineFacts, build_outputs
from .params import STATIC_PARAMS, declare, live_params, parse_size
from .rectify import Rectifier
from .sync import StereoSynchronizer, stamp_to_ns
from .worker import LatestWorker

INPUT_TOPICS = {"left_image": "left/image_rect", "right_image": "right/image_rect",
                "left_info": "left/camera_info", "right_info": "right/camera_info"}
RAW_IMAGE_TOPICS = {"left_image": "left/image_raw", "right_image": "right/image_raw"}  # with rectify: true
IMAGE_SLOTS = ("left_image", "right_image")
INFO_SLOTS = ("left_info", "right_info")


@dataclass
class StereoSet:
    """One synchronised input set; ``synced_at`` is when it completed (monotonic seconds)."""

    left: Any
    right: Any
    left_info: Any | None
    right_info: Any | None
    synced_at: float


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


class ModelLoader:
    """Loads the pipeline and runs its warm-up pair in a thread; :meth:`result` gives it (or raises)."""

    def __init__(self, cfg: dict[str, Any], warm_up_size: tuple[int, int] | None) -> None:
        self.cfg = cfg
        self.warm_up_size = warm_up_size
        self.pipeline: StereoPipeline | None = None
        self.error: BaseException | None = None
        self.load_s = self.warm_up_s = 0.0
        self._thread = threading.Thread(target=self._load, name="lrcr_model_loader", daemon=True)
        self._thread.start()

    def _load(self) -> None:
        cfg = self.cfg
        try:
            t0 = time.perf_counter()
            pipeline = StereoPipeline.from_model(cfg["model"], device=cfg["device"],
                                                 max_disparity=cfg["max_disparity"] or None,
                                                 threads=cfg["threads"] or None,
                                                 input_scale=float(cfg["input_scale"]),
                                                 precision=str(cfg["precision"]))
            self.load_s = time.perf_counter() - t0
            self.warm_up_s = pipeline.warm_up(right_view=bool(cfg["publish.right"]),
                                              size=self.warm_up_size)
            self.pipeline = pipeline
        except BaseException as exc:  # noqa: BLE001 - handed to the executor thread by result()
            self.error = exc

    def done(self) -> bool:
        return not self._thread.is_alive()

    def result(self, timeout: float | None = None) -> StereoPipeline:
        """The loaded pipeline; re-raises the loading error (an :class:`InputError` for a bad model)."""
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise TimeoutError(f"model {self.cfg['model']!r} still loading after {timeout} s")
        if self.error is not None:
            if isinstance(self.error, InputError):
                raise InputError(str(self.error)) from None
            raise InputError(f"could not load model {self.cfg['model']!r}: {type(self.error).__name__}: "
                             f"{self.error}") from None
        assert self.pipeline is not None
        return self.pipeline


class StereoNode(Node):
    """The stereo node; parameters in :mod:`lrcr_ros.ros.params`, topics in docs/interfaces.md."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.cfg = declare(self, STATIC_PARAMS)
        if self.cfg["rectify"] and not self.cfg["use_camera_info"]:
            raise InputError("rectify:=true needs the camera_infos it rectifies with: set use_camera_info:=true "
                             "(or rectify:=false for images that are rectified already)")
        self.rectifier = Rectifier() if self.cfg["rectify"] else None
        self.stats = NodeStats()
        self.throttle = Throttle(period_s=5.0)
        self._silence_throttle = Throttle(period_s=float(self.cfg["silent_input_timeout"]))
        self._warned: set[str] = set()
        self._previous_errors = 0
        self._started = time.monotonic()
        self._last_message: dict[str, float] = {}
        self._largest_image = 0  # bytes of the largest image message received
        self._unmatched_seen = 0
        self._last_set_time: float | None = None
        self._lost_seen: dict[tuple[str, ...], int] = {}
        self._subscribed_at = self._started
        self.pipeline: StereoPipeline | None = None
        self.sync: StereoSynchronizer | None = None
        self.worker: LatestWorker[StereoSet] | None = None
        self.subscriptions_by_slot: dict[str, Any] = {}
        self.reliable_input: dict[str, bool] = {}  # per input slot, after qos_overrides
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(float(self.cfg["diagnostics_period"]), self._publish_diagnostics)
        # a bad warm_up_size is an error here, not in the loader thread
        self.loader = ModelLoader(self.cfg, parse_size(str(self.cfg["warm_up_size"])))
        self._startup_timer = self.create_timer(0.05, self._finish_startup)
        self.get_logger().info(f"loading model {self.cfg['model']!r} on {self.cfg['device']} (inputs are "
                               "subscribed once it has answered a warm-up pair)")
        self._publish_diagnostics()

    # -- start-up ---------------------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        return self.pipeline is not None

    def wait_ready(self, timeout: float = 120.0) -> None:
        """Block until the model is loaded and the inputs subscribed (for callers that do not spin)."""
        self.loader.result(timeout)
        self._finish_startup()

    def _finish_startup(self) -> None:
        """Timer (executor thread): once the loader is done, declare the live parameters, create the
        publishers and subscriptions and start the worker; a loading error ends the node (one clear message)."""
        if self.ready or not self.loader.done():
            return
        self._startup_timer.cancel()
        pipeline = self.loader.result()
        self.live_specs = {s.name: s for s in live_params(pipeline.steps, pipeline.postprocess.to_dict())}
        self.live = declare(self, tuple(self.live_specs.values()))
        self._live_lock = threading.Lock()
        self._live_dirty = True
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._parameters_changed)
        self._create_publishers()
        self.stats = NodeStats()  # input and output clocks start now, not at the start of loading
        self._subscribed_at = time.monotonic()
        self.pipeline = pipeline
        self._subscribe()
        self.worker = LatestWorker(self._process, self._failed)
        self.worker.start()
        self._announce_ready()

    def _create_publishers(self) -> None:
        """Reliable KEEP_LAST publishers of ``output_qos_depth``; ``qos_overrides.<topic>.publisher.*`` (history,
        depth, reliability) parameters override that per topic, as in stereo_image_proc."""
        cfg = self.cfg

        def publisher(msg_type: Any, topic: str) -> Any:
            out_qos = qos.QoSProfile(depth=int(cfg["output_qos_depth"]), reliability=qos.ReliabilityPolicy.RELIABLE,
                                     history=qos.HistoryPolicy.KEEP_LAST)
            return self.create_publisher(msg_type, topic, out_qos,
                                         qos_overriding_options=QoSOverridingOptions.with_default_policies())

        right, attention = cfg["publish.right"], cfg["publish.attention"]
        self.pub_disparity = publisher(DisparityImage, "disparity")
        self.pub_attention = publisher(Image, "attention") if attention else None
        self.pub_right_disparity = publisher(DisparityImage, "right/disparity") if right else None
        self.pub_right_attention = publisher(Image, "right/attention") if right and attention else None
        self.pub_depth = publisher(Image, "depth") if cfg["publish.depth"] else None
        self.pub_points = publisher(PointCloud2, "points2") if cfg["publish.points2"] else None

    @property
    def input_slots(self) -> tuple[str, ...]:
        """The inputs a set is made of: both images, and both camera_infos unless ``use_camera_info`` is false."""
        return IMAGE_SLOTS + (INFO_SLOTS if self.cfg["use_camera_info"] else ())

    def _subscribe(self) -> None:
        cfg = self.cfg
        tolerance = float(cfg["approximate_sync_tolerance_seconds"]) if cfg["approximate_sync"] else 0.0
        self.sync = StereoSynchronizer(self.input_slots, queue_size=int(cfg["queue_size"]),
                                       tolerance_ns=int(round(tolerance * 1e9)))
        for slot in self.input_slots:
            # a fresh profile each: qos_overrides.<topic>.subscription.* parameters change it in place
            in_qos = (qos.QoSProfile(depth=int(cfg["queue_size"]), reliability=qos.ReliabilityPolicy.RELIABLE,
                                     history=qos.HistoryPolicy.KEEP_LAST)
                      if cfg["input_qos"] == "reliable" else copy.copy(qos.qos_profile_sensor_data))
            events = SubscriptionEventCallbacks(
                incompatible_qos=lambda status, slot=slot: self._incompatible_qos(slot, status))
            self.subscriptions_by_slot[slot] = self.create_subscription(
                self._input_type(slot), self._input_topic(slot),
                lambda msg, slot=slot: self._received(slot, msg), in_qos, event_callbacks=events,
                qos_overriding_options=QoSOverridingOptions.with_default_policies())
            self.reliable_input[slot] = in_qos.reliability == qos.ReliabilityPolicy.RELIABLE
        self.create_timer(1.0, self._check_silence)

    def _input_type(self, slot: str) -> Any:
        if slot in INFO_SLOTS:
            return CameraInfo
        return CompressedImage if self.cfg["image_transport"] == "compressed" else Image

    def _input_topic(self, slot: str) -> str:
        """The slot's topic (``left/image_raw`` with ``rectify``); a compressed image's is its base topic
        resolved (remappings applied to ``left/image_rect``, as image_transport does) plus ``/compressed``."""
        if slot in INFO_SLOTS:
            return INPUT_TOPICS[slot]
        base = RAW_IMAGE_TOPICS[slot] if self.rectifier is not None else INPUT_TOPICS[slot]
        if self.cfg["image_transport"] == "raw":
            return base
        return self.resolve_topic_name(base) + "/compressed"

    def _announce_ready(self) -> None:
        cfg, p, log = self.cfg, self.pipeline, self.get_logger()
        assert p is not None
        if not cfg["use_camera_info"]:
            wanted = [name for name in ("depth", "points2") if cfg[f"publish.{name}"]]
            log.warning("use_camera_info is false: disparity is published with f = t = 0 (no calibration)"
                        + (f"; {' and '.join(wanted)} cannot be made without it and stay off" if wanted else ""))
        log.info(f"ready after {time.monotonic() - self._started:.1f} s (model {self.loader.load_s:.1f} s, warm-up "
                 f"{self.loader.warm_up_s:.1f} s): model {p.name!r} ({'LRCR' if p.is_learned else 'WTA'}, max "
                 f"disparity {p.max_disparity / p.input_scale:g}, steps {p.steps}) on {cfg['device']} in "
                 f"{p.precision}; inputs "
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
            assert self.pipeline is not None
            self.pipeline.set_steps(int(live["steps"]))
            self.pipeline.set_postprocess(**{key.split(".", 1)[1]: value for key, value in live.items()
                                             if key.startswith("postprocess.")})
        return live

    # -- inputs -----------------------------------------------------------------------------------------
    def _received(self, slot: str, msg: Any) -> None:
        assert self.sync is not None and self.worker is not None
        now = time.monotonic()
        self._last_message[slot] = now
        self.stats.count("messages_received")
        if slot in IMAGE_SLOTS:
            self._largest_image = max(self._largest_image, len(msg.data))
        found = self.sync.add(slot, stamp_to_ns(msg.header.stamp), msg, now)
        self._report_lost_pairs()
        if found is not None:
            self._last_set_time = now
            self.stats.synced({name: part.received for name, part in found.items()})
            self.worker.submit(StereoSet(found["left_image"].msg, found["right_image"].msg,
                                         found["left_info"].msg if "left_info" in found else None,
                                         found["right_info"].msg if "right_info" in found else None, now))

    def _report_lost_pairs(self) -> None:
        """Count and warn (throttled, naming the topic) about left images that left the synchroniser without a
        set: pairs whose camera_info never came, or left images without a right one."""
        assert self.sync is not None
        for absent, total in self.sync.lost.items():
            new = total - self._lost_seen.get(absent, 0)
            if new <= 0:
                continue
            self._lost_seen[absent] = total
            if not absent:
                continue  # had every partner (approximate sync chose newer ones): only counted as unmatched
            slot = "right_image" if "right_image" in absent else absent[0]
            key = "pairs_without_camera_info" if slot in INFO_SLOTS else "pairs_without_right_image"
            self.stats.count(key, new)
            ready, suppressed = self.throttle.ready(key)
            if ready:
                topic = self.subscriptions_by_slot[slot].topic_name
                more = f" ({suppressed} more like it suppressed)" if suppressed else ""
                advice = ("publish camera_info with the images' stamps, set approximate_sync:=true for nearby "
                          "stamps, or use_camera_info:=false to run without calibration"
                          if slot in INFO_SLOTS else "left and right stamps must match (or approximate_sync:=true)"
                          + lost_sample_hint(self._largest_image))
                self.get_logger().warning(f"dropped {new} stereo pair(s) with nothing on {topic} for their stamp: "
                                          f"{advice}{more}")

    def _incompatible_qos(self, slot: str, status: Any) -> None:
        topic = self.subscriptions_by_slot[slot].topic_name if slot in self.subscriptions_by_slot else slot
        policy = str(status.last_policy_kind).rsplit("_POLICY_", 1)[-1].lower()
        self.get_logger().error(
            f"a publisher on {topic} offers QoS incompatible with this node's {self.cfg['input_qos']} "
            f"subscription ({policy}), so none of its messages arrive; "
            + ("set input_qos:=sensor_data" if self.reliable_input.get(slot) else "check the publisher's QoS"))

    def _check_silence(self) -> None:
        """Warn (throttled) about input topics that have been silent, with a hint why."""
        now = time.monotonic()
        limit = float(self.cfg["silent_input_timeout"])
        for slot, sub in self.subscriptions_by_slot.items():
            last = self._last_message.get(slot, self._subscribed_at)
            if now - last < limit or not self._silence_throttle.ready(slot)[0]:
                continue
            pubs = [(i.node_name, "best_effort" if i.qos_profile.reliability
                     == qos.ReliabilityPolicy.BEST_EFFORT else "reliable")
                    for i in self.get_publishers_info_by_topic(sub.topic_name)]
            hint = silence_hint(sub.topic_name, pubs, self.reliable_input[slot])
            if pubs and slot in IMAGE_SLOTS:
                hint += lost_sample_hint(self._largest_image)
            if slot in INFO_SLOTS:
                hint += "; without camera_info no disparity is published (use_camera_info:=false runs without)"
            self.get_logger().warning(f"no message on {sub.topic_name} for {now - last:.0f} s: {hint}")
        images = [self._last_message.get(s) for s in IMAGE_SLOTS]
        if all(t is not None and now - t < limit for t in images) and \
                now - (self._last_set_time or self._subscribed_at) > limit and self.throttle.ready("unmatched")[0]:
            assert self.sync is not None
            pending = self.sync.pending()
            self.get_logger().warning(
                f"images arrive but no synchronised set for {limit:.0f} s (waiting per input: {pending}); "
                "left/right (and camera_info) stamps must be equal, or set approximate_sync:=true")
        self._warn_lost_large_messages()

    def _warn_lost_large_messages(self) -> None:
        """Warn (throttled) when messages found no partner since the last check and the images are larger than
        Fast DDS's default shared-memory segment: the likeliest cause is the publisher's transport."""
        assert self.sync is not None
        new, self._unmatched_seen = self.sync.unmatched - self._unmatched_seen, self.sync.unmatched
        hint = lost_sample_hint(self._largest_image)
        if new > 0 and hint and not self.cfg["approximate_sync"] and self.throttle.ready("large_messages")[0]:
            self.get_logger().warning(f"{new} input message(s) found no partner in the last second{hint}")

    # -- worker -----------------------------------------------------------------------------------------
    def _bad_input(self, kind: str, message: str) -> None:
        self.stats.error(kind, message)
        ready, suppressed = self.throttle.ready(kind)
        if ready:
            more = f" ({suppressed} more like it suppressed)" if suppressed else ""
            self.get_logger().warning(f"skipping a stereo pair: {message}{more}")

    def _failed(self, pair: StereoSet, exc: BaseException) -> None:
        self._bad_input("inference", f"inference failed: {type(exc).__name__}: {exc}")

    def _decode_pair(self, pair: StereoSet) -> tuple[DecodedImage, DecodedImage] | None:
        """Both images decoded and of one size, or None (counted and logged)."""
        decoded = []
        for side, msg in (("left", pair.left), ("right", pair.right)):
            try:
                decoded.append(decode_image_message(msg))
            except ImageError as exc:
                topic = self.subscriptions_by_slot[f"{side}_image"].topic_name
                self._bad_input(exc.kind, f"{side} image on {topic}: {exc}")
                return None
        left, right = decoded[0].pixels, decoded[1].pixels
        if left.shape[:2] != right.shape[:2]:
            self._bad_input("size_mismatch", f"left image is {left.shape[1]}x{left.shape[0]} but right is "
                            f"{right.shape[1]}x{right.shape[0]}")
            return None
        return decoded[0], decoded[1]

    def _calibration(self, pair: StereoSet, height: int, width: int) -> StereoCalibration | None:
        """The pair's calibration; None (counted and logged) when its camera_infos do not fit the images or hold
        no projection. Without ``use_camera_info``: f = t = 0."""
        if not self.cfg["use_camera_info"]:
            return StereoCalibration(0.0, 0.0)
        calib, problem = calibration_for_images(pair.left_info, pair.right_info, height, width)
        if problem:
            self._bad_input("camera_info_mismatch", f"{problem} (resized images need a matching camera_info)")
            return None
        if not calib.valid:
            topic = self.subscriptions_by_slot["right_info"].topic_name
            self._bad_input("no_calibration", f"camera_info on {topic} has no usable projection (P[0] = "
                            f"{calib.f:g}, baseline {calib.t:g} m): is the camera calibrated? "
                            "use_camera_info:=false publishes disparity without calibration")
            return None
        return calib

    def _process(self, pair: StereoSet) -> None:
        live = self._apply_live_settings()
        decoded = self._decode_pair(pair)
        if decoded is None:
            return
        left, right = decoded
        calib = self._calibration(pair, *left.pixels.shape[:2])
        if calib is None:
            return
        if self.rectifier is not None:
            try:
                left = DecodedImage(self.rectifier("left", left.pixels, pair.left_info), left.channel_order)
                right = DecodedImage(self.rectifier("right", right.pixels, pair.right_info), right.channel_order)
            except InputError as exc:
                self._bad_input("rectification", f"cannot rectify: {exc}")
                return
        assert self.pipeline is not None
        try:
            result = self.pipeline(left.pixels, right.pixels, channel_order=left.channel_order,
                                   right_view=self.pub_right_disparity is not None)
        except InputError as exc:
            self._bad_input("invalid_image", str(exc))
            return
        intensity = to_gray(left.pixels, left.channel_order) if self.pub_points is not None else None
        self._publish(pair, result, calib, intensity, live)

    def _output_publishers(self) -> dict[str, Any]:
        """Output topic -> its publisher (None where that output is switched off)."""
        return {"disparity": self.pub_disparity, "attention": self.pub_attention,
                "right/disparity": self.pub_right_disparity, "right/attention": self.pub_right_attention,
                "depth": self.pub_depth, "points2": self.pub_points}

    def _publish(self, pair: StereoSet, result: Any, calib: StereoCalibration, intensity: Any,
                 live: dict[str, Any]) -> None:
        publishers = self._output_publishers()
        select = OutputSelection(attention=publishers["attention"] is not None,
                                 right=publishers["right/disparity"] is not None,
                                 depth=publishers["depth"] is not None,
                                 points2=publishers["points2"] is not None)
        outputs = build_outputs(result, calib, PipelineFacts.of(self.pipeline, *result.disparity.shape[:2]),
                                FrameIds(pair.left.header.frame_id, pair.right.header.frame_id), select,
                                intensity=intensity, points_threshold=float(live["points2_attention_threshold"]))
        for topic, out in outputs.items():
            publishers[topic].publish(messages.output_message(out, pair.left.header))
        self.stats.count("pairs_published")
        self.stats.output(time.monotonic() - pair.synced_at)

    # -- diagnostics ------------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        snap = self.stats.snapshot()
        snap.extra.update(state="ready" if self.ready else "loading", model=str(self.cfg["model"]),
                          device=str(self.cfg["device"]), input_qos=str(self.cfg["input_qos"]),
                          sync="approximate" if self.cfg["approximate_sync"] else "exact",
                          use_camera_info=str(bool(self.cfg["use_camera_info"])).lower(),
                          fastdds_profile=profile_in_force())
        if not self.ready:
            level, message = 0, f"loading model {self.cfg['model']!r} ({time.monotonic() - self._started:.0f} s)"
        else:
            assert self.sync is not None and self.worker is not None and self.pipeline is not None
            snap.counters.update(pairs_synchronised=self.sync.matched, messages_unmatched=self.sync.unmatched,
                                 pairs_dropped=self.worker.dropped)
            snap.extra.update(model=self.pipeline.name, steps=str(self.pipeline.steps))
            level, message = status_level(snap, self._previous_errors, float(self.cfg["silent_input_timeout"]))
            self._previous_errors = snap.errors_total
        self.pub_diagnostics.publish(diagnostic_array(
            snap, f"lrcr_ros: {self.get_fully_qualified_name()}", f"lrcr_ros/{self.cfg['device']}",
            self.get_clock().now().to_msg(), level, message))

    def destroy_node(self) -> None:
        if self.worker is not None:
            self.worker.stop()
        super().destroy_node()
