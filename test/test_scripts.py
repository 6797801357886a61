"""The measurement scripts under scripts/ run and print what they promise."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_synthetic_input_errors_reports_each_scene_kind():
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "synthetic_input_errors.py"), "--size", "48x96",
                           "--pairs", "2", "--set", "photo_texture_fraction=1.0"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "48x96, 2 pairs, {'photo_texture_fraction': 1.0}:" in proc.stdout
    assert "without a match" in proc.stdout and ">2 px: visible" in proc.stdout
