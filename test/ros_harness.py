"""Test helpers for the stereo node over real DDS: the node in its own process, a tester node in this one.

Not a test module (no ``test_`` prefix); the ``test_ros_*`` modules import it.
"""
from __future__ import annotations

import copy
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
VENV_PYTHON = REPO / ".venv" / "bin" / "python"
PYTHON = str(VENV_PYTHON if VENV_PYTHON.exists() else Path(sys.executable))

TINY_PRESET = {"name": "tiny", "description": "test preset: MC-CNN fast at half resolution, WTA",
               "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"}, "cost_head": "fast",
               "max_disparity": 16, "scale": 0.5, "method": "wta",
               "postprocess": {"subpixel": True, "median": True, "bilateral": False}}

FOCAL = 120.0
BASELINE = 0.12
FRAME_LEFT = "stereo_left_optical"
FRAME_RIGHT = "stereo_right_optical"


@contextmanager
def environ_set(names: tuple[str, ...] = (), **values: str) -> Iterator[None]:
    """Set ``values`` in this process's environment; on exit restore those and ``names`` (which the body
    may set) to what they were, unset ones unset."""
    saved = {k: os.environ.get(k) for k in (*names, *values)}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def ros_env(domain_id: int, extra: dict[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1",
               RCUTILS_LOGGING_BUFFERED_STREAM="0", OMP_NUM_THREADS="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.update(extra or {})
    return env


def write_tiny_preset(folder: Path, **postprocess: bool) -> Path:
    """``folder/tiny.yaml``: :data:`TINY_PRESET`, with ``postprocess`` switches (e.g. ``median=False``) changed."""
    preset = copy.deepcopy(TINY_PRESET)
    preset["postprocess"].update(postprocess)
    path = folder / "tiny.yaml"
    path.write_text(yaml.safe_dump(preset))
    return path


def write_params(folder: Path, params: dict[str, Any], name: str = "stereo_node_test.yaml") -> Path:
    """A ROS params file applying ``params`` (nested dicts allowed) to any node."""
    path = folder / name
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
    return path


def motorcycle_pair(height: int = 120, width: int = 160) -> tuple[np.ndarray, np.ndarray]:
    """skimage's Motorcycle pair (RGB uint8) downscaled to ``width`` and cropped to ``height`` rows."""
    from skimage import data

    left, right, _ = data.stereo_motorcycle()
    scale = width / left.shape[1]
    size = (width, max(height, round(left.shape[0] * scale)))
    out = []
    for img in (left, right):
        small = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        top = (small.shape[0] - height) // 2
        out.append(np.ascontiguousarray(small[top: top + height]))
    return out[0], out[1]


def distorted_view(rect: np.ndarray, k: np.ndarray, d: np.ndarray) -> np.ndarray:
    """What a camera with intrinsics ``k`` (3x3) and plumb_bob distortion ``d`` records of the rectified view
    ``rect`` (R = I, P = K): each raw pixel shows ``rect`` where its undistorted ray lands."""
    h, w = rect.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
    und = cv2.undistortPoints(pts, np.asarray(k, np.float64), np.asarray(d, np.float64), P=np.asarray(k, np.float64))
    return cv2.remap(rect, und[:, 0, 0].reshape(h, w), und[:, 0, 1].reshape(h, w), cv2.INTER_LINEAR)


def mosaic(rgb: np.ndarray, pattern: str) -> np.ndarray:
    """What a colour camera's sensor records: one channel a pixel, ``pattern`` (e.g. "rggb") the 2x2 tile from
    the top-left pixel, row by row, as ROS's bayer_<pattern> encodings name it."""
    out = np.zeros(rgb.shape[:2], rgb.dtype)
    for i, letter in enumerate(pattern):
        dy, dx = divmod(i, 2)
        out[dy::2, dx::2] = rgb[dy::2, dx::2, "rgb".index(letter)]
    return out


def gray(rgb: np.ndarray) -> np.ndarray:
    """float32 luma of an RGB image (ITU-R 601 weights), computed here independently of the pipeline."""
    return rgb.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for pid {pid}")


def terminal_signals() -> None:
    """In a child before exec: SIGINT and SIGQUIT back to their defaults, as in a terminal. A test suite started
    as a background job (``make test &``, some CI runners) inherits them ignored, and then Ctrl-C (SIGINT) never
    reaches ``ros2 launch``."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGQUIT, signal.SIG_DFL)


class LoggedProcess:
    """A subprocess whose output goes to ``log_path``: ``alive``, ``log`` (what :meth:`Tester.wait_ready` uses)."""

    def __init__(self, cmd: list[str], log_path: Path, cwd: Path, env: dict[str, str], **popen: Any) -> None:
        self.log_path = log_path
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen(cmd, cwd=str(cwd), stdout=self._log, stderr=subprocess.STDOUT, env=env,
                                     preexec_fn=terminal_signals, **popen)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")


class NodeProcess(LoggedProcess):
    """``stereo_node`` in a subprocess with a params file; its output goes to a log file."""

    def __init__(self, folder: Path, params: dict[str, Any], domain_id: int, command: list[str] | None = None,
                 env: dict[str, str] | None = None, ros_args: list[str] | None = None) -> None:
        self.params_file = write_params(folder, params)
        cmd = (command or [PYTHON, "-m", "lrcr_ros", "stereo_node"]) + \
            ["--ros-args", "--params-file", str(self.params_file), *(ros_args or [])]
        super().__init__(cmd, folder / f"stereo_node_{domain_id}.log", folder, env or ros_env(domain_id))

    def stop(self) -> int | None:
        if self.alive():
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode


@contextmanager
def running_node(tester: "Tester", folder: Path, params: dict[str, Any], domain_id: int,
                 log_chars: int | None = None, **process_args: Any) -> Iterator[NodeProcess]:
    """A :class:`NodeProcess` the tester has seen ready; on exit it is stopped and its log (the last
    ``log_chars`` characters) printed. ``process_args`` go to :class:`NodeProcess` (command, env, ros_args)."""
    proc = NodeProcess(folder, params, domain_id, **process_args)
    try:
        tester.wait_ready(proc, camera_info=bool(params.get("use_camera_info", True)))
        yield proc
    finally:
        proc.stop()
        log = proc.log()
        print(log if log_chars is None else log[-log_chars:])


def diag_values(array_msg: Any) -> dict[str, str]:
    for status in array_msg.status:
        if status.name.startswith("lrcr_ros"):
            return {kv.key: kv.value for kv in status.values}
    return {}


class Tester:
    __test__ = False  # not a pytest class
    """A node in the test process: publishes the four inputs, records every output and /diagnostics."""

    OUTPUTS = ("disparity", "attention", "right/disparity", "right/attention", "depth", "points2")

    def __init__(self, domain_id: int, namespace: str = "/", input_reliable: bool = True) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        import rclpy
        import rclpy.qos as qos
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import CameraInfo, Image, PointCloud2
        from stereo_msgs.msg import DisparityImage

        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("stereo_tester", namespace=namespace, context=self.context)
        pub_qos = qos.QoSProfile(depth=10, reliability=qos.ReliabilityPolicy.RELIABLE if input_reliable
                                 else qos.ReliabilityPolicy.BEST_EFFORT)
        self.pubs = {"left_image": self.node.create_publisher(Image, "left/image_rect", pub_qos),
                     "right_image": self.node.create_publisher(Image, "right/image_rect", pub_qos),
                     "left_info": self.node.create_publisher(CameraInfo, "left/camera_info", pub_qos),
                     "right_info": self.node.create_publisher(CameraInfo, "right/camera_info", pub_qos)}
        self.lock = threading.Condition()
        self.received: dict[str, list[tuple[float, Any]]] = {k: [] for k in self.OUTPUTS}
        self.diagnostics: list[dict[str, str]] = []
        types = {"disparity": DisparityImage, "right/disparity": DisparityImage, "points2": PointCloud2}
        out_qos = qos.QoSProfile(depth=50, reliability=qos.ReliabilityPolicy.RELIABLE)
        for topic in self.OUTPUTS:
            self.node.create_subscription(types.get(topic, Image), topic,
                                          lambda m, t=topic: self._store(t, m), out_qos)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._diag, 50)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - shutdown while spinning
            pass

    def _store(self, topic: str, msg: Any) -> None:
        with self.lock:
            self.received[topic].append((time.monotonic(), msg))
            if len(self.received[topic]) > 400:
                del self.received[topic][:200]
            self.lock.notify_all()

    def _diag(self, msg: Any) -> None:
        values = diag_values(msg)
        if values:
            with self.lock:
                self.diagnostics.append(values)
                del self.diagnostics[:-20]
                self.lock.notify_all()

    def wait_for(self, predicate: Callable[[], Any], timeout: float, what: str = "condition") -> Any:
        deadline = time.monotonic() + timeout
        with self.lock:
            while True:
                value = predicate()
                if value:
                    return value
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
                self.lock.wait(min(left, 0.1))

    def latest_diagnostics(self) -> dict[str, str]:
        with self.lock:
            return dict(self.diagnostics[-1]) if self.diagnostics else {}

    def wait_ready(self, node: NodeProcess, timeout: float = 60.0, camera_info: bool = True) -> None:
        """Wait until the node's diagnostics say ``ready`` and it subscribes to our image publishers (and to the
        camera_info ones when ``camera_info``)."""
        needed = [p for slot, p in self.pubs.items() if camera_info or slot.endswith("image")]
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not node.alive():
                raise AssertionError(f"stereo_node exited ({node.proc.returncode}):\n{node.log()}")
            if self.latest_diagnostics().get("state") == "ready" and \
                    all(p.get_subscription_count() > 0 for p in needed):
                return
            time.sleep(0.1)
        raise AssertionError(f"stereo_node not ready after {timeout} s:\n{node.log()}")

    def messages(self, topic: str) -> list[Any]:
        with self.lock:
            return [m for _, m in self.received[topic]]

    def clear(self) -> None:
        with self.lock:
            for v in self.received.values():
                v.clear()

    def publish(self, left: Any, right: Any, infos: tuple[Any, Any] | None = None) -> None:
        """Camera infos first (so the set is complete when the images land), then the images."""
        if infos is not None:
            self.pubs["left_info"].publish(infos[0])
            self.pubs["right_info"].publish(infos[1])
        self.pubs["left_image"].publish(left)
        self.pubs["right_image"].publish(right)

    def send(self, pair: tuple[np.ndarray, np.ndarray], sec: int, **kw: Any) -> int:
        """Publish an RGB pair as :func:`stereo_msgs_for` makes it (camera_info included unless
        ``with_info=False``) at stamp ``sec``; returns the stamp in nanoseconds."""
        left, right, infos = stereo_msgs_for(pair[0], pair[1], sec, **kw)
        self.publish(left, right, infos)
        return sec * 1_000_000_000

    def reply_to(self, stamp_ns: int, topic: str = "disparity", timeout: float = 30.0) -> Any:
        from lrcr_ros.ros.sync import stamp_to_ns

        def find():
            for _, m in self.received[topic]:
                if stamp_to_ns(m.header.stamp) == stamp_ns:
                    return m
            return None
        return self.wait_for(find, timeout, f"{topic} with stamp {stamp_ns}")

    def set_parameters(self, node_name: str, values: dict[str, Any], timeout: float = 10.0) -> list[Any]:
        """Call ``<node>/set_parameters``; returns the SetParametersResult list."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = self.node.create_client(SetParameters, f"{node_name}/set_parameters")
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f"no service {node_name}/set_parameters")
            req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
            future = client.call_async(req)
            deadline = time.monotonic() + timeout
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.02)
            if not future.done():
                raise AssertionError("set_parameters timed out")
            return list(future.result().results)
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2)
        self.node.destroy_node()
        self.context.try_shutdown()


def stamp(sec: int, nanosec: int = 0):
    from builtin_interfaces.msg import Time

    return Time(sec=sec, nanosec=nanosec)


def image_msg(pixels: np.ndarray, encoding: str, stamp_msg: Any, frame_id: str, pad: int = 0,
              big_endian: bool = False, data: bytes | None = None):
    """A sensor_msgs/Image of ``pixels``; ``pad`` extra bytes per row; big-endian multi-byte pixels."""
    from sensor_msgs.msg import Image

    arr = np.ascontiguousarray(pixels)
    if big_endian:
        arr = arr.astype(arr.dtype.newbyteorder(">"))
    h, w = arr.shape[:2]
    row = arr.reshape(h, -1).view(np.uint8) if arr.size else np.zeros((h, 0), np.uint8)
    if pad:
        row = np.concatenate([row, np.zeros((h, pad), np.uint8)], axis=1)
    msg = Image(height=h, width=w, encoding=encoding, is_bigendian=int(big_endian), step=row.shape[1])
    msg.header.stamp, msg.header.frame_id = stamp_msg, frame_id
    msg.data = row.tobytes() if data is None else data
    return msg


def camera_infos(stamp_msg: Any, width: int, height: int, f: float = FOCAL, baseline: float = BASELINE):
    """Rectified left/right camera_info: P_right[3] = -f * baseline."""
    from sensor_msgs.msg import CameraInfo

    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    out = []
    for frame, tx in ((FRAME_LEFT, 0.0), (FRAME_RIGHT, -f * baseline)):
        info = CameraInfo(width=width, height=height, distortion_model="plumb_bob")
        info.header.stamp, info.header.frame_id = stamp_msg, frame
        info.k = [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0]
        info.p = [f, 0.0, cx, tx, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        out.append(info)
    return out[0], out[1]


def stereo_msgs_for(left: np.ndarray, right: np.ndarray, sec: int, encoding: str = "rgb8",
                    with_info: bool = True):
    st = stamp(sec)
    infos = camera_infos(st, left.shape[1], left.shape[0]) if with_info else None
    return (image_msg(left, encoding, st, FRAME_LEFT), image_msg(right, encoding, st, FRAME_RIGHT), infos)


def disparity_array(msg: Any) -> np.ndarray:
    """The float32 pixels of a 32FC1 Image or a DisparityImage's image (NaN kept), decoded independently."""
    img = getattr(msg, "image", msg)
    assert img.encoding == "32FC1", img.encoding
    dtype = np.dtype(">f4" if img.is_bigendian else "<f4")
    rows = np.frombuffer(bytes(img.data), np.uint8).reshape(img.height, img.step)[:, : img.width * 4]
    return np.ascontiguousarray(rows).view(dtype).astype(np.float32)


def valid_disparity(d: np.ndarray) -> np.ndarray:
    """The DisparityImage convention: invalid (non-finite or negative) pixels are min_disparity - 1 = -1."""
    return np.where(np.isfinite(d) & (d >= 0), d, -1.0).astype(np.float32)


def assert_disparity_close(got: np.ndarray, expected_disparity: np.ndarray, atol: float = 1e-4) -> None:
    """A published disparity equals the pipeline's ``expected_disparity`` with invalid pixels at -1."""
    np.testing.assert_allclose(got, valid_disparity(expected_disparity), atol=atol)


def assert_disparity_reply(msg: Any, expected_disparity: np.ndarray, f: float = FOCAL, t: float = BASELINE) -> None:
    """A DisparityImage reply to a pair sent by :func:`stereo_msgs_for`: left header, f and t, 32FC1 of the
    input size, values equal to ``expected_disparity`` (StereoPipeline on the same pair)."""
    h, w = expected_disparity.shape
    assert msg.header.frame_id == FRAME_LEFT and msg.image.header.frame_id == FRAME_LEFT
    assert (msg.image.encoding, msg.image.height, msg.image.width) == ("32FC1", h, w)
    assert abs(msg.f - f) < 1e-4 and abs(msg.t - t) < 1e-6, (msg.f, msg.t)
    assert_disparity_close(disparity_array(msg), expected_disparity)


def write_random_lrcr_checkpoint(folder: Path, seed: int = 0) -> Path:
    """A small LRCR checkpoint with seeded random weights (for plumbing tests: it has not learned anything,
    but its output depends on the number of recurrent steps, deterministically)."""
    import torch

    from lrcr_ros.checkpoint import write_checkpoint
    from lrcr_ros.model.stereo_model import load_stereo_model
    from lrcr_ros.presets import load_preset_file

    preset_path = folder / "tiny_lrcr.yaml"
    preset_path.write_text(yaml.safe_dump({
        "name": "tiny_lrcr", "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"}, "cost_head": "fast",
        "max_disparity": 32, "scale": 0.5, "method": "lrcr",
        "lrcr": {"hidden": [8, 8, 8, 8], "head_channels": 16, "steps": 2},
        "postprocess": {"subpixel": False, "median": False, "bilateral": False}}))
    torch.manual_seed(seed)
    preset = load_preset_file(preset_path)
    model = load_stereo_model(preset)
    path = folder / "tiny_lrcr.pt"
    write_checkpoint(path, preset.to_dict(), model.cost_net.state_dict(), model.lrcr.state_dict())
    return path
