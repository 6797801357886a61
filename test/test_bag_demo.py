"""The demo end to end (sample bag -> live stereo_node over DDS -> report), with a tiny preset to keep it short."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lrcr_ros.cli import run_command

from ros_harness import ros_env, write_tiny_preset

DOMAIN_ID = 67


def test_demo_end_to_end(tmp_path: Path) -> None:
    preset = write_tiny_preset(tmp_path)
    env = ros_env(DOMAIN_ID)
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "lrcr_ros", "demo", "--output", str(out), "--model", str(preset)],
                          env=env, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for line in ("Middlebury 2014 Motorcycle (real, 741x500)", "OpenCV StereoSGBM", "output bag:", "report:",
                 "motorcycle_disparity.png"):
        assert line in proc.stdout, line
    summary = json.loads((out / "demo.json").read_text())
    report = json.loads((out / "replay" / "report.json").read_text())
    assert summary["frames"] == report["frames"]["evaluated"] == 8 and summary["dropped"] == 0
    assert summary["motorcycle"]["model"] == report["per_frame"][0]["model"]
    assert report["per_frame"][0]["width"] == 741 and report["per_frame"][0]["model"]["pixels"] > 300_000
    for path in ("sample_bag/metadata.yaml", "replay/bag/metadata.yaml", "replay/report.md", "replay/montage.png",
                 "replay/error_per_frame.png", "motorcycle_disparity.png"):
        assert (out / path).exists(), path


def test_demo_never_replaces_a_foreign_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    assert run_command("demo", ["--output", str(tmp_path / "mine")]) == 2
    assert "is not a previous demo output" in capsys.readouterr().err
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"
