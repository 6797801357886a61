"""bag_eval and bag_replay --rectify: a bag of raw (distorted) images with their camera_info gives what the
rectified bag gives, the live node rectifying exactly as bag_eval does."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lrcr_ros.bag import messages as M
from lrcr_ros.bag.bag_eval import evaluate_bag
from lrcr_ros.bag.bag_replay import replay_bag
from lrcr_ros.bag.bag_writer import BagWriter
from lrcr_ros.bag.frame_sources import synthetic_frames
from lrcr_ros.bag.make_bag import frame_messages, topic_names, write_bag
from lrcr_ros.errors import InputError

from ros_harness import distorted_view, environ_set, write_tiny_preset

DOMAIN_ID = 74
H, W, N = 96, 128, 2
D = np.array([-0.15, 0.02, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict:
    import torch

    torch.set_num_threads(1)
    folder = tmp_path_factory.mktemp("rectify")
    frames = list(synthetic_frames(N, 7, H, W, 16))
    write_bag(frames, folder / "rect", rate=2.0)
    names = topic_names("")
    with BagWriter(folder / "raw") as w:  # the same frames as a camera with barrel distortion records them
        for i, frame in enumerate(frames):
            stamp = int(1.7e18) + i * 500_000_000
            for topic, msg in frame_messages(frame, stamp, names):
                if topic.endswith("camera_info"):
                    msg.d = D.copy()
                    k = msg.k.reshape(3, 3)
                elif topic.endswith("image_rect"):
                    pixels = frame.left if topic.startswith("/left") else frame.right
                    msg = M.image_message(distorted_view(np.asarray(pixels), k, D), stamp, msg.header.frame_id)
                    topic = topic.replace("image_rect", "image_raw")
                w.write(topic, msg, stamp)
    return {"folder": folder, "preset": str(write_tiny_preset(folder))}


def test_rectified_raw_bag_scores_like_the_rectified_one_and_unrectified_worse(bags: dict) -> None:
    f, preset = bags["folder"], bags["preset"]
    rect = evaluate_bag(f / "rect", f / "e_rect", model=preset, progress=False)
    fixed = evaluate_bag(f / "raw", f / "e_fixed", model=preset, progress=False, rectify=True,
                         left="/left/image_raw")
    as_is = evaluate_bag(f / "raw", f / "e_as_is", model=preset, progress=False, left="/left/image_raw")
    assert fixed["topics"]["right"] == "/right/image_raw" and fixed["frames"]["evaluated"] == N
    bad2 = {k: r["overall"]["model"]["bad2"] for k, r in (("rect", rect), ("fixed", fixed), ("as_is", as_is))}
    # resampling twice (distorting here, rectifying there) blurs the synthetic noise textures, so not equal;
    # with D = 0 all three are equal to the last digit
    assert abs(bad2["fixed"] - bad2["rect"]) < 0.5 * (bad2["as_is"] - bad2["rect"]), bad2


def test_replay_rectifies_in_the_node_exactly_as_bag_eval_does(bags: dict) -> None:
    f, preset = bags["folder"], bags["preset"]
    with environ_set(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"):
        live = replay_bag(f / "raw", f / "live", model=preset, lockstep=True, threads=1, progress=False,
                          startup_timeout=120.0, rectify=True, left="/left/image_raw")
    offline = evaluate_bag(f / "raw", f / "offline", model=preset, progress=False, rectify=True,
                           left="/left/image_raw")
    assert live["frames"]["answered"] == N
    for a, b in zip(live["per_frame"], offline["per_frame"], strict=True):
        assert a["model"]["bad2"] == pytest.approx(b["model"]["bad2"], abs=1e-6)
    assert "rectify: true" in (f / "live" / "stereo_node_params.yaml").read_text()


def test_rectify_without_camera_info_is_one_clear_error(tmp_path: Path, bags: dict) -> None:
    frame = next(iter(synthetic_frames(1, 7, H, W, 16)))
    with BagWriter(tmp_path / "noinfo") as w:
        for topic, msg in frame_messages(frame, int(1.7e18), topic_names("")):
            if not topic.endswith("camera_info"):
                w.write(topic, msg, int(1.7e18))
    with pytest.raises(InputError, match="--rectify needs the left and right camera_info"):
        evaluate_bag(tmp_path / "noinfo", tmp_path / "o", model=bags["preset"], progress=False, rectify=True)
    assert not (tmp_path / "o").exists()


def test_raw_topics_keep_their_namespace_and_camera_infos(tmp_path: Path) -> None:
    from lrcr_ros.bag.bag_reader import open_bag
    from lrcr_ros.bag.stereo_frames import resolve_topics

    frame = next(iter(synthetic_frames(1, 7, H, W, 16)))
    with BagWriter(tmp_path / "ns") as w:
        for topic, msg in frame_messages(frame, int(1.7e18), topic_names("/robot")):
            w.write(topic.replace("image_rect", "image_raw"), msg, int(1.7e18))
    with open_bag(tmp_path / "ns") as b:
        topics = resolve_topics(b, left="/robot/left/image_raw")
    assert (topics.right, topics.namespace) == ("/robot/right/image_raw", "/robot")
    assert (topics.left_info, topics.right_info, topics.gt) == ("/robot/left/camera_info", "/robot/right/camera_info",
                                                                "/robot/gt/disparity")
