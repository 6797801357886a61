"""bag_replay over real DDS: one output per answered input with matching stamps, the same numbers as bag_eval,
drops accounted for, and a clear message when there is no node."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from lrcr_ros.bag import messages as M
from lrcr_ros.bag.bag_eval import evaluate_bag
from lrcr_ros.bag.bag_reader import open_bag
from lrcr_ros.bag.bag_replay import replay_bag
from lrcr_ros.bag.frame_sources import synthetic_frames
from lrcr_ros.bag.make_bag import write_bag
from lrcr_ros.bag.replay_dds import StereoNodeProcess, replay_params, write_params_file
from lrcr_ros.errors import InputError

from ros_harness import environ_set, write_tiny_preset

DOMAIN_ID = 64
H, W, N = 96, 128, 4


@pytest.fixture(scope="module", autouse=True)
def ros_domain() -> None:
    with environ_set(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", OMP_NUM_THREADS="1"):
        yield


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict:
    import torch

    torch.set_num_threads(1)
    folder = tmp_path_factory.mktemp("replay")
    preset = write_tiny_preset(folder)
    bag = folder / "in"
    write_bag(synthetic_frames(N, 21, H, W, 16), bag, prefix="/robot/stereo", rate=2.0)
    offline = evaluate_bag(bag, folder / "offline", model=str(preset), progress=False)
    live = replay_bag(bag, folder / "live", model=str(preset), lockstep=True, threads=1, progress=False,
                      startup_timeout=120.0)
    return {"folder": folder, "preset": preset, "bag": bag, "offline": offline, "live": live}


def recorded(path: Path) -> dict[str, list[object]]:
    out: dict[str, list[object]] = {}
    with open_bag(path) as b:
        for topic, _, raw in b.messages(set(b.topics)):
            out.setdefault(topic, []).append(M.deserialize(raw, b.topics[topic]))
    return out


def test_live_node_agrees_with_bag_eval(setup: dict) -> None:
    live, offline = setup["live"], setup["offline"]
    assert live["frames"]["published"] == N and live["frames"]["answered"] == N and live["frames"]["dropped"] == []
    assert [f["stamp_ns"] for f in live["per_frame"]] == [f["stamp_ns"] for f in offline["per_frame"]]
    for a, b in zip(live["per_frame"], offline["per_frame"]):
        for k in ("epe", "bad1", "bad2", "bad3", "d1", "pixels"):
            assert a["model"][k] == pytest.approx(b["model"][k], abs=1e-6), (a["index"], k)
        assert a["sgbm"]["epe"] == pytest.approx(b["sgbm"]["epe"], abs=1e-9)
        assert a["latency_ms"] > 0
    assert live["overall"]["model"]["bad2"] == pytest.approx(offline["overall"]["model"]["bad2"], abs=1e-6)
    assert live["timings"]["latency_ms"]["count"] == N
    assert (setup["folder"] / "live" / "stereo_node.log").exists()
    assert (setup["folder"] / "live" / "montage.png").exists()


def test_recorded_outputs_match_the_offline_bag_field_by_field(setup: dict) -> None:
    live = recorded(setup["folder"] / "live" / "bag")
    offline = recorded(setup["folder"] / "offline" / "bag")
    assert set(live) == set(offline) == {f"/robot/stereo/{t}" for t in
                                         ("disparity", "attention", "right/disparity", "right/attention", "depth")}
    for topic in live:
        stamps = [M.stamp_ns(m.header) for m in live[topic]]
        assert stamps == [M.stamp_ns(m.header) for m in offline[topic]], topic  # one output per input
        for a, b in zip(live[topic], offline[topic]):
            assert a.header.frame_id == b.header.frame_id
            if topic.endswith("disparity"):
                for field in ("f", "t", "min_disparity", "max_disparity", "delta_d"):
                    assert getattr(a, field) == pytest.approx(getattr(b, field)), field
                assert (a.valid_window.x_offset, a.valid_window.width, a.valid_window.height) == \
                    (b.valid_window.x_offset, b.valid_window.width, b.valid_window.height)
                a, b = a.image, b.image
            np.testing.assert_allclose(M.decode_float_image(a), M.decode_float_image(b), atol=1e-4, equal_nan=True)


def test_paced_replay_into_a_running_node_accounts_for_drops(setup: dict) -> None:
    folder = setup["folder"]
    params = write_params_file(folder / "running.yaml", replay_params(str(setup["preset"]), None, 1, "cpu"))
    node = StereoNodeProcess(params, "/robot/stereo", folder / "running.log")
    try:
        report = replay_bag(setup["bag"], folder / "paced", use_running_node=True, rate_scale=20.0,
                            progress=False, startup_timeout=120.0, output_timeout=30.0, sgbm=False)
    finally:
        node.stop()
    f = report["frames"]
    assert f["published"] == N and f["answered"] + len(f["dropped"]) == N and f["answered"] >= 1
    out = recorded(folder / "paced" / "bag")
    stamps = [M.stamp_ns(m.header) for m in out["/robot/stereo/disparity"]]
    assert len(stamps) == len(set(stamps)) == f["answered"]  # exactly one output per answered input
    inputs = {f_["stamp_ns"] for f_ in setup["offline"]["per_frame"]}
    assert set(stamps) <= inputs
    by_stamp = {p["stamp_ns"]: p for p in setup["offline"]["per_frame"]}
    for frame in report["per_frame"]:
        assert frame["model"]["epe"] == pytest.approx(by_stamp[frame["stamp_ns"]]["model"]["epe"], abs=1e-6)


def test_no_running_node_is_one_clear_message(setup: dict, tmp_path: Path) -> None:
    start = time.monotonic()
    with pytest.raises(InputError, match="no running stereo_node found in namespace /nobody"):
        replay_bag(setup["bag"], tmp_path / "x", use_running_node=True, node_namespace="/nobody",
                   startup_timeout=2.0, progress=False)
    assert time.monotonic() - start < 30 and not (tmp_path / "x").exists()
    bag = tmp_path / "png"
    write_bag(synthetic_frames(1, 21, H, W, 16), bag, image_format="png")
    with pytest.raises(InputError, match="/nobody/left/image_rect/compressed.*start one with "
                                         "image_transport:=compressed"):
        replay_bag(bag, tmp_path / "y", use_running_node=True, node_namespace="/nobody", startup_timeout=2.0,
                   progress=False)


def test_node_that_cannot_start_is_one_clear_message(setup: dict, tmp_path: Path) -> None:
    with pytest.raises(InputError) as err:
        replay_bag(setup["bag"], tmp_path / "y", model="no_such_preset", startup_timeout=120.0, progress=False)
    text = str(err.value)
    assert text.startswith("stereo_node exited (code") and "no_such_preset" in text
    assert not (tmp_path / "y").exists()


def test_replay_of_the_jazzy_recorder_fixture_agrees_with_bag_eval(setup: dict, tmp_path: Path) -> None:
    """The committed bag in the Jazzy recorder's layout (test/fixtures/jazzy_stereo) through a live node."""
    fixture = Path(__file__).resolve().parent / "fixtures" / "jazzy_stereo"
    offline = evaluate_bag(fixture, tmp_path / "offline", model=str(setup["preset"]), progress=False)
    live = replay_bag(fixture, tmp_path / "live", model=str(setup["preset"]), lockstep=True, threads=1,
                      progress=False, startup_timeout=120.0)
    f = live["frames"]
    assert (f["published"], f["answered"], f["dropped"]) == (3, 3, []) and live["notes"][0].startswith(
        "node started by bag_replay in namespace /stereo")
    assert [p["stamp_ns"] for p in live["per_frame"]] == [p["stamp_ns"] for p in offline["per_frame"]]
    for a, b in zip(live["per_frame"], offline["per_frame"]):
        for k in ("epe", "bad2", "d1", "pixels"):
            assert a["model"][k] == pytest.approx(b["model"][k], abs=1e-6), (a["index"], k)
    out = recorded(tmp_path / "live" / "bag")
    assert [M.stamp_ns(m.header) for m in out["/stereo/disparity"]] == [p["stamp_ns"] for p in offline["per_frame"]]


def test_a_compressed_bag_goes_to_the_node_over_its_compressed_transport(setup: dict, tmp_path: Path) -> None:
    """CompressedImage topics are replayed as they are, to a node started with image_transport: compressed."""
    bag = tmp_path / "png"
    write_bag(synthetic_frames(2, 21, H, W, 16), bag, prefix="/robot/stereo", image_format="png")
    live = replay_bag(bag, tmp_path / "live", model=str(setup["preset"]), lockstep=True, threads=1,
                      progress=False, startup_timeout=120.0)
    assert live["frames"]["answered"] == 2 and live["frames"]["dropped"] == []
    offline = evaluate_bag(bag, tmp_path / "offline", model=str(setup["preset"]), progress=False)
    for a, b in zip(live["per_frame"], offline["per_frame"], strict=True):
        assert a["model"]["bad2"] == pytest.approx(b["model"]["bad2"], abs=1e-6)
    params = (tmp_path / "live" / "stereo_node_params.yaml").read_text()
    assert "image_transport: compressed" in params
    assert "/robot/stereo/left/image_rect/compressed" in (tmp_path / "live" / "stereo_node.log").read_text()
