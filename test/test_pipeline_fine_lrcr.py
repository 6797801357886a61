"""The working-resolution LRCR in the pipeline (``fine_lrcr`` presets: its steps are the pipeline's ``steps``)
and its training stage (``stage: fine_lrcr``): train, resume, ship, load."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from lrcr_ros.checkpoint import read_checkpoint
from lrcr_ros.errors import InputError
from lrcr_ros.model.fine_lrcr import FineLRCR, FineLRCRConfig
from lrcr_ros.pipeline import StereoPipeline
from lrcr_ros.presets import Preset, resolve_model
from lrcr_ros.train.config import load_train_config
from lrcr_ros.train.fine_trainer import save_fine_checkpoint, train_fine_lrcr

TINY_FINE = {
    "name": "tiny_fine", "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"}, "cost_head": "fast",
    "max_disparity": 32, "scale": 0.5, "method": "lrcr", "pad_borders": True,
    "aggregation": {"enabled": True, "p1": 0.4, "p2": 4.0, "gradient_scale": 0.5},
    "lrcr": {"hidden": [4, 4], "head_channels": 8, "steps": 2, "variant": "full", "residual": True,
             "share_views": True, "regression": "local", "normalize_input": True},
    "coarse_lrcr": {"levels": 8, "min_pool": 2},
    "fine_lrcr": {"channels": 4, "steps": 3, "comparative_channels": 4},
    "postprocess": {"subpixel": True, "lr_check": True, "median": False, "bilateral": False},
}


def write_preset(tmp: Path, **overrides) -> str:
    path = tmp / f"{overrides.get('name', 'tiny_fine')}.yaml"
    path.write_text(yaml.safe_dump({**TINY_FINE, **overrides}))
    return str(path)


def pair(h: int = 40, w: int = 96, shift: int = 6) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(5)
    left = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    return left, np.roll(left, -shift, axis=1)


def test_its_steps_are_the_pipelines_and_untrained_it_returns_the_read_out(tmp_path: Path):
    torch.set_num_threads(1)
    pipe = StereoPipeline.from_model(write_preset(tmp_path))
    assert pipe.steps == 3
    left, right = pair()
    refined = pipe(left, right, keep_steps=True)
    skipped = pipe(left, right, steps=0)
    assert refined.steps_run == 3 and len(refined.steps) == 3 and skipped.steps_run == 0
    assert "fine_lrcr" in refined.timings and "fine_lrcr_step_3" in refined.timings
    assert not any(k.startswith("lrcr_step") for k in refined.timings)  # the coarse LRCR is not run
    np.testing.assert_array_equal(refined.disparity, skipped.disparity)  # the update starts at zero
    np.testing.assert_array_equal(refined.steps[-1].disparity, refined.disparity)
    assert not np.array_equal(refined.attention, skipped.attention)  # its learned error map is published


def test_trained_weights_change_the_output_and_a_bare_fine_checkpoint_runs_with_its_presets_chain(tmp_path: Path):
    torch.set_num_threads(1)
    preset = resolve_model(write_preset(tmp_path))
    model = FineLRCR(FineLRCRConfig.from_dict(preset.fine_lrcr))
    with torch.no_grad():
        model.update[-1].bias.fill_(0.2)  # every step moves every pixel by 2 tanh(0.2) = 0.39 working pixels
    ckpt = tmp_path / "fine.pt"
    save_fine_checkpoint(ckpt, preset, model, {"stage": "fine_lrcr", "seed": 0})
    with_weights = write_preset(tmp_path, name="with_weights",
                                fine_lrcr={**TINY_FINE["fine_lrcr"], "weights": str(ckpt)})
    left, right = pair()
    base = StereoPipeline.from_model(write_preset(tmp_path))(left, right).disparity
    moved = StereoPipeline.from_model(with_weights)(left, right).disparity
    # 3 steps of 0.39 working pixels: 1.18 working = 2.3 input pixels at scale 0.5 (away from the borders)
    assert abs(float(np.median(moved - base)) - 3 * 2 * np.tanh(0.2) / 0.5) < 0.05
    bare = StereoPipeline.from_model(str(ckpt))
    np.testing.assert_array_equal(bare(left, right).disparity, moved)


def test_fine_lrcr_needs_a_coarse_chain_and_weights_that_hold_it(tmp_path: Path):
    with pytest.raises(InputError, match="needs coarse_lrcr"):
        Preset.from_dict({**TINY_FINE, "coarse_lrcr": {}})
    other = tmp_path / "other.pt"
    torch.save({"format": "lrcr_ros/1", "preset": TINY_FINE, "cost_net": None, "lrcr": None, "meta": {}}, other)
    path = write_preset(tmp_path, name="bad", fine_lrcr={**TINY_FINE["fine_lrcr"], "weights": str(other)})
    with pytest.raises(InputError, match="no fine_lrcr weights"):
        StereoPipeline.from_model(path)
    wrong = FineLRCR(FineLRCRConfig(channels=6))
    save_fine_checkpoint(other, resolve_model(write_preset(tmp_path)), wrong, {})
    with pytest.raises(InputError, match="does not fit preset 'bad'"):
        StereoPipeline.from_model(path)


def test_the_fine_lrcr_stage_trains_on_real_and_generated_pairs_resumes_and_ships_a_loadable_checkpoint(
        tmp_path: Path, capsys):
    from pairs_fixture import write_pair

    torch.set_num_threads(1)
    pairs = tmp_path / "pairs"
    for k, name in enumerate(("mb_a", "kitti_b", "mb_c")):
        write_pair(pairs / name, 20 + k, max_disparity=24)
    cfg_path = tmp_path / "fine.yaml"
    cfg = {"stage": "fine_lrcr", "preset": TINY_FINE, "name": "tf", "output": str(tmp_path / "run"), "steps": 2,
           "iterations": 4, "crop_rows": 12, "lr": 0.001, "seed": 0, "threads": 1, "l1_cap": 8.0,
           "step_gamma": 0.8, "val_every_iterations": 2, "augment": True, "synthetic_pairs": 1,
           "train_scales": [0.25], "error_weight": 0.5,
           "validation_pairs": {"root": str(pairs), "names": ["kitti_b"]},
           "data": {"height": 32, "width": 96, "seed": 3, "synthetic": {"max_disparity": 24},
                    "real_pairs": {"root": str(pairs), "names": ["mb_a", "mb_c"]}}}
    cfg_path.write_text(yaml.safe_dump(cfg))
    best = train_fine_lrcr(load_train_config(cfg_path))
    printed = capsys.readouterr().out
    assert "synthetic_3: 48x16" in printed  # the generated pair, captured at half resolution
    assert "mb_a: 48x24" in printed and "mb_a: 24x12" in printed  # a real training pair again at scale 0.25
    run = tmp_path / "run"
    rows = list(csv.DictReader((run / "log.csv").open()))
    assert [r["iteration"] for r in rows if r["val_geo"]] == ["0", "2", "4"]
    assert json.loads((run / "best.json").read_text())["iteration"] in (2, 4)
    ckpt = read_checkpoint(best)
    assert ckpt["fine_lrcr"] and ckpt["lrcr"] is None and ckpt["meta"]["stage"] == "fine_lrcr"
    # resume: a longer run goes on from iteration 4 (the log grows, nothing is redone)
    cfg["iterations"] = 6
    cfg_path.write_text(yaml.safe_dump(cfg))
    train_fine_lrcr(load_train_config(cfg_path))
    its = [int(r["iteration"]) for r in csv.DictReader((run / "log.csv").open()) if r["val_geo"]]
    assert its == [0, 2, 4, 6]
    pipe = StereoPipeline.from_model(str(best), max_disparity=48)  # any range with the same weights
    left, right = pair(48, 128)
    assert pipe(left, right).disparity.shape == (48, 128)


def test_the_fine_lrcr_stage_refuses_a_preset_without_one_and_missing_pairs(tmp_path: Path):
    cfg_path = tmp_path / "f.yaml"
    base = {"stage": "fine_lrcr", "preset": {**TINY_FINE, "fine_lrcr": {}}, "output": str(tmp_path / "r"),
            "iterations": 2}
    cfg_path.write_text(yaml.safe_dump(base))
    with pytest.raises(InputError, match="val_every_iterations >= 1"):
        train_fine_lrcr(load_train_config(cfg_path))
    base["val_every_iterations"] = 1
    cfg_path.write_text(yaml.safe_dump(base))
    with pytest.raises(InputError, match="has none"):
        train_fine_lrcr(load_train_config(cfg_path))
    cfg_path.write_text(yaml.safe_dump({**base, "preset": TINY_FINE}))
    with pytest.raises(InputError, match="real_pairs and validation_pairs"):
        train_fine_lrcr(load_train_config(cfg_path))
    wo_atten = {**TINY_FINE, "fine_lrcr": {**TINY_FINE["fine_lrcr"], "variant": "wo_atten"}}
    cfg_path.write_text(yaml.safe_dump({**base, "preset": wo_atten, "error_weight": 1.0}))
    with pytest.raises(InputError, match="error_weight supervises the learned error map"):
        train_fine_lrcr(load_train_config(cfg_path))


def test_a_mirrored_strip_is_a_valid_pair_labelled_on_its_right_view_and_upside_down_keeps_the_rows():
    from lrcr_ros.model.fine_lrcr import FineView, induced_disparity
    from lrcr_ros.train.fine_trainer import RefinementPair

    g = torch.Generator().manual_seed(1)
    right_img = torch.rand(1, 1, 4, 24, generator=g)
    left_img = torch.roll(right_img, 2, dims=-1)  # L(x) = R(x - 2): disparity 2 everywhere
    two = torch.full((1, 1, 4, 24), 2.0)
    volume = torch.rand(1, 8, 4, 24, generator=g)
    left, right = (FineView.from_volume(volume, two, img, 2) for img in (left_img, right_img))
    gt = torch.arange(24, dtype=torch.float32).view(1, 1, 1, 24).repeat(1, 1, 4, 1)
    p = RefinementPair("p", "middlebury", left, right, gt, gt > 3, 1.0)
    model = FineLRCR(FineLRCRConfig(taps=1, radius=2))
    for q in (p, p.mirrored(), p.upside_down().mirrored()):
        induced = induced_disparity(q.left.disparity, q.right.disparity, "left")
        x = model.step_inputs(q.left, q.right, q.left.disparity, induced, "left")
        photometric = x[:, 7]  # 3 costs, 2 differences, inside, image, then the photometric error
        assert float(photometric[..., 2:-2].abs().max()) < 1e-6  # the views still match at disparity 2
    m = p.mirrored()
    assert m.labelled_view == 1 and torch.equal(m.left.image, right_img.flip(-1))
    assert torch.equal(m.gt, gt.flip(-1)) and torch.equal(m.mirrored().left.image, left_img)
    assert torch.equal(p.upside_down().left.image, left_img.flip(-2)) and p.upside_down().labelled_view == 0


def test_a_resumed_run_drops_the_log_rows_it_redoes(tmp_path: Path):
    from lrcr_ros.train.log import CSVLog, read_log

    log = CSVLog(tmp_path / "log.csv", ["iteration", "loss"])
    for it in (25, 50, 75, 100):
        log.write({"iteration": it, "loss": 1.0})
    CSVLog(tmp_path / "log.csv", ["iteration", "loss"]).drop_after(50)  # resumed from iteration 50
    assert [r["iteration"] for r in read_log(tmp_path / "log.csv")] == ["25", "50"]


def test_the_error_map_loss_counts_the_maps_cross_entropy_against_the_steps_errors():
    """strip_loss with error_weight: a map of 0.5 everywhere costs ln 2 per pixel whatever is wrong; a map that
    flags exactly the pixels off by more than the threshold costs (almost) nothing; only valid pixels count."""
    from lrcr_ros.train.fine_trainer import strip_loss

    gt = torch.zeros(1, 1, 1, 4)
    disp = torch.tensor([[[[0.0, 0.5, 3.0, 9.0]]]])
    valid = torch.tensor([[[[True, True, True, False]]]])
    half = torch.full_like(gt, 0.5)
    base = strip_loss([(disp, disp, half, half)], gt, valid, 8.0, 1.0)
    with_map = strip_loss([(disp, disp, half, half)], gt, valid, 8.0, 1.0, error_weight=2.0, error_threshold=2.0)
    assert float(with_map - base) == pytest.approx(2.0 * np.log(2.0), rel=1e-5)
    right = torch.tensor([[[[0.0, 0.0, 1.0, 0.0]]]])  # flags the one valid pixel off by more than 2 px
    exact = strip_loss([(disp, disp, right, right)], gt, valid, 8.0, 1.0, error_weight=2.0, error_threshold=2.0)
    assert float(exact - base) == pytest.approx(0.0, abs=1e-4)
    wrong = 1.0 - right  # the map inverted: each valid pixel costs -ln(1e-6)
    assert float(strip_loss([(disp, disp, wrong, wrong)], gt, valid, 8.0, 1.0, error_weight=1.0) - base) \
        == pytest.approx(-np.log(1e-6), rel=1e-3)


def test_error_refill_refills_the_lrcr_output_where_its_error_map_is_high(tmp_path: Path):
    """postprocess.error_refill: the pixels of each view whose error map exceeds it are refilled from that view's
    background side; the pipeline applies it after the LRCR (here a map of 0.95 everywhere: no pixel is left to
    fill from, so the whole map becomes 0), not at --steps 0, and not when it is above the map."""
    torch.set_num_threads(1)
    preset = resolve_model(write_preset(tmp_path))
    model = FineLRCR(FineLRCRConfig.from_dict(preset.fine_lrcr))
    with torch.no_grad():
        model.comparative[-1].weight.zero_()
        model.comparative[-1].bias.fill_(3.0)  # sigmoid(3) = 0.95 everywhere
    ckpt = tmp_path / "fine.pt"
    save_fine_checkpoint(ckpt, preset, model, {"stage": "fine_lrcr", "seed": 0})
    weights = {**TINY_FINE["fine_lrcr"], "weights": str(ckpt)}
    left, right = pair()
    plain = StereoPipeline.from_model(write_preset(tmp_path, name="plain", fine_lrcr=weights))
    refilled = StereoPipeline.from_model(write_preset(
        tmp_path, name="refilled", fine_lrcr=weights, postprocess={**TINY_FINE["postprocess"], "error_refill": 0.9}))
    a, b = plain(left, right), refilled(left, right)
    assert "error_refill" in b.timings and "error_refill" not in a.timings
    assert float(np.abs(a.disparity).max()) > 1.0 and not b.disparity.any()
    np.testing.assert_array_equal(refilled(left, right, steps=0).disparity, plain(left, right, steps=0).disparity)
    refilled.set_postprocess(error_refill=0.96)  # above the map: nothing flagged
    np.testing.assert_array_equal(refilled(left, right).disparity, a.disparity)
    # the values: a band flagged in each view is filled from the left in the left view, from the right in the right
    d = torch.arange(6.0).view(1, 1, 1, 6)
    att = torch.tensor([0.0, 0.0, 0.99, 0.99, 0.0, 0.0]).view(1, 1, 1, 6)  # above error_refill (0.96)
    guides = (np.zeros((1, 6), np.float32), np.zeros((1, 6), np.float32))
    d_l, d_r, _, _ = refilled._error_refill((d, d, att, att), guides, right_view=True)
    assert d_l.flatten().tolist() == [0.0, 1.0, 1.0, 1.0, 4.0, 5.0]
    assert d_r.flatten().tolist() == [0.0, 1.0, 4.0, 4.0, 4.0, 5.0]
    assert refilled._error_refill((d, d, att, att), guides, right_view=False)[1] is d
