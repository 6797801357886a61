"""``python -m lrcr_ros predict`` round trips through PFM, NPY and KITTI PNG, and its errors on bad input."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml

from lrcr_ros.data.formats import read_disparity, read_image
from lrcr_ros.pipeline import StereoPipeline

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
TIMEOUT_S = 120


def _predict(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lrcr_ros", "predict", "--threads", "1", *args],
                          capture_output=True, text=True, cwd=REPO, timeout=TIMEOUT_S)


@pytest.fixture(scope="module")
def pair_dir(tmp_path_factory) -> Path:
    """A 96x160 crop of the half-size Motorcycle pair as PNG files, and a tiny preset YAML."""
    from skimage.data import stereo_motorcycle

    d = tmp_path_factory.mktemp("predict")
    left, right, _ = stereo_motorcycle()
    for name, img in (("left", left), ("right", right)):
        half = cv2.resize(img, (370, 250), interpolation=cv2.INTER_AREA)[80:176, 100:260]
        cv2.imwrite(str(d / f"{name}.png"), cv2.cvtColor(half, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(d / "small.png"), np.zeros((90, 160, 3), np.uint8))
    (d / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n this is not really a png")
    preset = {"name": "tiny_cli", "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"},
              "cost_head": "fast", "max_disparity": 32, "scale": 0.5, "method": "wta",
              "postprocess": {"subpixel": True, "median": True, "bilateral": True}}
    (d / "tiny.yaml").write_text(yaml.safe_dump(preset))
    return d


@pytest.fixture(scope="module")
def reference(pair_dir: Path):
    """StereoPipeline's output for the same files, in this process."""
    pipe = StereoPipeline.from_model(str(pair_dir / "tiny.yaml"))
    return pipe(read_image(pair_dir / "left.png"), read_image(pair_dir / "right.png"))


@pytest.mark.parametrize("fmt,att_fmt,right_fmt", [("pfm", "npy", "png"), ("npy", "png", "pfm"),
                                                    ("png", "pfm", "npy")])
def test_round_trip_through_each_format(pair_dir: Path, reference, tmp_path: Path, fmt: str, att_fmt: str,
                                        right_fmt: str) -> None:
    out, att, right = tmp_path / f"d.{fmt}", tmp_path / f"a.{att_fmt}", tmp_path / f"r.{right_fmt}"
    proc = _predict("--left", str(pair_dir / "left.png"), "--right", str(pair_dir / "right.png"),
                    "--output", str(out), "--attention", str(att), "--right-output", str(right),
                    "--model", str(pair_dir / "tiny.yaml"))
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1
    record = json.loads(lines[0])
    assert {"model", "height", "width", "steps", "total_ms"} <= set(record)
    assert record["model"] == "tiny_cli" and (record["height"], record["width"]) == (96, 160)
    assert record["steps"] == 1 and record["total_ms"] > 0 and record["working_scale"] == 0.5
    assert any(k.endswith("_ms") and k != "total_ms" for k in record)  # per-stage times
    for path, expected in ((out, reference.disparity), (att, reference.attention),
                           (right, reference.disparity_right)):
        got = read_disparity(path)
        assert got.shape == (96, 160) and got.dtype == np.float32
        if path.suffix == ".png":  # KITTI: uint16 of value * 256, rounded
            assert float(np.abs(got - expected).max()) <= 0.5 / 256 + 1e-6
        else:
            np.testing.assert_array_equal(got, expected)
    assert float(reference.disparity.max()) > 5  # a real disparity map, not zeros
    if fmt == "pfm":  # the bytes themselves: Middlebury layout, little-endian (scale < 0), rows bottom to top
        header = out.read_bytes().split(b"\n", 3)
        assert header[0] == b"Pf" and header[1] == b"160 96" and float(header[2]) < 0
        data = np.frombuffer(header[3], "<f4").reshape(96, 160)
        np.testing.assert_array_equal(data[::-1], reference.disparity)


def _assert_one_line_error(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode != 0
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for word in words:
        assert word in err, err


def test_missing_file(pair_dir: Path, tmp_path: Path) -> None:
    proc = _predict("--left", str(pair_dir / "nope.png"), "--right", str(pair_dir / "right.png"),
                    "--output", str(tmp_path / "d.pfm"), "--model", str(pair_dir / "tiny.yaml"))
    _assert_one_line_error(proc, "no such image file", "nope.png")
    assert not (tmp_path / "d.pfm").exists()


def test_size_mismatch(pair_dir: Path, tmp_path: Path) -> None:
    proc = _predict("--left", str(pair_dir / "left.png"), "--right", str(pair_dir / "small.png"),
                    "--output", str(tmp_path / "d.npy"), "--model", str(pair_dir / "tiny.yaml"))
    _assert_one_line_error(proc, "differ in size", "160x96", "160x90")
    assert not (tmp_path / "d.npy").exists()


def test_unreadable_image(pair_dir: Path, tmp_path: Path) -> None:
    proc = _predict("--left", str(pair_dir / "left.png"), "--right", str(pair_dir / "broken.png"),
                    "--output", str(tmp_path / "d.png"), "--model", str(pair_dir / "tiny.yaml"))
    _assert_one_line_error(proc, "cannot read image", "broken.png")


def test_bad_output_format(pair_dir: Path, tmp_path: Path) -> None:
    proc = _predict("--left", str(pair_dir / "left.png"), "--right", str(pair_dir / "right.png"),
                    "--output", str(tmp_path / "d.tiff"), "--model", str(pair_dir / "tiny.yaml"))
    _assert_one_line_error(proc, "unsupported format", ".pfm")


def _coarse_preset(tmp_path: Path) -> Path:
    """The shipped default's coarse-to-fine architecture, untrained (its weights do not change the range logic)."""
    import yaml

    from lrcr_ros.presets import resolve_model

    data = resolve_model("lrcr_coarse").to_dict()
    data.update(name="coarse_cli", lrcr={**data["lrcr"], "hidden": [4, 4, 4, 4], "head_channels": 8})
    path = tmp_path / "coarse.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("max_disparity", [16, 48, 150])
def test_any_range_and_steps_zero_for_a_coarse_to_fine_preset(pair_dir: Path, tmp_path: Path,
                                                             max_disparity: int) -> None:
    preset = _coarse_preset(tmp_path)
    for steps in ("0", "2"):
        out = tmp_path / f"d{max_disparity}_{steps}.npy"
        proc = _predict("--left", str(pair_dir / "left.png"), "--right", str(pair_dir / "right.png"),
                        "--output", str(out), "--model", str(preset), "--max-disparity", str(max_disparity),
                        "--steps", steps, "--threads", "1")
        assert proc.returncode == 0, proc.stderr
        record = json.loads(proc.stdout.strip().splitlines()[-1])
        assert record["max_disparity"] == max_disparity and record["steps"] == int(steps)
        disp = read_disparity(out)
        assert disp.shape == (96, 160) and np.isfinite(disp).all()
        assert 0 <= float(disp.min()) and float(disp.max()) <= max_disparity


def test_a_range_out_of_limits_or_wider_than_the_image_is_one_clear_error(pair_dir: Path, tmp_path: Path) -> None:
    preset = _coarse_preset(tmp_path)
    base = ["--left", str(pair_dir / "left.png"), "--right", str(pair_dir / "right.png"),
            "--output", str(tmp_path / "d.npy"), "--model", str(preset)]
    _assert_one_line_error(_predict(*base, "--max-disparity", "8"), "16..512", "8")
    _assert_one_line_error(_predict(*base, "--max-disparity", "600"), "16..512")
    _assert_one_line_error(_predict(*base, "--max-disparity", "160"), "max_disparity 160", "width 160")
    _assert_one_line_error(_predict(*base, "--steps", "-1"), "steps")
    assert not (tmp_path / "d.npy").exists()


def test_precision_float32_is_the_in_process_reference_and_a_bad_name_is_refused(pair_dir: Path, tmp_path: Path
                                                                               ) -> None:
    ref = StereoPipeline.from_model(str(pair_dir / "tiny.yaml"), precision="float32")(
        read_image(pair_dir / "left.png"), read_image(pair_dir / "right.png"), right_view=False)
    out = tmp_path / "d.npy"
    base = ["--left", str(pair_dir / "left.png"), "--right", str(pair_dir / "right.png"), "--output", str(out),
            "--model", str(pair_dir / "tiny.yaml")]
    proc = _predict(*base, "--precision", "float32")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1])["precision"] == "float32"
    np.testing.assert_allclose(read_disparity(out), ref.disparity, atol=1e-4)
    proc = _predict(*base, "--precision", "half")
    assert proc.returncode == 2 and "invalid choice: 'half'" in proc.stderr


def _calibration_yaml(path: Path, k: np.ndarray, d: np.ndarray, p: np.ndarray, h: int, w: int) -> Path:
    """A camera_calibration YAML file (the format camera_info_manager reads and writes)."""
    doc = {"image_width": w, "image_height": h, "camera_name": path.stem, "distortion_model": "plumb_bob",
           "camera_matrix": {"rows": 3, "cols": 3, "data": k.ravel().tolist()},
           "distortion_coefficients": {"rows": 1, "cols": len(d), "data": d.tolist()},
           "rectification_matrix": {"rows": 3, "cols": 3, "data": np.eye(3).ravel().tolist()},
           "projection_matrix": {"rows": 3, "cols": 4, "data": p.ravel().tolist()}}
    path.write_text(yaml.safe_dump(doc))
    return path


def test_raw_images_with_calibration_files_are_rectified_first(pair_dir: Path, reference, tmp_path: Path) -> None:
    from ros_harness import distorted_view

    left, right = read_image(pair_dir / "left.png"), read_image(pair_dir / "right.png")
    h, w = left.shape[:2]
    k = np.array([[120.0, 0.0, (w - 1) / 2], [0.0, 120.0, (h - 1) / 2], [0.0, 0.0, 1.0]])
    d = np.array([-0.3, 0.08, 0.0, 0.0, 0.0])
    for name, img in (("left", left), ("right", right)):
        cv2.imwrite(str(tmp_path / f"{name}_raw.png"), cv2.cvtColor(distorted_view(img, k, d), cv2.COLOR_RGB2BGR))
    p_left = np.hstack([k, np.zeros((3, 1))])
    p_right = p_left.copy()
    p_right[0, 3] = -120.0 * 0.1
    calib = ["--left-calibration", str(_calibration_yaml(tmp_path / "left.yaml", k, d, p_left, h, w)),
             "--right-calibration", str(_calibration_yaml(tmp_path / "right.yaml", k, d, p_right, h, w))]
    raw = ["--left", str(tmp_path / "left_raw.png"), "--right", str(tmp_path / "right_raw.png"),
           "--model", str(pair_dir / "tiny.yaml")]
    for out, extra in (("fixed.npy", calib), ("as_is.npy", [])):
        proc = _predict(*raw, "--output", str(tmp_path / out), *extra)
        assert proc.returncode == 0, proc.stderr
    inner = (slice(8, h - 8), slice(40, w - 8))
    want = reference.disparity[inner]

    def agreement(name: str) -> float:
        return float(np.mean(np.abs(read_disparity(tmp_path / name)[inner] - want) <= 1.0))

    assert agreement("fixed.npy") > 0.85 and agreement("fixed.npy") > agreement("as_is.npy") + 0.05

    proc = _predict(*raw, "--output", str(tmp_path / "x.npy"), *calib[:2])
    _assert_one_line_error(proc, "--left-calibration and --right-calibration go together")
    (tmp_path / "bad.yaml").write_text("image_width: 160\nimage_height: 96\ncamera_matrix: {data: [1, 2]}\n")
    proc = _predict(*raw, "--output", str(tmp_path / "x.npy"), "--left-calibration", str(tmp_path / "bad.yaml"),
                    "--right-calibration", calib[3])
    _assert_one_line_error(proc, "'camera_matrix' needs a 'data' list of 9 numbers")
    assert not (tmp_path / "x.npy").exists()
