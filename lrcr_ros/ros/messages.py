"""rclpy messages <-> numpy for the stereo node: Image decoding, 32FC1 images, DisparityImage, PointCloud2.

The values come from :mod:`lrcr_ros.ros.outputs` (:func:`output_message` converts one) and the pixel layout from
:mod:`lrcr_ros.ros.image_codec`, which the bag tools use too.
"""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Image, PointCloud2, PointField
from std_msgs.msg import Header
from stereo_msgs.msg import DisparityImage

from .image_codec import decode_image_message, encode_image
from .outputs import CloudOutput, DisparityOutput, ImageOutput, Output

POINT_FIELDS = ("x", "y", "z", "intensity")


def copy_header(header: Header, frame_id: str | None = None) -> Header:
    h = Header(frame_id=header.frame_id if frame_id is None else frame_id)
    h.stamp.sec, h.stamp.nanosec = header.stamp.sec, header.stamp.nanosec
    return h


def float_image(pixels: np.ndarray, header: Header) -> Image:
    """A 32FC1 sensor_msgs/Image (little-endian, unpadded rows)."""
    h, w, step, data = encode_image(np.asarray(pixels, np.float32), "32FC1")
    msg = Image(header=header, height=h, width=w, encoding="32FC1", is_bigendian=0, step=step)
    msg.data = data
    return msg


def image_pixels(msg: Image) -> np.ndarray:
    """The pixels of a received Image (any supported encoding)."""
    return decode_image_message(msg).pixels


def disparity_image(out: DisparityOutput, header: Header) -> DisparityImage:
    """A stereo_msgs/DisparityImage as stereo_image_proc's disparity node fills it."""
    msg = DisparityImage(header=header, image=float_image(out.disparity, header), f=float(out.f), t=float(out.t),
                         min_disparity=float(out.min_disparity), max_disparity=float(out.max_disparity),
                         delta_d=float(out.delta_d))
    msg.valid_window.x_offset = int(out.window.x_offset)
    msg.valid_window.y_offset = int(out.window.y_offset)
    msg.valid_window.width = int(out.window.width)
    msg.valid_window.height = int(out.window.height)
    msg.valid_window.do_rectify = False
    return msg


def output_message(out: Output, stamped: Header) -> DisparityImage | Image | PointCloud2:
    """The rclpy message of one output, with ``stamped``'s stamp and the output's frame_id."""
    header = copy_header(stamped, frame_id=out.frame_id)
    if isinstance(out, DisparityOutput):
        return disparity_image(out, header)
    if isinstance(out, ImageOutput):
        return float_image(out.pixels, header)
    if isinstance(out, CloudOutput):
        return point_cloud(out.xyz, out.intensity, header)
    raise TypeError(f"not an output: {type(out).__name__}")


def point_cloud(xyz: np.ndarray, intensity: np.ndarray, header: Header) -> PointCloud2:
    """An unorganised (height 1), dense PointCloud2 with float32 fields x, y, z, intensity."""
    n = int(xyz.shape[0])
    packed = np.empty((n, 4), np.dtype("<f4"))
    packed[:, :3] = xyz
    packed[:, 3] = intensity
    fields = [PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
              for i, name in enumerate(POINT_FIELDS)]
    msg = PointCloud2(header=header, height=1, width=n, fields=fields, is_bigendian=False, point_step=16,
                      row_step=16 * n, is_dense=True)
    msg.data = packed.tobytes()
    return msg


def cloud_array(msg: PointCloud2) -> np.ndarray:
    """(N, 4) float32 x, y, z, intensity of a cloud made by :func:`point_cloud`."""
    names = [f.name for f in msg.fields]
    if names != list(POINT_FIELDS) or msg.point_step != 16:
        raise ValueError(f"not an xyz+intensity cloud: fields {names}, point_step {msg.point_step}")
    return np.frombuffer(bytes(msg.data), np.dtype("<f4")).reshape(-1, 4)
