"""The pairs folder reader, the headline metrics and ``evaluate --dataset pairs`` on a small fixture folder."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lrcr_ros.data.pairs import PairFolder, guess_domain, pair_range
from lrcr_ros.errors import InputError
from lrcr_ros.eval.pairs import geometric_mean, headline_error
from pairs_fixture import write_pair as _write_pair


@pytest.fixture(scope="module")
def pairs_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("pairs")
    _write_pair(root / "kitti_a", 1)
    _write_pair(root / "mb_b", 2, pfm=True)
    _write_pair(root / "scene_c", 3)
    (root / "index.json").write_text(json.dumps([{"name": "scene_c", "domain": "sceneflow"}]))
    (root / "notes").mkdir()  # a folder without a pair is not a pair
    return root


def test_reader_returns_ground_truth_masks_domains_and_ranges(pairs_root: Path) -> None:
    ds = PairFolder(pairs_root)
    assert [e.name for e in ds.entries] == ["kitti_a", "mb_b", "scene_c"]
    assert [ds.domain(i) for i in range(3)] == ["kitti", "middlebury", "sceneflow"]  # prefix, prefix, index.json
    assert ds.domains() == {"kitti_a": "kitti", "mb_b": "middlebury", "scene_c": "sceneflow"}
    s = ds[1]  # the PFM one: inf -> unknown
    assert s.left.shape == (48, 96, 3) and s.disparity.shape == (48, 96)
    assert not s.valid[:3].any() and s.valid[3:].any()
    assert np.all(s.disparity[~s.valid] == 0)
    assert s.max_disparity == pair_range(float(s.disparity[s.valid].max()), 96)
    assert len(PairFolder(pairs_root, ["mb_b"])) == 1


def test_reader_errors_name_what_is_wrong(tmp_path: Path, pairs_root: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        PairFolder(tmp_path / "nowhere")
    with pytest.raises(InputError, match="no pair named x"):
        PairFolder(pairs_root, ["x"])
    bad = tmp_path / "bad"
    _write_pair(bad / "p", 4)
    (bad / "p" / "disp_left.npy").unlink()
    with pytest.raises(InputError, match="neither disp_left.npy nor disp_left.pfm"):
        PairFolder(bad)[0]


def test_pair_range_rounds_up_with_a_margin_and_stays_in_limits() -> None:
    assert pair_range(14.0, 384) == 32  # 14 + 8 -> 32
    assert pair_range(69.8, 1226) == 80
    assert pair_range(225.0, 1390) == 240
    assert pair_range(400.0, 2000) == 416 and pair_range(600.0, 2000) == 512  # the any-range presets' limits
    assert pair_range(60.0, 70) == 64  # below the width
    assert pair_range(1.0, 1000) == 16
    assert guess_domain("KITTI2015_x") == "kitti" and guess_domain("eth3d_z") == "eth3d"
    assert guess_domain("other") == "unknown"


def test_headline_metrics_by_domain() -> None:
    gt = np.full((2, 5), 100.0, np.float32)
    valid = np.ones((2, 5), bool)
    pred = gt.copy()
    pred[0, :2] += 4.0  # 4 px: > 3 px but < 5 % of 100 -> not a KITTI outlier; bad-1 and bad-2 yes
    pred[1, 0] += 1.5  # bad-1 only
    pred[1, 1] = np.nan  # a hole: bad everywhere
    assert headline_error("kitti", pred, gt, valid) == pytest.approx(10.0)
    assert headline_error("middlebury", pred, gt, valid) == pytest.approx(30.0)
    assert headline_error("sceneflow", pred, gt, valid) == pytest.approx(40.0)
    assert headline_error("eth3d", pred, gt, valid) == pytest.approx(40.0)
    assert geometric_mean([2.0, 8.0]) == pytest.approx(4.0)
    assert geometric_mean([0.0, 1.0]) == pytest.approx(0.1)


def test_evaluate_pairs_writes_the_domain_table_with_sgbm_and_steps_zero(tmp_path: Path, pairs_root: Path) -> None:
    out = tmp_path / "ev"
    cmd = [sys.executable, "-m", "lrcr_ros", "evaluate", "--dataset", "pairs", "--root", str(pairs_root),
           "--model", "mccnn_wta", "--model", "lrcr_tiny", "--threads", "1", "--output", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads((out / "pairs.json").read_text())
    assert list(data["rows"]) == ["sgbm", "mccnn_wta", "lrcr_tiny", "lrcr_tiny --steps 0"]
    assert data["pairs"]["kitti_a"] == {"domain": "kitti", "range": data["pairs"]["kitti_a"]["range"]}
    summ = data["summary"]["mccnn_wta"]
    assert set(summ["domains"]) == {"kitti", "middlebury", "sceneflow"}
    errs = data["rows"]["mccnn_wta"]["errors"]
    assert summ["domains"]["kitti"] == pytest.approx(errs["kitti_a"])
    assert summ["geometric_mean"] == pytest.approx(geometric_mean(list(summ["domains"].values())))
    assert data["summary"]["sgbm"]["ratio_to_sgbm"] == pytest.approx(1.0)
    md = (out / "pairs.md").read_text()
    assert "kitti D1-all (%)" in md and "| scene_c | sceneflow |" in md
    none = subprocess.run([sys.executable, "-m", "lrcr_ros", "evaluate", "--dataset", "pairs", "--output",
                           str(out)], capture_output=True, text=True, timeout=300)
    assert none.returncode != 0 and "needs --root" in none.stderr
