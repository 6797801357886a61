"""Cold start of ``stereo_node``: from starting the process to its first DisparityImage, over real DDS.

The node runs in its own process (``python -m lrcr_ros stereo_node``) in a namespace of its own, with discovery
kept on this machine and reliable inputs (a lost 640x480 pair would count as a slow one). This process waits for
the node's ``/diagnostics`` to say ``ready`` and for it to subscribe to the four inputs, then publishes the
benchmark pair with camera_info, one pair after the other (the next once the previous is answered), and records
when the first disparity arrives and the latency of that first frame against the next ones. Imports rclpy: call
it only where ROS 2 is installed.
"""
from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

import numpy as np

from ..ros.fastdds_profile import profile_in_force

COLD_START_METHOD = ("stereo_node started as a fresh process (model loaded from disk, warm-up pair of the "
                     "benchmark pair's size); once its diagnostics say ready and it subscribes to the inputs, "
                     "the benchmark pair with camera_info, 4 times one after another; first_frame_ms / "
                     "next_frames_ms: from publishing a pair to its disparity arriving (DDS transport of two "
                     "640x480 images included); node ms: the node's own latency from its diagnostics (a "
                     "synchronised set to its outputs published); both processes load lrcr_ros's Fast DDS profile "
                     "(16 MB shared-memory segments, docs/node.md) unless LRCR_ROS_FASTDDS_PROFILE says otherwise")


def _stereo_messages(left: np.ndarray, right: np.ndarray, sec: int) -> list[tuple[str, Any]]:
    """(relative topic, message) of one rgb8 pair and its camera_infos (f 500 px, baseline 0.1 m) at ``sec``."""
    from sensor_msgs.msg import CameraInfo, Image

    from ..ros.image_codec import encode_image

    out: list[tuple[str, Any]] = []
    h, w = left.shape[:2]
    for side, img, tx in (("left", left, 0.0), ("right", right, -50.0)):
        rows, cols, step, data = encode_image(np.ascontiguousarray(img), "rgb8")
        msg = Image(height=rows, width=cols, encoding="rgb8", is_bigendian=0, step=step)
        msg.data = data
        info = CameraInfo(width=w, height=h, distortion_model="plumb_bob")
        info.p = [500.0, 0.0, (w - 1) / 2.0, tx, 0.0, 500.0, (h - 1) / 2.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        for m in (msg, info):
            m.header.stamp.sec, m.header.frame_id = sec, f"bench_{side}"
        out += [(f"{side}/camera_info", info), (f"{side}/image_rect", msg)]
    return out


def stop_process(proc: subprocess.Popen, timeout: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``timeout`` seconds."""
    proc.terminate()
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 1)


class _Probe:
    """A node that publishes the node's inputs (reliable, or best effort as camera drivers do) and records its
    disparity and diagnostics state."""

    def __init__(self, namespace: str, domain_id: int, reliable_inputs: bool = True) -> None:
        import rclpy
        import rclpy.qos as qos
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import CameraInfo, Image
        from stereo_msgs.msg import DisparityImage

        from ..ros.fastdds_profile import apply_profile

        apply_profile()  # this process publishes the pairs: its shared-memory segment must hold them
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("lrcr_cold_start_probe", namespace=namespace, context=self.context)
        reliable = qos.QoSProfile(depth=5, reliability=qos.ReliabilityPolicy.RELIABLE)
        inputs = reliable if reliable_inputs else qos.qos_profile_sensor_data
        self.pubs = {t: self.node.create_publisher(CameraInfo if t.endswith("info") else Image, t, inputs)
                     for t in ("left/camera_info", "left/image_rect", "right/camera_info", "right/image_rect")}
        self.lock = threading.Condition()
        self.answers: dict[int, float] = {}
        self.ready_at: float | None = None
        self.node_latency: tuple[int, float] = (0, 0.0)  # (pairs published, latency_ms_last) from /diagnostics
        self.node.create_subscription(DisparityImage, "disparity", self._answer, reliable)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._diagnostics, 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - shutdown while spinning
            pass

    def _answer(self, msg: Any) -> None:
        with self.lock:
            self.answers.setdefault(int(msg.header.stamp.sec), time.perf_counter())
            self.lock.notify_all()

    def _diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if not status.name.startswith("lrcr_ros"):
                continue
            values = {kv.key: kv.value for kv in status.values}
            with self.lock:
                if self.ready_at is None and values.get("state") == "ready":
                    self.ready_at = time.perf_counter()
                self.node_latency = (int(values.get("pairs_published", 0)), float(values.get("latency_ms_last", 0)))
                self.lock.notify_all()

    def node_latency_of(self, published: int, timeout: float = 5.0) -> float | None:
        """The node's own latency (a set complete -> published, no transport) of its ``published``-th output,
        from its diagnostics."""
        deadline = time.perf_counter() + timeout
        with self.lock:
            while self.node_latency[0] < published and time.perf_counter() < deadline:
                self.lock.wait(0.05)
            return self.node_latency[1] if self.node_latency[0] == published else None

    def ready_for_pairs(self) -> bool:
        """The node's diagnostics said ``ready`` and it subscribes to all four inputs."""
        return self.ready_at is not None and all(p.get_subscription_count() > 0 for p in self.pubs.values())

    def send(self, messages: list[tuple[str, Any]]) -> float:
        for topic, msg in messages:
            self.pubs[topic].publish(msg)
        return time.perf_counter()

    def wait_answer(self, sec: int, timeout: float) -> float | None:
        """When the disparity of stamp ``sec`` arrived, waiting up to ``timeout``."""
        deadline = time.perf_counter() + timeout
        with self.lock:
            while sec not in self.answers and time.perf_counter() < deadline:
                self.lock.wait(0.05)
            return self.answers.get(sec)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2)
        self._thread.join(5)
        self.node.destroy_node()
        self.context.try_shutdown()


def measure_cold_start(model: str, left: np.ndarray, right: np.ndarray, threads: int, domain_id: int | None = None,
                       timeout_s: float = 300.0, next_frames: int = 3) -> dict[str, Any]:
    """Seconds from starting ``stereo_node`` with ``model`` to ``state: ready`` and to its first disparity,
    and the first frame's latency against the next ones'. ``{"error": ...}`` when it does not answer.
    ``domain_id``: ROS_DOMAIN_ID's by default (the namespace is this process's own, discovery localhost)."""
    if domain_id is None:
        domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    namespace = f"/lrcr_cold_start_{os.getpid()}"
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "PYTHONUNBUFFERED": "1", "RCUTILS_LOGGING_BUFFERED_STREAM": "0"}
    env.pop("ROS_LOCALHOST_ONLY", None)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    probe = _Probe(namespace, domain_id)  # loads the Fast DDS profile here; the node loads its own
    cmd = [sys.executable, "-m", "lrcr_ros", "stereo_node", "--ros-args", "-r", f"__ns:={namespace}",
           "-p", f"model:={model}", "-p", f"threads:={int(threads)}", "-p", "publish.attention:=false", "-p", "diagnostics_period:=0.1", "-p", "input_qos:=reliable",
           "-p", f"warm_up_size:={left.shape[1]}x{left.shape[0]}"]
    log = tempfile.TemporaryFile("w+")
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, text=True)
    try:
        while time.perf_counter() - start < timeout_s and proc.poll() is None and not probe.ready_for_pairs():
            time.sleep(0.02)
        if not probe.ready_for_pairs():
            why = f"exited with code {proc.returncode}" if proc.poll() is not None else \
                f"not ready after {timeout_s:.0f} s"
            log.seek(0)
            tail = " | ".join(log.read().strip().splitlines()[-3:])
            return {"error": f"stereo_node {why}: {tail}"}
        latencies, node_ms, answered_at = [], [], None
        for sec in range(1, next_frames + 2):  # one after another: the next pair once the previous is answered
            t = probe.send(_stereo_messages(left, right, sec))
            got = probe.wait_answer(sec, 120.0)
            if got is None:
                return {"error": f"stereo_node did not answer pair {sec} within 120 s"}
            latencies.append((got - t) * 1000.0)
            node_ms.append(probe.node_latency_of(sec))
            answered_at = answered_at or got
        assert probe.ready_at is not None and answered_at is not None
        return {"model": model, "start_to_ready_s": round(probe.ready_at - start, 2),
                "start_to_first_disparity_s": round(answered_at - start, 2),
                "first_frame_ms": round(latencies[0], 1),
                "next_frames_ms": round(statistics.median(latencies[1:]), 1),
                "first_frame_node_ms": _round(node_ms[0]),
                "next_frames_node_ms": _round(statistics.median(node_ms[1:]) if None not in node_ms[1:] else None),
                "threads": int(threads), "fastdds_profile": profile_in_force()}
    finally:
        stop_process(proc)
        probe.close()
        log.close()
