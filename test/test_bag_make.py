"""make_bag: bags read back with rosbags itself have the right topics, types, stamps, sizes and values."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from lrcr_ros.bag import messages as M
from lrcr_ros.bag.frame_sources import MOTORCYCLE_CAMERA, SourceFrame, camera_from_calibration
from lrcr_ros.bag.make_bag import frame_messages, topic_names, write_bag
from lrcr_ros.cli import run_command
from lrcr_ros.errors import InputError
from lrcr_ros.ros.disparity_fields import StereoCalibration
from lrcr_ros.ros.image_codec import decode_image_message

H, W = 120, 160
START = 1_700_000_000.0


def synthetic_frames(n: int = 3, seed: int = 5) -> list[SourceFrame]:
    from lrcr_ros.bag.frame_sources import synthetic_frames as gen

    return list(gen(n, seed, H, W, 16))


def read_back(path: Path) -> dict[str, list[tuple[int, object]]]:
    """topic -> [(log time, deserialised message)] using rosbags' own Reader and the Jazzy typestore."""
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(path) as reader:
        for conn, log_time, raw in reader.messages():
            out.setdefault(conn.topic, []).append((log_time, M.deserialize(raw, conn.msgtype)))
        types = {c.topic: c.msgtype for c in reader.connections}
    out["__types__"] = types  # type: ignore[assignment]
    return out


@pytest.mark.parametrize("storage,suffix", [("mcap", ".mcap"), ("sqlite3", ".db3")])
def test_bag_read_back_with_rosbags(tmp_path: Path, storage: str, suffix: str) -> None:
    frames = synthetic_frames(3)
    bag = tmp_path / "bag"
    summary = write_bag(frames, bag, storage=storage, prefix="robot/stereo", rate=4.0, start_time=START)
    assert summary.frames == 3 and summary.with_gt == 3
    assert (bag / "metadata.yaml").exists() and list(bag.glob(f"*{suffix}"))
    got = read_back(bag)
    names = topic_names("robot/stereo")
    assert got["__types__"] == {names["left"]: M.IMAGE, names["right"]: M.IMAGE, names["left_info"]: M.CAMERA_INFO,
                                names["right_info"]: M.CAMERA_INFO, names["gt"]: M.DISPARITY}
    expected_stamps = [int(START * 1e9) + i * 250_000_000 for i in range(3)]
    for role in ("left", "right", "left_info", "right_info", "gt"):
        entries = got[names[role]]
        assert [M.stamp_ns(m.header) for _, m in entries] == expected_stamps, role
        assert [t for t, _ in entries] == expected_stamps, role  # log time = stamp
    for i, frame in enumerate(frames):
        left = got[names["left"]][i][1]
        right = got[names["right"]][i][1]
        assert (left.height, left.width, left.encoding, left.step) == (H, W, "rgb8", 3 * W)
        assert left.header.frame_id == M.LEFT_FRAME and right.header.frame_id == M.RIGHT_FRAME
        np.testing.assert_array_equal(decode_image_message(left).pixels, frame.left)
        np.testing.assert_array_equal(decode_image_message(right).pixels, frame.right)
        gt_msg = got[names["gt"]][i][1]
        gt, valid = M.decode_ground_truth(gt_msg, M.DISPARITY)
        np.testing.assert_array_equal(valid, frame.valid)
        np.testing.assert_array_equal(gt[valid], frame.disparity[frame.valid])
        assert gt_msg.min_disparity == 0.0 and gt_msg.header.frame_id == M.LEFT_FRAME
        # camera_info: fx, cx, cy from the generator, P_right[3] = -fx * baseline, zero distortion
        cal = frame.camera
        li, ri = got[names["left_info"]][i][1], got[names["right_info"]][i][1]
        assert li.distortion_model == "plumb_bob" and not np.any(li.d)
        np.testing.assert_allclose(ri.p, [cal.fx, 0, cal.cx + cal.doffs, -cal.fx * cal.baseline,
                                          0, cal.fx, cal.cy, 0, 0, 0, 1, 0])
        np.testing.assert_allclose(li.k, [cal.fx, 0, cal.cx, 0, cal.fx, cal.cy, 0, 0, 1])
        calib = StereoCalibration.from_infos(li, ri)
        assert calib.f == pytest.approx(cal.fx) and calib.t == pytest.approx(cal.baseline)


def test_gt_unknown_pixels_are_below_min_disparity() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (H, W, 3), np.uint8)
    gt = rng.uniform(0, 20, (H, W)).astype(np.float32)
    valid = rng.random((H, W)) > 0.3
    frame = SourceFrame(img, img, MOTORCYCLE_CAMERA, np.where(valid, gt, 0), valid, "x", 20)
    msgs = dict(frame_messages(frame, 5, topic_names("")))
    raw = M.decode_float_image(msgs["/gt/disparity"].image)
    assert np.all(raw[~valid] == -1.0) and np.all(raw[valid] == gt[valid])
    assert msgs["/gt/disparity"].min_disparity == 0.0


def test_motorcycle_calibration_matches_skimage_doc() -> None:
    """fx 994.978 px, baseline 193.001 mm, doffs 31.086 px (right principal point 342.279)."""
    cam = camera_from_calibration({"fx": 994.978, "cx": 311.193, "cy": 254.877, "baseline": 0.193001,
                                   "doffs": 31.086})
    assert cam == MOTORCYCLE_CAMERA
    p_right = MOTORCYCLE_CAMERA.projection("right")
    assert p_right[2] == pytest.approx(342.279) and p_right[3] == pytest.approx(-994.978 * 0.193001)
    # depth from the node's formula f t / (d + doffs) at d = 50 px
    calib = MOTORCYCLE_CAMERA.stereo()
    from lrcr_ros.ros.disparity_fields import depth_from_disparity

    z = depth_from_disparity(np.array([[50.0]], np.float32), calib)[0, 0]
    assert z == pytest.approx(994.978 * 0.193001 / (50 + 31.086), rel=1e-5)


def _write_pairs(folder: Path, n_left: int, n_right: int) -> None:
    rng = np.random.default_rng(1)
    for i in range(max(n_left, n_right)):
        img = rng.integers(0, 255, (H, W, 3), np.uint8)
        if i < n_left:
            cv2.imwrite(str(folder / f"{i:03d}_left.png"), img)
        if i < n_right:
            cv2.imwrite(str(folder / f"{i:03d}_right.png"), np.roll(img, -3, axis=1))


def test_pairs_source_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _write_pairs(tmp_path, 3, 3)
    bag = tmp_path / "pairs_bag"
    argv = ["--source", "pairs", "--left-glob", str(tmp_path / "*_left.png"), "--right-glob",
            str(tmp_path / "*_right.png"), "--fx", "200", "--baseline", "0.1", "--rate", "2", "--output", str(bag)]
    assert run_command("make_bag", argv) == 0
    got = read_back(bag)
    infos = got["/right/camera_info"]
    assert len(got["/left/image_rect"]) == 3 and "/gt/disparity" not in got
    np.testing.assert_allclose(infos[0][1].p, [200, 0, W / 2, -20, 0, 200, H / 2, 0, 0, 0, 1, 0])
    assert [M.stamp_ns(m.header) for _, m in got["/left/image_rect"]] == [int(START * 1e9) + k * 500_000_000
                                                                           for k in range(3)]
    left0 = cv2.cvtColor(cv2.imread(str(tmp_path / "000_left.png")), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(decode_image_message(got["/left/image_rect"][0][1]).pixels, left0)
    # an existing output is never replaced without --overwrite
    before = (bag / "metadata.yaml").read_bytes()
    assert run_command("make_bag", argv) == 2
    err = capsys.readouterr().err
    assert "exists already" in err and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert (bag / "metadata.yaml").read_bytes() == before
    assert run_command("make_bag", argv + ["--overwrite", "--frames", "2"]) == 0
    assert len(read_back(bag)["/left/image_rect"]) == 2
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".pairs_bag.tmp")]


def test_pairs_count_mismatch_and_missing_calibration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _write_pairs(tmp_path, 3, 2)
    base = ["--source", "pairs", "--left-glob", str(tmp_path / "*_left.png"), "--right-glob",
            str(tmp_path / "*_right.png"), "--output", str(tmp_path / "b")]
    assert run_command("make_bag", base + ["--fx", "100", "--baseline", "0.1"]) == 2
    assert "--left-glob matches 3 files but --right-glob matches 2" in capsys.readouterr().err
    assert run_command("make_bag", base) == 2
    assert "--fx" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_unwritable_frames_leave_no_output(tmp_path: Path) -> None:
    img = np.zeros((H, W, 3), np.uint8)
    bad = SourceFrame(img, img, MOTORCYCLE_CAMERA, np.zeros((H // 2, W), np.float32), np.ones((H // 2, W), bool))
    with pytest.raises(InputError, match="ground truth is 160x60 but the images are 160x120"):
        write_bag([bad], tmp_path / "b")
    assert list(tmp_path.iterdir()) == []


def test_sample_source_starts_with_motorcycle(tmp_path: Path) -> None:
    """The built-in sample: Motorcycle (741x500, real calibration and ground truth), then synthetic frames."""
    from lrcr_ros.bag import frame_sources as sources

    frames = list(sources.sample_frames())
    n_moto = sources.SAMPLE_MOTORCYCLE_FRAMES
    assert len(frames) == n_moto + sources.SAMPLE_SYNTHETIC_FRAMES
    assert all(f.left.shape == (500, 741, 3) and f.camera == MOTORCYCLE_CAMERA for f in frames[:n_moto])
    assert all(f.left.shape == (*sources.SAMPLE_SYNTHETIC_SIZE, 3) for f in frames[n_moto:])
    assert all(f.valid is not None and 0.5 < f.valid.mean() < 1.0 for f in frames[:n_moto])
    assert not np.array_equal(frames[n_moto].left, frames[n_moto + 1].left)  # a moving sequence, not a still


def test_kitti_and_middlebury_folders(tmp_path: Path) -> None:
    """Tiny fixtures in the real on-disk layouts, through the dataset readers, with their calibrations."""
    from lrcr_ros.data.formats import write_kitti_disparity, write_pfm

    rng = np.random.default_rng(3)
    kitti = tmp_path / "kitti" / "training"
    for sub in ("image_2", "image_3", "disp_occ_0", "calib_cam_to_cam"):
        (kitti / sub).mkdir(parents=True)
    gt = np.where(rng.random((H, W)) > 0.5, rng.uniform(1, 30, (H, W)), 0).astype(np.float32)
    for k in range(2):
        cv2.imwrite(str(kitti / "image_2" / f"00000{k}_10.png"), rng.integers(0, 255, (H, W, 3), np.uint8))
        cv2.imwrite(str(kitti / "image_3" / f"00000{k}_10.png"), rng.integers(0, 255, (H, W, 3), np.uint8))
        write_kitti_disparity(kitti / "disp_occ_0" / f"00000{k}_10.png", gt)
        (kitti / "calib_cam_to_cam" / f"00000{k}.txt").write_text(
            "P_rect_02: 721.5 0 609.6 44.86 0 721.5 172.9 0.2164 0 0 1 0.002746\n"
            "P_rect_03: 721.5 0 609.6 -339.5 0 721.5 172.9 2.2 0 0 1 0.002733\n")
    assert run_command("make_bag", ["--source", "kitti2015", "--root", str(tmp_path / "kitti"),
                                    "--output", str(tmp_path / "kb")]) == 0
    got = read_back(tmp_path / "kb")
    assert len(got["/left/image_rect"]) == 2
    ri = got["/right/camera_info"][0][1]
    assert StereoCalibration.from_infos(None, ri).t == pytest.approx((44.86 + 339.5) / 721.5)
    disp, valid = M.decode_ground_truth(got["/gt/disparity"][1][1], M.DISPARITY)
    np.testing.assert_array_equal(valid, gt > 0)
    np.testing.assert_allclose(disp[valid], gt[gt > 0], atol=1 / 256)

    scene = tmp_path / "mb" / "Toy-perfect"
    scene.mkdir(parents=True)
    cv2.imwrite(str(scene / "im0.png"), rng.integers(0, 255, (2 * H, 2 * W, 3), np.uint8))
    cv2.imwrite(str(scene / "im1.png"), rng.integers(0, 255, (2 * H, 2 * W, 3), np.uint8))
    full = np.full((2 * H, 2 * W), 40.0, np.float32)
    full[:10] = np.inf
    write_pfm(scene / "disp0GT.pfm", full)
    (scene / "calib.txt").write_text("cam0=[1000 0 120.5; 0 1000 90.5; 0 0 1]\ncam1=[1000 0 150.5; 0 1000 90.5; 0 0 1]\n"
                                     "doffs=30\nbaseline=150.0\nwidth=320\nheight=240\nndisp=64\n")
    assert run_command("make_bag", ["--source", "middlebury2014", "--root", str(tmp_path / "mb"), "--resize", "0.5",
                                    "--storage", "sqlite3", "--output", str(tmp_path / "mbb")]) == 0
    got = read_back(tmp_path / "mbb")
    img = got["/left/image_rect"][0][1]
    assert (img.height, img.width) == (H, W)
    li, ri = got["/left/camera_info"][0][1], got["/right/camera_info"][0][1]
    assert li.p[0] == pytest.approx(500.0) and li.p[2] == pytest.approx(60.0)  # (120.5 + 0.5) / 2 - 0.5
    assert ri.p[2] - li.p[2] == pytest.approx(15.0) and ri.p[3] == pytest.approx(-500.0 * 0.15)
    disp, valid = M.decode_ground_truth(got["/gt/disparity"][0][1], M.DISPARITY)
    assert not valid[:5].any() and valid[5:].all() and np.all(disp[valid] == 20.0)  # 40 px at half size
    assert got["/gt/disparity"][0][1].max_disparity == pytest.approx(32.0)


@pytest.mark.parametrize("fmt", ["png", "jpeg"])
def test_compressed_image_format_writes_image_transport_topics(tmp_path: Path, fmt: str) -> None:
    frames = synthetic_frames(2)
    write_bag(frames, tmp_path / "bag", prefix="robot/stereo", image_format=fmt)
    got = read_back(tmp_path / "bag")
    types = got["__types__"]
    assert types["/robot/stereo/left/image_rect/compressed"] == M.COMPRESSED_IMAGE
    assert types["/robot/stereo/right/image_rect/compressed"] == M.COMPRESSED_IMAGE
    assert "/robot/stereo/left/image_rect" not in types and types["/robot/stereo/left/camera_info"] == M.CAMERA_INFO
    for (_, msg), frame in zip(got["/robot/stereo/left/image_rect/compressed"], frames):
        assert msg.format == f"rgb8; {fmt} compressed bgr8"
        decoded = decode_image_message(msg)
        rgb = decoded.pixels[:, :, ::-1]
        assert decoded.channel_order == "bgr"
        if fmt == "png":
            assert np.array_equal(rgb, frame.left)  # lossless
        else:
            assert np.abs(rgb.astype(int) - frame.left.astype(int)).mean() < 12  # noisy textures, JPEG q 95
    with pytest.raises(InputError, match="--image-format must be one of raw, png, jpeg"):
        write_bag(frames, tmp_path / "bad", image_format="webp")
    with pytest.raises(InputError, match="JPEG holds 8-bit images only"):
        M.compressed_image_message(np.zeros((4, 4), np.uint16), 0, "f", "jpeg")
