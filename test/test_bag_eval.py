"""bag_eval: the same numbers as StereoPipeline + lrcr_ros.eval.metrics on the same frames, and the node's
topics in the output bag."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lrcr_ros.bag import messages as M
from lrcr_ros.bag.bag_eval import evaluate_bag
from lrcr_ros.bag.bag_reader import open_bag
from lrcr_ros.bag.frame_sources import synthetic_frames
from lrcr_ros.bag.make_bag import write_bag
from lrcr_ros.eval.metrics import disparity_metrics, pooled_metrics
from lrcr_ros.eval.sgbm import sgbm_disparity
from lrcr_ros.pipeline import StereoPipeline
from lrcr_ros.ros.disparity_fields import depth_from_disparity, valid_window
from lrcr_ros.ros.outputs import PipelineFacts, disparity_fields

from ros_harness import write_tiny_preset

H, W, N = 120, 160, 3


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict:
    torch.set_num_threads(1)
    folder = tmp_path_factory.mktemp("bag_eval")
    preset = write_tiny_preset(folder)
    frames = list(synthetic_frames(N, 11, H, W, 16))
    bag = folder / "in_bag"
    write_bag(frames, bag, prefix="/cam", rate=5.0)
    out = folder / "eval"
    report = evaluate_bag(bag, out, model=str(preset), progress=False)
    return {"folder": folder, "preset": preset, "frames": frames, "bag": bag, "out": out, "report": report}


def test_numbers_equal_direct_pipeline_and_metrics(setup: dict) -> None:
    pipe = StereoPipeline.from_model(str(setup["preset"]))
    report = setup["report"]
    max_pixels = disparity_fields(PipelineFacts.of(pipe, *setup["frames"][0].left.shape[:2])).max_pixels
    direct, direct_sgbm = [], []
    for i, frame in enumerate(setup["frames"]):
        result = pipe(frame.left, frame.right, keep_steps=True)
        m = disparity_metrics(result.disparity, frame.disparity, frame.valid, d1=True)
        got = report["per_frame"][i]["model"]
        for k in ("epe", "bad1", "bad2", "bad3", "bad5", "d1", "holes", "pixels"):
            assert got[k] == pytest.approx(m[k], abs=1e-9), (i, k)
        sg = sgbm_disparity(frame.left, frame.right, max_pixels)
        assert report["per_frame"][i]["sgbm"]["bad2"] == pytest.approx(
            disparity_metrics(sg, frame.disparity, frame.valid)["bad2"], abs=1e-9)
        direct.append((result.disparity, frame.disparity, frame.valid))
        direct_sgbm.append((sg, frame.disparity, frame.valid))
    overall = pooled_metrics(direct, d1=True)
    for k in ("epe", "bad2", "bad3", "d1", "pixels"):
        assert report["overall"]["model"][k] == pytest.approx(overall[k], abs=1e-9)
    assert report["overall"]["sgbm"]["epe"] == pytest.approx(pooled_metrics(direct_sgbm)["epe"], abs=1e-9)
    assert report["per_step"][0]["metrics"]["epe"] == pytest.approx(overall["epe"], abs=1e-9)
    assert report["frames"]["evaluated"] == N and report["frames"]["with_gt"] == N
    assert report["overall"]["model"]["pixels"] == int(sum(f.valid.sum() for f in setup["frames"]))


def test_output_bag_has_the_node_topics(setup: dict) -> None:
    pipe = StereoPipeline.from_model(str(setup["preset"]))
    fields = disparity_fields(PipelineFacts.of(pipe, *setup["frames"][0].left.shape[:2]))
    with open_bag(setup["out"] / "bag") as bag:
        assert bag.topics == {"/cam/disparity": M.DISPARITY, "/cam/attention": M.IMAGE,
                              "/cam/right/disparity": M.DISPARITY, "/cam/right/attention": M.IMAGE,
                              "/cam/depth": M.IMAGE}
        msgs: dict[str, list] = {}
        for topic, log_time, raw in bag.messages(set(bag.topics)):
            msg = M.deserialize(raw, bag.topics[topic])
            assert log_time == M.stamp_ns(msg.header)
            msgs.setdefault(topic, []).append(msg)
    stamps = [1_700_000_000_000_000_000 + k * 200_000_000 for k in range(N)]
    for topic, items in msgs.items():
        assert [M.stamp_ns(m.header) for m in items] == stamps, topic
    frame, disp_msg = setup["frames"][0], msgs["/cam/disparity"][0]
    result = pipe(frame.left, frame.right)
    assert disp_msg.header.frame_id == M.LEFT_FRAME and msgs["/cam/right/disparity"][0].header.frame_id == M.RIGHT_FRAME
    assert disp_msg.f == pytest.approx(frame.camera.fx) and disp_msg.t == pytest.approx(frame.camera.baseline)
    assert (disp_msg.min_disparity, disp_msg.max_disparity) == (fields.min_disparity, fields.max_disparity)
    assert disp_msg.delta_d == pytest.approx(pipe.delta_d)
    win = valid_window(H, W, fields.max_pixels)
    assert (disp_msg.valid_window.x_offset, disp_msg.valid_window.width) == (win.x_offset, win.width)
    np.testing.assert_array_equal(M.decode_float_image(disp_msg.image), result.disparity)
    np.testing.assert_array_equal(M.decode_float_image(msgs["/cam/attention"][0]), result.attention)
    depth = M.decode_float_image(msgs["/cam/depth"][0])
    np.testing.assert_allclose(depth, depth_from_disparity(result.disparity, frame.camera.stereo()), rtol=1e-6)


def test_report_and_figures(setup: dict) -> None:
    out: Path = setup["out"]
    data = json.loads((out / "report.json").read_text())
    assert data["mask"].startswith("pixels with known ground truth")
    assert data["timings"]["model_total_ms"]["count"] == N and data["timings"]["frames_per_second"] > 0
    md = (out / "report.md").read_text()
    assert "| tiny |" in md and "StereoSGBM" in md and "## Per recurrent step" in md
    assert f"{data['overall']['model']['epe']:.2f}" in md
    for name in ("montage.png", "error_per_frame.png", "disparity_0000.png"):
        png = out / name
        assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".eval.tmp")]


def test_bag_without_ground_truth_reports_timings(setup: dict, tmp_path: Path) -> None:
    frames = list(synthetic_frames(2, 3, H, W, 16))
    for f in frames:
        f.disparity = f.valid = None
    write_bag(frames, tmp_path / "nogt", storage="sqlite3")
    report = evaluate_bag(tmp_path / "nogt", tmp_path / "out", model=str(setup["preset"]), progress=False,
                          sgbm=False)
    assert report["frames"]["evaluated"] == 2 and report["frames"]["with_gt"] == 0
    assert report["overall"]["model"] is None and report["timings"]["model_total_ms"]["count"] == 2
    assert (tmp_path / "out" / "time_per_frame.png").exists()


def test_a_png_compressed_bag_gives_the_raw_bags_numbers(setup: dict, tmp_path: Path) -> None:
    """image_transport's compressed topics (lossless PNG) are found, decoded and scored like raw images."""
    frames = list(synthetic_frames(N, 11, H, W, 16))
    write_bag(frames, tmp_path / "raw", prefix="/robot/stereo")
    write_bag(frames, tmp_path / "png", prefix="/robot/stereo", image_format="png")
    raw = evaluate_bag(tmp_path / "raw", tmp_path / "raw_eval", model=str(setup["preset"]), progress=False)
    png = evaluate_bag(tmp_path / "png", tmp_path / "png_eval", model=str(setup["preset"]), progress=False)
    assert png["topics"]["left"] == "/robot/stereo/left/image_rect/compressed"
    assert png["topics"]["left_info"] == "/robot/stereo/left/camera_info"
    assert png["overall"]["model"] == raw["overall"]["model"] and png["frames"]["evaluated"] == N
