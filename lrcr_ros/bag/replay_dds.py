"""Replay over DDS, for bag_replay: a node that publishes a bag's input topics and records the stereo node's
outputs, and the ``stereo_node`` subprocess it replays into (a params file, a namespace, a log file, a clean stop).

Inputs are published as the bag's own CDR bytes (big-endian messages are re-serialised little-endian), so the
stamps and frame ids are the recorded ones. Publishers are reliable (they match both a reliable and a
SensorDataQoS best-effort subscription). Outputs are received raw and written straight into a rosbag2 with
their receive time as log time, as ``ros2 bag record`` does; only an index (stamp -> receive time) is kept.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from . import messages as M
from .bag_writer import BagWriter
from .node_outputs import OUTPUT_TOPICS, OUTPUT_TYPES

INPUT_ROLES = ("left_info", "right_info", "left", "right")
INPUT_NAMES = {role: M.STREAM_TOPICS[role] for role in INPUT_ROLES}


def little_endian_cdr(raw: bytes, msgtype: str) -> bytes:
    """The message as little-endian CDR (DDS carries either, but keep what every rmw reads)."""
    if len(raw) >= 2 and raw[0] == 0 and raw[1] == 0:  # CDR_BE encapsulation
        return M.serialize(M.deserialize(raw, msgtype))
    return bytes(raw)


@dataclass
class Received:
    """When each output topic answered each stamp (monotonic seconds)."""

    times: dict[str, dict[int, float]] = field(default_factory=lambda: {t: {} for t in OUTPUT_TOPICS})
    fields: dict[int, dict[str, Any]] = field(default_factory=dict)
    count: int = 0
    last: float = 0.0


class ReplayNode:
    """Publishers for the four inputs under ``namespace``, raw subscriptions to the node's outputs."""

    def __init__(self, namespace: str, writer: BagWriter | None, domain_id: int | None = None,
                 output_depth: int = 50, compressed: bool = False, raw_images: bool = False) -> None:
        """``compressed``: the images are CompressedImage, published on ``left/image_rect/compressed`` (the
        node subscribes there with ``image_transport: compressed``); ``raw_images``: unrectified, published on
        ``left/image_raw`` (the node rectifies them with ``rectify: true``)."""
        import rclpy
        import rclpy.qos as qos
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import CameraInfo, CompressedImage, Image
        from stereo_msgs.msg import DisparityImage

        from ..ros.fastdds_profile import apply_profile

        self.namespace = M.namespace(namespace)
        apply_profile()  # this process publishes the bag's images: its segment must hold them
        self.context = rclpy.context.Context()
        kwargs = {"domain_id": domain_id} if domain_id is not None else {}
        rclpy.init(context=self.context, **kwargs)
        self.node = rclpy.create_node("lrcr_bag_replay", context=self.context)
        pub_qos = qos.QoSProfile(depth=10, reliability=qos.ReliabilityPolicy.RELIABLE,
                                 history=qos.HistoryPolicy.KEEP_LAST)
        image, suffix = (CompressedImage, "/compressed") if compressed else (Image, "")
        types = {"left": image, "right": image, "left_info": CameraInfo, "right_info": CameraInfo}
        names = {role: (name.replace("image_rect", "image_raw") if raw_images else name) + suffix
                 if role in ("left", "right") else name for role, name in INPUT_NAMES.items()}
        self.pubs = {role: self.node.create_publisher(types[role], self.topic(names[role]), pub_qos)
                     for role in INPUT_ROLES}
        self.writer = writer
        self.received = Received()
        self.cond = threading.Condition()
        out_qos = qos.QoSProfile(depth=output_depth, reliability=qos.ReliabilityPolicy.RELIABLE,
                                 history=qos.HistoryPolicy.KEEP_LAST)
        msg_types = {M.DISPARITY: DisparityImage, M.IMAGE: Image}
        for name in OUTPUT_TOPICS:
            self.node.create_subscription(msg_types[OUTPUT_TYPES[name]], self.topic(name),
                                          lambda raw, name=name: self._store(name, raw), out_qos, raw=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name="bag_replay_spin", daemon=True)
        self._thread.start()

    def topic(self, name: str) -> str:
        return f"{self.namespace}/{name}"

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - the context shuts down under a spinning executor
            pass

    def _store(self, name: str, raw: bytes) -> None:
        now = time.monotonic()
        msgtype = OUTPUT_TYPES[name]
        msg = M.deserialize(raw, msgtype)
        stamp = M.stamp_ns(msg.header)
        with self.cond:
            if self.writer is not None:
                self.writer.write_raw(self.topic(name), msgtype, bytes(raw), time.time_ns())
            self.received.times[name].setdefault(stamp, now)
            if name == "disparity":
                self.received.fields.setdefault(stamp, {
                    "f": msg.f, "t": msg.t, "min_disparity": msg.min_disparity, "max_disparity": msg.max_disparity,
                    "delta_d": msg.delta_d, "frame_id": msg.header.frame_id})
            self.received.count += 1
            self.received.last = now
            self.cond.notify_all()

    # -- discovery and publishing ------------------------------------------------------------------------------
    def matched(self, roles: tuple[str, ...]) -> bool:
        """Every input publisher in ``roles`` has a subscriber and the node publishes ``disparity``."""
        return all(self.pubs[r].get_subscription_count() > 0 for r in roles) and \
            self.node.count_publishers(self.topic("disparity")) > 0

    def publish(self, role: str, raw: bytes, msgtype: str) -> float:
        self.pubs[role].publish(little_endian_cdr(raw, msgtype))
        return time.monotonic()

    def wait(self, predicate: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        with self.cond:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cond.wait(min(left, 0.1))
        return True

    def answered(self, stamp: int) -> bool:
        return stamp in self.received.times["disparity"]

    def close(self) -> None:
        import rclpy

        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:  # noqa: BLE001
            pass
        try:
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
            self._thread.join(timeout=2.0)


# -- the stereo_node it replays into ----------------------------------------------------------------------
def replay_params(model: str, steps: int | None, threads: int | None, device: str, right: bool = True,
                  depth: bool = True, queue_size: int = 10, max_disparity: int | None = None,
                  use_camera_info: bool = True, warm_up_size: tuple[int, int] | None = None,
                  compressed: bool = False, rectify: bool = False) -> dict[str, Any]:
    """Node parameters for a replay: reliable inputs (no message lost on the way in), all image outputs;
    ``use_camera_info`` false for a bag without camera_info (the node then publishes f = t = 0);
    ``warm_up_size`` (height, width): the bag's first frame, so that frame is as fast as the next;
    ``compressed``: the bag's images are CompressedImage (``image_transport: compressed``); ``rectify``: they
    are raw, for the node to rectify (``rectify: true``, inputs on ``left/image_raw``)."""
    params: dict[str, Any] = {"model": model, "device": device, "input_qos": "reliable",
                              "image_transport": "compressed" if compressed else "raw", "rectify": bool(rectify),
                              "queue_size": int(queue_size), "use_camera_info": bool(use_camera_info),
                              "publish": {"attention": True, "right": bool(right), "depth": bool(depth),
                                          "points2": False}}
    if steps is not None:
        params["steps"] = int(steps)
    if threads:
        params["threads"] = int(threads)
    if max_disparity:
        params["max_disparity"] = int(max_disparity)
    if warm_up_size:
        params["warm_up_size"] = f"{int(warm_up_size[1])}x{int(warm_up_size[0])}"
    return params


def write_params_file(path: Path, params: dict[str, Any]) -> Path:
    path.write_text("# parameters bag_replay gave the stereo_node it started\n"
                    + yaml.safe_dump({"/**": {"ros__parameters": params}}, sort_keys=False))
    return path


class StereoNodeProcess:
    """``python -m lrcr_ros stereo_node --ros-args --params-file P [--params-file USER] -r __ns:=NS``."""

    def __init__(self, params_file: Path, namespace: str, log_path: Path, extra_params_file: str | None = None,
                 env: dict[str, str] | None = None) -> None:
        cmd = [sys.executable, "-m", "lrcr_ros", "stereo_node", "--ros-args", "--params-file", str(params_file)]
        if extra_params_file:
            cmd += ["--params-file", str(extra_params_file)]
        if namespace.strip("/"):
            cmd += ["-r", f"__ns:=/{namespace.strip('/')}"]
        self.command = cmd
        self.log_path = log_path
        self._log = open(log_path, "w")
        environment = dict(os.environ if env is None else env)
        environment.setdefault("PYTHONUNBUFFERED", "1")
        environment.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, env=environment)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_tail(self, lines: int = 15) -> str:
        self._log.flush()
        text = self.log_path.read_text(errors="replace").strip().splitlines()
        return "\n".join(text[-lines:])

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGINT (a clean rclpy shutdown), then SIGTERM, then SIGKILL."""
        if self.alive():
            for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0)):
                self.proc.send_signal(sig)
                try:
                    self.proc.wait(wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
            if self.alive():
                self.proc.kill()
                self.proc.wait(5.0)
        if not self._log.closed:
            self._log.close()
        return self.proc.returncode
