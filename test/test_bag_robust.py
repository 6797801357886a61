"""Robust bag I/O: every failure is one clear message; a recording cut off mid-write is read to its last whole
message; frames without a partner are reported and skipped; outputs are never replaced silently."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from lrcr_ros.bag import messages as M
from lrcr_ros.bag.bag_eval import evaluate_bag
from lrcr_ros.bag.bag_reader import open_bag
from lrcr_ros.bag.bag_writer import BagWriter
from lrcr_ros.bag.frame_sources import SourceFrame, synthetic_frames
from lrcr_ros.bag.make_bag import frame_messages, topic_names, write_bag
from lrcr_ros.bag.mcap_salvage import SalvageReader
from lrcr_ros.bag.stereo_frames import iter_frames, plan_frames, resolve_topics
from lrcr_ros.cli import run_command
from lrcr_ros.errors import InputError

from ros_harness import write_tiny_preset

H, W = 96, 128
T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def frames() -> list[SourceFrame]:
    torch.set_num_threads(1)
    return list(synthetic_frames(4, 2, H, W, 16))


@pytest.fixture(scope="module")
def preset(tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(write_tiny_preset(tmp_path_factory.mktemp("preset"), median=False))


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory, frames: list[SourceFrame]) -> Path:
    path = tmp_path_factory.mktemp("bags") / "good"
    write_bag(frames, path, rate=10.0)
    return path


def all_messages(path: Path) -> list[tuple[str, int, bytes]]:
    with open_bag(path) as b:
        return list(b.messages(set(b.topics)))


# -- topics -------------------------------------------------------------------------------------------------
def test_missing_topic_lists_the_bags_topics(bag: Path) -> None:
    with open_bag(bag) as b:
        with pytest.raises(InputError) as err:
            resolve_topics(b, left="/camera/left/image_raw")
    text = str(err.value)
    assert "topic /camera/left/image_raw is not in bag" in text and "--left-topic" in text
    assert "/left/image_rect (sensor_msgs/msg/Image, 4 msgs)" in text and "/gt/disparity" in text


def test_missing_default_topic_and_cli_message(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with BagWriter(tmp_path / "other") as w:
        w.write("/chatter", M.image_message(np.zeros((4, 4), np.uint8), T0, "x"), T0)
    assert run_command("bag_eval", ["--bag", str(tmp_path / "other"), "--output", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "/chatter" in err
    assert "no .../left/image_rect Image (or .../left/image_rect/compressed CompressedImage) topic" in err
    assert not (tmp_path / "o").exists()


def test_wrong_message_type(bag: Path) -> None:
    with open_bag(bag) as b:
        with pytest.raises(InputError, match="topic /gt/disparity .* has type stereo_msgs/msg/DisparityImage; "
                                             "expected sensor_msgs/msg/Image"):
            resolve_topics(b, left="/gt/disparity", right="/right/image_rect")
        with pytest.raises(InputError, match="expected stereo_msgs/msg/DisparityImage or sensor_msgs/msg/Image"):
            resolve_topics(b, gt="left/camera_info")


def test_compressed_topics_mixed_with_raw_and_an_undecodable_frame(tmp_path: Path, frames: list[SourceFrame]) -> None:
    names = topic_names("", "png")
    with BagWriter(tmp_path / "mixed") as w:
        for i, frame in enumerate(frames[:2]):
            stamp = T0 + i * 10**8
            for topic, msg in frame_messages(frame, stamp, names, "png"):
                if topic == "/left/image_rect/compressed" and i == 1:
                    msg = M._t(M.COMPRESSED_IMAGE)(header=msg.header, format="png",
                                                   data=np.frombuffer(b"truncated", np.uint8))
                w.write(topic, msg, stamp)
            w.write("/right/image_rect", M.image_message(frame.right, stamp, M.RIGHT_FRAME), stamp)
    with open_bag(tmp_path / "mixed") as b:
        topics = resolve_topics(b)  # the compressed left, its compressed sibling and the plain camera_infos
        assert (topics.left, topics.right) == ("/left/image_rect/compressed", "/right/image_rect/compressed")
        assert (topics.left_info, topics.right_info) == ("/left/camera_info", "/right/camera_info")
        with pytest.raises(InputError, match="is sensor_msgs/msg/CompressedImage but /right/image_rect is "
                                             "sensor_msgs/msg/Image: choose left and right topics of one transport"):
            resolve_topics(b, right="/right/image_rect")
        plan = plan_frames(b, topics)
        good, bad = list(iter_frames(b, plan))
    assert good.error is None and np.array_equal(good.left[:, :, ::-1], frames[0].left)
    assert bad.error is not None and "is not a JPEG or PNG" in bad.error and "9 bytes" in bad.error


# -- unreadable and cut-off bags --------------------------------------------------------------------------------
def test_unreadable_bags(tmp_path: Path) -> None:
    cases = {}
    cases["missing"] = tmp_path / "nope"
    (tmp_path / "empty").mkdir()
    cases["empty"] = tmp_path / "empty"
    (tmp_path / "garbage").mkdir()
    (tmp_path / "garbage" / "garbage.mcap").write_bytes(os.urandom(3000))
    cases["garbage"] = tmp_path / "garbage"
    (tmp_path / "notes.txt").write_text("hello")
    cases["text"] = tmp_path / "notes.txt"
    (tmp_path / "db").mkdir()
    (tmp_path / "db" / "db.db3").write_bytes(b"SQLite format 3\x00" + os.urandom(2000))
    cases["sqlite"] = tmp_path / "db"
    expected = {"missing": "does not exist", "empty": "no metadata.yaml and no .mcap or .db3 file",
                "garbage": "is unreadable", "text": "is not a rosbag2", "sqlite": "is unreadable"}
    for name, path in cases.items():
        with pytest.raises(InputError) as err:
            open_bag(path)
        assert expected[name] in str(err.value), (name, str(err.value))
        assert "\n" not in str(err.value)


def _cut_after(path: Path, raw: bytes, extra: int) -> bytes:
    data = path.read_bytes()
    end = data.index(raw) + len(raw)
    return data[: end + extra]


@pytest.mark.parametrize("keep_metadata", [True, False])
def test_truncated_mcap_is_read_to_its_last_whole_message(tmp_path: Path, frames: list[SourceFrame],
                                                          keep_metadata: bool) -> None:
    src = tmp_path / "src"
    write_bag(frames, src, rate=10.0)
    original = all_messages(src)
    # 5 messages per frame (left_info, right_info, left, right, gt): keep 13 = frames 0 and 1 and frame 2's infos
    # and left image, cut 5 bytes into the next record (frame 2's right image)
    k = 13
    cut = _cut_after(src / "src.mcap", original[k - 1][2], 5)
    bag = tmp_path / "cut"
    bag.mkdir()
    (bag / "cut.mcap").write_bytes(cut)
    if keep_metadata:  # stale metadata naming the file, as a recorder that died leaves it
        (bag / "metadata.yaml").write_text((src / "metadata.yaml").read_text().replace("src.mcap", "cut.mcap"))
    with open_bag(bag) as b:
        assert any("recording was not finished" in n for n in b.notes)
        got = list(b.messages(set(b.topics)))
        assert [(t, raw) for t, _, raw in got] == [(t, raw) for t, _, raw in original[:k]]
        topics = resolve_topics(b)
        plan = plan_frames(b, topics)
        assert plan.stamps == [T0, T0 + 100_000_000]  # frame 2 lost its right image with the cut
        assert plan.left_only == [T0 + 200_000_000]
        decoded = list(iter_frames(b, plan))
    np.testing.assert_array_equal(decoded[1].left, frames[1].left)
    np.testing.assert_array_equal(decoded[1].gt[decoded[1].gt_valid], frames[1].disparity[frames[1].valid])


def noisy_frames(count: int, height: int, width: int, camera) -> list[SourceFrame]:
    """``count`` frames of seeded noise (incompressible: zstd chunks as large as the images)."""
    rng = np.random.default_rng(0)
    return [SourceFrame(rng.integers(0, 255, (height, width, 3), np.uint8),
                        rng.integers(0, 255, (height, width, 3), np.uint8), camera) for _ in range(count)]


def write_zstd_bag(path: Path, frames: list[SourceFrame]) -> list:
    """``frames`` as an mcap bag with zstd-compressed chunks, 0.1 s apart (as rosbag2's mcap writer compresses);
    returns all its messages."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    conns: dict[str, object] = {}
    names = topic_names("")
    for i, frame in enumerate(frames):
        for topic, msg in frame_messages(frame, T0 + i * 10**8, names):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=M.typestore())
            writer.write(conns[topic], T0 + i * 10**8, M.serialize(msg))
    writer.close()
    return all_messages(path)


def test_truncated_zstd_chunks_keep_whole_messages(tmp_path: Path, frames: list[SourceFrame]) -> None:
    """rosbag2's mcap writer compresses chunks with zstd: a cut-off compressed chunk yields its whole prefix."""
    path = tmp_path / "z"
    original = write_zstd_bag(path, noisy_frames(8, 240, 320, frames[0].camera))
    data = (path / "z.mcap").read_bytes()
    (path / "z.mcap").write_bytes(data[: int(len(data) * 0.75)])
    (path / "metadata.yaml").unlink()
    scan = SalvageReader(path / "z.mcap")
    assert not scan.complete and 0 < sum(scan.message_counts.values()) < len(original)
    got = list(scan.messages())
    assert [raw for _, _, raw in got] == [raw for _, _, raw in original[: len(got)]]


def test_cut_off_zstd_chunk_recovers_its_whole_messages(tmp_path: Path, frames: list[SourceFrame]) -> None:
    """Pins the zstd salvage path: a bag of one zstd chunk (6 noisy 160x120 frames, 24 messages) cut at half its
    size; every message recovered comes out of the cut-off chunk itself, exactly the original's first 14."""
    path = tmp_path / "z"
    original = write_zstd_bag(path, noisy_frames(6, 120, 160, frames[0].camera))
    data = (path / "z.mcap").read_bytes()
    assert len(original) == 24 and data.count(b"zstd") == 2  # one chunk: its record and its index name zstd
    (path / "metadata.yaml").unlink()
    (path / "z.mcap").write_bytes(data[: len(data) // 2])
    scan = SalvageReader(path / "z.mcap")
    assert not scan.complete and scan.stopped_at == data.index(b"zstd") - 4 - 28 - 9  # at the chunk's start
    assert scan.message_counts == {"/left/camera_info": 4, "/right/camera_info": 4, "/left/image_rect": 3,
                                   "/right/image_rect": 3}
    with open_bag(path) as b:
        assert any("recording was not finished" in n and "read the 14 whole messages" in n for n in b.notes)
        got = list(b.messages(set(b.topics)))
        plan = plan_frames(b, resolve_topics(b))
    assert [(t, raw) for t, _, raw in got] == [(t, raw) for t, _, raw in original[:14]]
    assert plan.stamps == [T0, T0 + 10**8, T0 + 2 * 10**8] and (plan.left_count, plan.right_count) == (3, 3)


def test_bag_without_metadata_sqlite(tmp_path: Path, frames: list[SourceFrame]) -> None:
    write_bag(frames[:2], tmp_path / "s", storage="sqlite3")
    (tmp_path / "s" / "metadata.yaml").unlink()
    with open_bag(tmp_path / "s") as b:
        assert b.storage == "sqlite3" and any("no metadata.yaml" in n for n in b.notes)
        plan = plan_frames(b, resolve_topics(b))
        assert len(plan.stamps) == 2
    with open_bag(tmp_path / "s" / "s.db3") as b:  # the storage file on its own
        assert b.counts["/left/image_rect"] == 2


# -- frames ---------------------------------------------------------------------------------------------------
def _write_custom(path: Path, frames: list[SourceFrame], skip: set[tuple[int, str]] = frozenset(),
                  big_endian: bool = False, stamp_shift: dict[tuple[int, str], int] | None = None,
                  replace: dict[tuple[int, str], object] | None = None) -> None:
    names = topic_names("")
    roles = {v: k for k, v in names.items()}
    with BagWriter(path) as w:
        for i, frame in enumerate(frames):
            stamp = T0 + i * 10**8
            for topic, msg in frame_messages(frame, stamp, names):
                role = roles[topic]
                if (i, role) in skip:
                    continue
                msg = (replace or {}).get((i, role), msg)
                shift = (stamp_shift or {}).get((i, role), 0)
                if shift:
                    msg.header = M.header(stamp + shift, msg.header.frame_id)
                raw = bytes(M.typestore().serialize_cdr(msg, msg.__msgtype__, little_endian=not big_endian))
                w.write_raw(topic, msg.__msgtype__, raw, stamp)


def test_frames_without_partner_are_reported_and_skipped(tmp_path: Path, frames: list[SourceFrame],
                                                         preset: str) -> None:
    _write_custom(tmp_path / "b", frames, skip={(1, "right")}, stamp_shift={(3, "right"): 1000})
    report = evaluate_bag(tmp_path / "b", tmp_path / "out", model=preset, progress=False, sgbm=False)
    f = report["frames"]
    assert (f["paired"], f["evaluated"], f["left_without_partner"], f["right_without_partner"]) == (2, 2, 2, 1)
    assert f["left_without_partner_stamps"] == [T0 + 10**8, T0 + 3 * 10**8]
    assert [p["index"] for p in report["per_frame"]] == [0, 1] and report["per_frame"][1]["stamp_ns"] == T0 + 2 * 10**8
    assert "left images without a right partner: 2" in (tmp_path / "out" / "report.md").read_text()


def test_ground_truth_of_another_size(tmp_path: Path, frames: list[SourceFrame]) -> None:
    small = M.gt_disparity_message(np.ones((H // 2, W // 2), np.float32), np.ones((H // 2, W // 2), bool),
                                   T0 + 10**8, M.LEFT_FRAME, frames[0].camera.stereo(), 16)
    _write_custom(tmp_path / "b", frames[:2], replace={(1, "gt"): small})
    with pytest.raises(InputError, match=r"ground truth on /gt/disparity at stamp 1700000000.100000000 is 64x48 "
                                         r"but the left image is 128x96"):
        evaluate_bag(tmp_path / "b", tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_big_endian_cdr_and_undecodable_frames(tmp_path: Path, frames: list[SourceFrame], preset: str) -> None:
    bad = M.image_message(frames[2].left, T0 + 2 * 10**8, M.LEFT_FRAME)
    bad.encoding = "yuv422"
    _write_custom(tmp_path / "be", frames[:3], big_endian=True, replace={(2, "left"): bad})
    with open_bag(tmp_path / "be") as b:
        plan = plan_frames(b, resolve_topics(b))
        decoded = list(iter_frames(b, plan))
    np.testing.assert_array_equal(decoded[0].left, frames[0].left)
    assert decoded[0].calibration.f == pytest.approx(frames[0].camera.fx)
    report = evaluate_bag(tmp_path / "be", tmp_path / "out", model=preset, progress=False, sgbm=False)
    assert report["frames"]["evaluated"] == 2
    assert "unsupported image encoding 'yuv422'" in report["frames"]["rejected"][0]["reason"]


def test_existing_output_is_never_replaced_silently(bag: Path, tmp_path: Path, preset: str) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(InputError, match="exists already; pass --overwrite"):
        evaluate_bag(bag, out, model=preset, progress=False)
    with pytest.raises(InputError, match="is not a bag or report folder; not replacing it"):
        evaluate_bag(bag, out, model=preset, progress=False, overwrite=True)
    assert (out / "thesis.tex").read_text() == "precious"
    report = evaluate_bag(bag, tmp_path / "eval", model=preset, progress=False, frames=1, sgbm=False)
    assert report["frames"]["evaluated"] == 1 and report["frames"]["left_out_by_frames_limit"] == 3
    again = evaluate_bag(bag, tmp_path / "eval", model=preset, progress=False, frames=2, sgbm=False,
                         overwrite=True)
    assert again["frames"]["evaluated"] == 2


def test_camera_info_of_another_size_gives_no_calibration_and_a_note(tmp_path: Path, frames: list[SourceFrame],
                                                                     preset: str) -> None:
    wrong = M.camera_info_message(frames[1].camera, "right", 2 * H, 2 * W, T0 + 10**8, M.RIGHT_FRAME)
    _write_custom(tmp_path / "b", frames[:2], replace={(1, "right_info"): wrong})
    with open_bag(tmp_path / "b") as b:
        decoded = list(iter_frames(b, plan_frames(b, resolve_topics(b))))
    assert decoded[0].calibration.valid and decoded[0].calibration_problem is None
    assert not decoded[1].calibration.valid
    assert decoded[1].calibration_problem == (f"right camera_info describes a {2 * W}x{2 * H} image "
                                              f"({2 * W}x{2 * H}) but the images are {W}x{H}")
    report = evaluate_bag(tmp_path / "b", tmp_path / "out", model=preset, progress=False, sgbm=False)
    assert report["frames"]["evaluated"] == 2  # the disparity is still evaluated
    assert any("right camera_info describes" in n and "(1 frame)" in n for n in report["notes"])
