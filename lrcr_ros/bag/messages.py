"""rosbags messages <-> numpy for the bag tools, with the same field values the stereo node publishes.

Builders take numpy arrays (or the node's outputs from :mod:`lrcr_ros.ros.outputs`) and a stamp in nanoseconds
and return rosbags message objects (typestore ``ROS2_JAZZY``); decoders take deserialised messages and return
arrays. Image layout goes through :mod:`lrcr_ros.ros.image_codec` and the output values through
:mod:`lrcr_ros.ros.outputs`, exactly as the node does, so a bag made offline and one recorded from the node hold
the same bytes.

Ground truth on ``gt/disparity`` is a DisparityImage with ``min_disparity = 0`` whose unknown pixels hold
``invalid_value(0) = -1`` (below ``min_disparity``, the DisparityImage convention); reading accepts NaN/inf as
unknown too, and a plain 32FC1 Image (0 or non-finite = unknown).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from ..errors import InputError
from ..ros.disparity_fields import StereoCalibration, ValidWindow, invalid_value
from ..ros.image_codec import encode_image
from ..ros.outputs import DisparityOutput, ImageOutput, Output
from ..ros.sync import stamp_to_ns

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"  # image_transport's "compressed": JPEG or PNG
IMAGE_TYPES = (IMAGE, COMPRESSED_IMAGE)
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
DISPARITY = "stereo_msgs/msg/DisparityImage"

# a stereo stream's topics relative to its namespace: what make_bag writes and the node subscribes to
STREAM_TOPICS = {"left": "left/image_rect", "right": "right/image_rect", "left_info": "left/camera_info",
                 "right_info": "right/camera_info", "gt": "gt/disparity"}

LEFT_FRAME = "left_camera_optical_frame"
RIGHT_FRAME = "right_camera_optical_frame"

# ground truth: min_disparity 0, unknown pixels at invalid_value(0); delta_d as KITTI's uint16 / 256 encoding
GT_MIN_DISPARITY = 0.0
GT_DELTA_D = 1.0 / 256.0


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The ROS 2 Jazzy typestore of rosbags (sensor_msgs, stereo_msgs, std_msgs, ...)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def ros2_type_name(name: str) -> str:
    """``pkg/msg/Type`` for a message type name, also for the ``pkg/Type`` form early rosbag2 bags store."""
    parts = name.strip().split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 and all(parts) else name.strip()


def _t(name: str) -> Any:
    return typestore().types[name]


def serialize(msg: Any) -> bytes:
    """Little-endian CDR bytes of a rosbags message (what rosbag2 and DDS carry)."""
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def deserialize(raw: bytes | memoryview, msgtype: str) -> Any:
    """A rosbags message from CDR bytes of either endianness (the CDR header says which)."""
    return typestore().deserialize_cdr(raw, msgtype)


# -- builders ------------------------------------------------------------------------------------------------
def header(stamp_ns: int, frame_id: str) -> Any:
    time_t, header_t = _t("builtin_interfaces/msg/Time"), _t("std_msgs/msg/Header")
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return header_t(stamp=time_t(sec=int(sec), nanosec=int(nanosec)), frame_id=frame_id)


def stamp_ns(hdr: Any) -> int:
    """Nanoseconds since the epoch of a Header (rosbags or rclpy message)."""
    return stamp_to_ns(hdr.stamp)


def stamp_text(ns: int) -> str:
    """``SEC.NANOSEC`` of a stamp in nanoseconds, as the reports and messages write it."""
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def namespace(prefix: str) -> str:
    """An absolute topic namespace (``/robot/cam``) from a prefix written any way; ``""`` for none."""
    name = prefix.strip().strip("/")
    return "/" + name if name else ""


def image_encoding_for(pixels: np.ndarray) -> str:
    """The natural encoding of an array: rgb8, mono8, mono16 or 32FC1."""
    if pixels.ndim == 3 and pixels.shape[2] == 3 and pixels.dtype == np.uint8:
        return "rgb8"
    if pixels.ndim == 2 and pixels.dtype == np.uint8:
        return "mono8"
    if pixels.ndim == 2 and pixels.dtype == np.uint16:
        return "mono16"
    if pixels.ndim == 2 and pixels.dtype == np.float32:
        return "32FC1"
    raise InputError(f"no image encoding for an array of shape {pixels.shape} and dtype {pixels.dtype}")


def as_publishable(pixels: np.ndarray) -> np.ndarray:
    """An image as uint8/uint16 the way a camera would send it: float images in [0, 1] or [0, 255] become
    uint8, a single channel axis is dropped, RGBA loses alpha."""
    x = np.asarray(pixels)
    if x.ndim == 3 and x.shape[2] == 1:
        x = x[:, :, 0]
    if x.ndim == 3 and x.shape[2] == 4:
        x = x[:, :, :3]
    if x.dtype.kind == "f":
        if not np.isfinite(x).all():
            raise InputError("image has non-finite pixels")
        scale = 255.0 if float(x.max(initial=0.0)) <= 1.0 else 1.0
        x = np.clip(np.round(x * scale), 0, 255).astype(np.uint8)
    elif x.dtype not in (np.uint8, np.uint16):
        x = np.clip(x, 0, 65535).astype(np.uint16 if int(x.max(initial=0)) > 255 else np.uint8)
    return np.ascontiguousarray(x)


def image_message(pixels: np.ndarray, stamp: int, frame_id: str, encoding: str | None = None) -> Any:
    """sensor_msgs/Image (little-endian, unpadded rows) of an array."""
    enc = encoding or image_encoding_for(pixels)
    h, w, step, data = encode_image(pixels, enc)
    return _t(IMAGE)(header=header(stamp, frame_id), height=h, width=w, encoding=enc, is_bigendian=0,
                     step=step, data=np.frombuffer(data, np.uint8))


def compressed_image_message(pixels: np.ndarray, stamp: int, frame_id: str, fmt: str = "png") -> Any:
    """sensor_msgs/CompressedImage as image_transport's compressed plugin writes it: colour stored as BGR
    (``pixels`` are RGB), ``format`` like "rgb8; png compressed bgr8"; ``fmt`` png (lossless) or jpeg."""
    import cv2

    arr = as_publishable(pixels)
    enc = image_encoding_for(arr)
    if fmt not in ("png", "jpeg"):
        raise InputError(f"compressed image format must be png or jpeg, got {fmt!r}")
    if fmt == "jpeg" and arr.dtype != np.uint8:
        raise InputError(f"JPEG holds 8-bit images only; this one is {enc}: use png")
    colour = arr.ndim == 3
    ok, buf = cv2.imencode(".png" if fmt == "png" else ".jpg", arr[:, :, ::-1] if colour else arr)
    if not ok:
        raise InputError(f"OpenCV could not encode a {enc} image as {fmt}")
    stored = "bgr8" if colour else enc
    return _t(COMPRESSED_IMAGE)(header=header(stamp, frame_id), format=f"{enc}; {fmt} compressed {stored}",
                                data=np.frombuffer(buf.tobytes(), np.uint8))


@dataclass(frozen=True)
class CameraModel:
    """Pinhole calibration of a rectified pair: fx = fy in pixels, the left principal point (NaN = the image
    centre, filled by :meth:`centred`), the baseline in metres and ``doffs = cx_right - cx`` (Middlebury's
    principal-point offset; 0 for most rigs). ``fx == 0`` means uncalibrated."""

    fx: float
    cx: float
    cy: float
    baseline: float
    doffs: float = 0.0

    @property
    def calibrated(self) -> bool:
        return self.fx > 0 and self.baseline > 0

    def centred(self, height: int, width: int) -> "CameraModel":
        """This model with a NaN principal point replaced by the image centre (w / 2, h / 2)."""
        cx = width / 2.0 if math.isnan(self.cx) else self.cx
        cy = height / 2.0 if math.isnan(self.cy) else self.cy
        return CameraModel(self.fx, cx, cy, self.baseline, self.doffs)

    def projection(self, side: str) -> list[float]:
        """P (3x4 row-major); the right one carries ``-fx * baseline`` in P[3] (ROS stereo convention)."""
        cx = self.cx + (self.doffs if side == "right" else 0.0)
        tx = -self.fx * self.baseline if side == "right" else 0.0
        return [self.fx, 0.0, cx, tx, 0.0, self.fx, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0]

    def stereo(self) -> StereoCalibration:
        """The node's view of this calibration (what it reads back from the two camera_info P arrays)."""
        if not self.calibrated:
            return StereoCalibration(0.0, 0.0)
        return StereoCalibration.from_projections(self.projection("left"), self.projection("right"))


UNCALIBRATED = CameraModel(0.0, 0.0, 0.0, 0.0)


def camera_info_message(model: CameraModel, side: str, height: int, width: int, stamp: int, frame_id: str) -> Any:
    """sensor_msgs/CameraInfo of a rectified camera: plumb_bob with zero distortion, R = I, K and P from the
    model (all zero when uncalibrated, the ROS convention for an uncalibrated camera)."""
    roi_t = _t("sensor_msgs/msg/RegionOfInterest")
    model = model.centred(height, width)
    p = np.array(model.projection(side), np.float64)
    k = np.array([p[0], 0.0, p[2], 0.0, p[5], p[6], 0.0, 0.0, 1.0], np.float64)
    if not model.calibrated:
        p, k = np.zeros(12), np.zeros(9)
    return _t(CAMERA_INFO)(
        header=header(stamp, frame_id), height=int(height), width=int(width), distortion_model="plumb_bob",
        d=np.zeros(5, np.float64), k=k, r=np.eye(3, dtype=np.float64).ravel(), p=p, binning_x=0, binning_y=0,
        roi=roi_t(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


def _roi(window: ValidWindow) -> Any:
    return _t("sensor_msgs/msg/RegionOfInterest")(x_offset=window.x_offset, y_offset=window.y_offset,
                                                  height=window.height, width=window.width, do_rectify=False)


def disparity_message(out: DisparityOutput, stamp: int) -> Any:
    """stereo_msgs/DisparityImage of a :class:`DisparityOutput`, as the node publishes it (32FC1)."""
    return _t(DISPARITY)(header=header(stamp, out.frame_id),
                         image=image_message(out.disparity, stamp, out.frame_id, "32FC1"),
                         f=float(out.f), t=float(out.t), valid_window=_roi(out.window),
                         min_disparity=float(out.min_disparity), max_disparity=float(out.max_disparity),
                         delta_d=float(out.delta_d))


def output_message(out: Output, stamp: int) -> Any:
    """The rosbags message of one of the node's outputs (:mod:`lrcr_ros.ros.outputs`)."""
    if isinstance(out, DisparityOutput):
        return disparity_message(out, stamp)
    if isinstance(out, ImageOutput):
        return image_message(out.pixels, stamp, out.frame_id, "32FC1")
    raise TypeError(f"no rosbags message for {type(out).__name__}")


def gt_disparity_message(disparity: np.ndarray, valid: np.ndarray, stamp: int, frame_id: str,
                         calib: StereoCalibration, max_disparity: float) -> Any:
    """Ground truth as a DisparityImage: unknown pixels (``~valid``) at ``invalid_value(0) = -1``, the whole
    image as valid window."""
    d = np.array(disparity, np.float32, copy=True)
    d[~(np.asarray(valid, bool) & np.isfinite(d))] = invalid_value(GT_MIN_DISPARITY)
    h, w = d.shape
    return disparity_message(DisparityOutput(frame_id, d, float(calib.f), float(calib.t), GT_MIN_DISPARITY,
                                             float(max_disparity), GT_DELTA_D, ValidWindow(0, 0, w, h)), stamp)


# -- decoders ------------------------------------------------------------------------------------------------
def decode_float_image(msg: Any) -> np.ndarray:
    """A 32FC1 Image as float32 (H, W), non-finite values kept (ground truth marks unknown pixels with them)."""
    if msg.encoding not in ("32FC1",):
        raise InputError(f"expected a 32FC1 image, got encoding {msg.encoding!r}")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    buf = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data.tobytes(), np.uint8)
    if h <= 0 or w <= 0 or step < 4 * w or buf.size < step * (h - 1) + 4 * w:
        raise InputError(f"32FC1 image {w}x{h} with step {step} has only {buf.size} bytes of data")
    if buf.size < step * h:
        buf = np.concatenate([buf, np.zeros(step * h - buf.size, np.uint8)])
    rows = np.ascontiguousarray(buf[: step * h].reshape(h, step)[:, : 4 * w])
    return rows.view(np.dtype(">f4" if msg.is_bigendian else "<f4")).astype(np.float32).reshape(h, w)


def decode_disparity_message(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(disparity float32 with NaN where invalid, valid mask) of a DisparityImage: valid means finite and not
    below ``min_disparity`` (the DisparityImage convention)."""
    d = decode_float_image(msg.image)
    valid = np.isfinite(d) & (d >= float(msg.min_disparity))
    return np.where(valid, d, np.nan).astype(np.float32), valid


def decode_ground_truth(msg: Any, msgtype: str) -> tuple[np.ndarray, np.ndarray]:
    """(disparity, valid) of a ground-truth message: a DisparityImage, or a 32FC1 Image with 0/NaN unknown."""
    if msgtype == DISPARITY:
        d, valid = decode_disparity_message(msg)
        return np.where(valid, d, 0.0).astype(np.float32), valid
    d = decode_float_image(msg)
    valid = np.isfinite(d) & (d > 0)
    return np.where(valid, d, 0.0).astype(np.float32), valid
