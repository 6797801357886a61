"""sensor_msgs/Image <-> numpy without cv_bridge: pure functions over (encoding, size, step, endianness, bytes),
and sensor_msgs/CompressedImage (image_transport's ``compressed``: JPEG or PNG) -> numpy.

Used by the node (rclpy messages) and the bag tools (rosbags messages) alike, so both decode identically.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError

# encoding -> (numpy dtype, channels, channel order of colour data)
ENCODINGS: dict[str, tuple[np.dtype, int, str]] = {
    "mono8": (np.dtype(np.uint8), 1, "gray"),
    "8UC1": (np.dtype(np.uint8), 1, "gray"),
    "mono16": (np.dtype(np.uint16), 1, "gray"),
    "16UC1": (np.dtype(np.uint16), 1, "gray"),
    "rgb8": (np.dtype(np.uint8), 3, "rgb"),
    "bgr8": (np.dtype(np.uint8), 3, "bgr"),
    "8UC3": (np.dtype(np.uint8), 3, "bgr"),
    "rgba8": (np.dtype(np.uint8), 4, "rgb"),
    "bgra8": (np.dtype(np.uint8), 4, "bgr"),
    "32FC1": (np.dtype(np.float32), 1, "gray"),
}
# raw colour cameras' mosaics (what image_raw carries before image_proc debayers it): one channel in the message,
# RGB once demosaiced. ROS names the 2x2 pattern from the top-left pixel, OpenCV from the second row's second
# pixel, so rggb is OpenCV's BG (checked by re-mosaicking an RGB image in test_ros_units).
BAYER_PATTERNS = {"rggb": "COLOR_BayerBG2RGB", "bggr": "COLOR_BayerRG2RGB", "gbrg": "COLOR_BayerGR2RGB",
                  "grbg": "COLOR_BayerGB2RGB"}
for _pattern in BAYER_PATTERNS:
    ENCODINGS[f"bayer_{_pattern}8"] = (np.dtype(np.uint8), 1, "rgb")
    ENCODINGS[f"bayer_{_pattern}16"] = (np.dtype(np.uint16), 1, "rgb")


class ImageError(InputError):
    """A bad Image message; ``kind`` names the problem for counters: unsupported_encoding, zero_size,
    step_too_small, data_too_short, non_finite or (CompressedImage) undecodable."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class DecodedImage:
    """Pixels as (H, W) or (H, W, C) in the message's channel order, and that order (gray, rgb or bgr)."""

    pixels: np.ndarray
    channel_order: str


def _bytes(data: bytes | bytearray | memoryview | np.ndarray) -> np.ndarray:
    """A message's ``data`` as a flat uint8 array (no copy)."""
    return np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.view(np.uint8).ravel()


def decode_image(encoding: str, height: int, width: int, step: int, is_bigendian: bool | int,
                 data: bytes | bytearray | memoryview | np.ndarray) -> DecodedImage:
    """Decode an Image message's fields; :class:`ImageError` (an :class:`InputError`) names any inconsistency."""
    if encoding not in ENCODINGS:
        raise ImageError("unsupported_encoding",
                         f"unsupported image encoding {encoding!r}; supported: {', '.join(ENCODINGS)}")
    dtype, channels, order = ENCODINGS[encoding]
    if height <= 0 or width <= 0:
        raise ImageError("zero_size", f"image has zero size ({width}x{height})")
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        raise ImageError("step_too_small",
                         f"image step {step} is smaller than width x bytes per pixel = {row_bytes}")
    buf = _bytes(data)
    needed = step * (height - 1) + row_bytes
    if buf.size < needed:
        raise ImageError("data_too_short", f"image data has {buf.size} bytes; {encoding} {width}x{height} with "
                         f"step {step} needs {step * height}")
    if buf.size < step * height:  # last row's padding may be missing; pad so the strided view is valid
        buf = np.concatenate([buf, np.zeros(step * height - buf.size, np.uint8)])
    rows = buf[: step * height].reshape(height, step)[:, :row_bytes]
    big = bool(is_bigendian)
    typed = np.ascontiguousarray(rows).view(dtype.newbyteorder(">" if big else "<"))
    pixels = typed.astype(dtype, copy=False).reshape((height, width) if channels == 1 else (height, width, channels))
    if dtype.kind == "f" and not np.isfinite(pixels).all():
        raise ImageError("non_finite", "float image has non-finite (NaN or inf) pixels")
    if encoding.startswith("bayer_"):
        return DecodedImage(demosaic(pixels, encoding), order)
    return DecodedImage(pixels, order)


def demosaic(mosaic: np.ndarray, encoding: str) -> np.ndarray:
    """RGB of a ``bayer_<pattern>8`` / ``16`` mosaic (OpenCV's bilinear demosaicing, as image_proc's default)."""
    import cv2

    pattern = encoding[len("bayer_"):].rstrip("0123456789")
    if mosaic.shape[0] < 2 or mosaic.shape[1] < 2:
        raise ImageError("zero_size", f"a {encoding} mosaic needs at least 2x2 pixels, got "
                         f"{mosaic.shape[1]}x{mosaic.shape[0]}")
    return cv2.cvtColor(np.ascontiguousarray(mosaic), getattr(cv2, BAYER_PATTERNS[pattern]))


def decode_compressed_image(fmt: str, data: bytes | bytearray | memoryview | np.ndarray) -> DecodedImage:
    """Decode a CompressedImage's JPEG or PNG bytes as image_transport's ``compressed`` plugin writes them
    (``format`` "jpeg", "png" or "rgb8; jpeg compressed bgr8"; colour is stored as BGR, so it decodes to bgr;
    a 16-bit PNG stays uint16). :class:`ImageError` when the bytes are not an image OpenCV can read."""
    import cv2

    buf = _bytes(data)
    if buf.size == 0:
        raise ImageError("zero_size", f"compressed image ({fmt!r}) has no data")
    pixels = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if pixels is None or pixels.size == 0:
        kind = fmt.split(";")[-1].strip() or "unknown format"
        raise ImageError("undecodable", f"compressed image ({kind}, {buf.size} bytes) is not a JPEG or PNG "
                         "OpenCV can decode (compressedDepth and theora are not supported)")
    if pixels.dtype not in (np.uint8, np.uint16):
        raise ImageError("unsupported_encoding", f"compressed image decodes to {pixels.dtype}; 8 or 16 bit needed")
    if pixels.ndim == 3 and pixels.shape[2] == 1:
        pixels = pixels[:, :, 0]
    return DecodedImage(pixels, "gray" if pixels.ndim == 2 else "bgr")


# JPEG start-of-frame markers (baseline, extended, progressive, lossless, arithmetic): the frame's size follows
_JPEG_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def compressed_image_size(data: bytes | bytearray | memoryview | np.ndarray) -> tuple[int, int] | None:
    """(height, width) of PNG or JPEG bytes read from their header (PNG's IHDR, JPEG's start-of-frame segment)
    without decoding the pixels; None when the header is not one of those or is cut short (decode to know)."""
    head = bytes(memoryview(_bytes(data))[:65536])
    if head.startswith(_PNG_SIGNATURE) and head[12:16] == b"IHDR" and len(head) >= 24:
        width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
        return (height, width) if height and width else None
    if not head.startswith(b"\xff\xd8"):
        return None
    i = 2
    while i + 4 <= len(head):
        if head[i] != 0xFF:
            return None
        marker = head[i + 1]
        if marker == 0xFF:  # fill byte before a marker
            i += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            i += 2
            continue
        length = int.from_bytes(head[i + 2:i + 4], "big")
        if marker in _JPEG_SOF:
            if i + 9 > len(head):
                return None
            height, width = int.from_bytes(head[i + 5:i + 7], "big"), int.from_bytes(head[i + 7:i + 9], "big")
            return (height, width) if height and width else None
        if marker == 0xDA or length < 2:  # scan data before any frame header, or a broken segment
            return None
        i += 2 + length
    return None


def is_compressed(msg: Any) -> bool:
    """A sensor_msgs/CompressedImage (it has ``format`` and no ``encoding``)."""
    return hasattr(msg, "format") and not hasattr(msg, "encoding")


def decode_image_message(msg: Any) -> DecodedImage:
    """Decode a sensor_msgs/Image (its encoding, height, width, step, is_bigendian and data fields) or a
    sensor_msgs/CompressedImage (format, data) of any message library (rclpy or rosbags)."""
    if is_compressed(msg):
        return decode_compressed_image(str(msg.format), msg.data)
    return decode_image(msg.encoding, int(msg.height), int(msg.width), int(msg.step), msg.is_bigendian, msg.data)


def encode_image(pixels: np.ndarray, encoding: str) -> tuple[int, int, int, bytes]:
    """(height, width, step, data) of little-endian, unpadded rows for one of :data:`ENCODINGS`."""
    dtype, channels, _ = ENCODINGS[encoding]
    arr = np.ascontiguousarray(pixels, dtype=dtype.newbyteorder("<"))
    expected = 2 if channels == 1 else 3
    if arr.ndim != expected or (channels > 1 and arr.shape[2] != channels):
        raise InputError(f"cannot encode an array of shape {arr.shape} as {encoding}")
    h, w = arr.shape[:2]
    return h, w, w * channels * dtype.itemsize, arr.tobytes()
