"""lrcr_ros.ros.rectify: rectification maps from camera_info, checked against the camera model's own math."""
from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo

from lrcr_ros.errors import InputError
from lrcr_ros.ros.rectify import CameraModel, Rectifier, rectify_maps

from ros_harness import distorted_view

H, W = 60, 80
K = [70.0, 0.0, 39.5, 0.0, 72.0, 29.5, 0.0, 0.0, 1.0]


def info(d=(0.0, 0.0, 0.0, 0.0, 0.0), r=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), p=None,
         model="plumb_bob", k=K) -> CameraInfo:
    msg = CameraInfo(width=W, height=H, distortion_model=model)
    msg.k, msg.d, msg.r = list(k), list(d), list(r)
    msg.p = list(p) if p is not None else [k[0], 0.0, k[2], 0.0, 0.0, k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def test_no_distortion_no_rotation_is_the_identity_map():
    map_x, map_y = rectify_maps(CameraModel.of(info(), "left"), H, W)
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    np.testing.assert_allclose(map_x, xs, atol=1e-3)
    np.testing.assert_allclose(map_y, ys, atol=1e-3)


def test_the_map_sends_each_rectified_pixel_to_where_the_camera_model_puts_its_ray():
    d = (-0.25, 0.08, 0.001, -0.002, 0.0)
    angle = 0.02  # a small rotation about y, as a rectifying R is
    r = (np.cos(angle), 0.0, np.sin(angle), 0.0, 1.0, 0.0, -np.sin(angle), 0.0, np.cos(angle))
    p = [65.0, 0.0, 40.0, -6.5, 0.0, 65.0, 30.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    model = CameraModel.of(info(d=d, r=r, p=p), "right")
    map_x, map_y = rectify_maps(model, H, W)
    for u, v in ((10, 7), (40, 30), (75, 55)):
        ray = np.linalg.inv(np.array(p).reshape(3, 4)[:, :3]) @ np.array([u, v, 1.0])
        camera = np.array(r).reshape(3, 3).T @ ray  # R rotates camera -> rectified; back by R^T
        raw, _ = cv2.projectPoints(camera.reshape(1, 1, 3), np.zeros(3), np.zeros(3), np.array(K).reshape(3, 3),
                                   np.array(d))
        np.testing.assert_allclose([map_x[v, u], map_y[v, u]], raw.ravel(), atol=0.02)


def test_rectifier_undoes_a_known_distortion_and_caches_its_maps():
    rng = np.random.default_rng(3)
    rect = cv2.GaussianBlur(rng.integers(0, 256, (H, W), dtype=np.uint8), (9, 9), 2.5)  # smooth: little lost
    d = (-0.4, 0.1, 0.0, 0.0, 0.0)
    camera = info(d=d)
    raw = distorted_view(rect, np.array(K).reshape(3, 3), np.array(d))
    rectifier = Rectifier()
    back = rectifier("left", raw, camera)
    inner = (slice(10, H - 10), slice(10, W - 10))  # the corners see outside the raw frame
    error_back = np.abs(back[inner].astype(int) - rect[inner].astype(int)).mean()
    error_raw = np.abs(raw[inner].astype(int) - rect[inner].astype(int)).mean()  # what the distortion moved
    assert error_back < 1.5 and error_back < 0.25 * error_raw, (error_back, error_raw)
    rectifier("left", raw, camera)
    assert rectifier.builds == 1  # same camera_info: maps reused
    rectifier("left", raw, info(d=(-0.1, 0.0, 0.0, 0.0, 0.0)))
    assert rectifier.builds == 2


def test_equidistant_uses_the_fisheye_model():
    d = (0.05, -0.01, 0.002, 0.0)
    model = CameraModel.of(info(d=d, model="equidistant"), "left")
    map_x, map_y = rectify_maps(model, H, W)
    u, v = 70, 50
    ray = np.linalg.inv(np.array(K).reshape(3, 3)) @ np.array([u, v, 1.0])
    raw, _ = cv2.fisheye.projectPoints(ray.reshape(1, 1, 3), np.zeros(3), np.zeros(3), np.array(K).reshape(3, 3),
                                       np.array(d))
    np.testing.assert_allclose([map_x[v, u], map_y[v, u]], raw.ravel(), atol=0.02)


@pytest.mark.parametrize("msg, text", [
    (info(k=[0.0] * 9), "left camera_info has no intrinsics (K[0] = 0)"),
    (info(model="kannala_brandt"), "distortion_model 'kannala_brandt' is not supported"),
    (info(model="equidistant", d=(0.1,)), "equidistant distortion needs 4 coefficients"),
])
def test_camera_infos_that_cannot_rectify_are_one_clear_error(msg, text):
    with pytest.raises(InputError, match=re.escape(text)):
        Rectifier()("left", np.zeros((H, W), np.uint8), msg)
    with pytest.raises(InputError, match="rectify needs the right camera_info"):
        Rectifier()("right", np.zeros((H, W), np.uint8), None)
    with pytest.raises(InputError, match="describes a 80x60 image but the image is 40x30"):
        Rectifier()("left", np.zeros((30, 40), np.uint8), info())


def test_calibration_yaml_files_read_like_camera_info(tmp_path):
    import yaml

    from lrcr_ros.ros.rectify import read_calibration_yaml

    doc = {"image_width": W, "image_height": H, "distortion_model": "plumb_bob",
           "camera_matrix": {"rows": 3, "cols": 3, "data": K},
           "distortion_coefficients": {"rows": 1, "cols": 5, "data": [-0.1, 0.01, 0.0, 0.0, 0.0]},
           "rectification_matrix": {"rows": 3, "cols": 3, "data": [1, 0, 0, 0, 1, 0, 0, 0, 1]},
           "projection_matrix": {"rows": 3, "cols": 4, "data": [70, 0, 39.5, 0, 0, 72, 29.5, 0, 0, 0, 1, 0]}}
    (tmp_path / "cam.yaml").write_text(yaml.safe_dump(doc))
    info_from_file = read_calibration_yaml(tmp_path / "cam.yaml")
    msg = info(d=(-0.1, 0.01, 0.0, 0.0, 0.0))
    assert CameraModel.of(info_from_file, "left").key() == CameraModel.of(msg, "left").key()
    with pytest.raises(InputError, match="does not exist"):
        read_calibration_yaml(tmp_path / "nope.yaml")
    (tmp_path / "other.yaml").write_text("name: x\n")
    with pytest.raises(InputError, match="has no image_width / image_height"):
        read_calibration_yaml(tmp_path / "other.yaml")
    (tmp_path / "broken.yaml").write_text("image_width: [\n")
    with pytest.raises(InputError, match="is not readable YAML"):
        read_calibration_yaml(tmp_path / "broken.yaml")
