"""Training: both LRCR stages and the cost network on a tiny synthetic set, resume, and DDP on two CPU ranks."""
from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from lrcr_ros.checkpoint import read_checkpoint
from lrcr_ros.pipeline import StereoPipeline
from lrcr_ros.train.config import load_train_config
from lrcr_ros.train.lrcr_trainer import masked_l1, step_weights, train_lrcr

TINY_PRESET = {
    "name": "tiny", "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"}, "cost_head": "fast",
    "max_disparity": 16, "scale": 0.5, "method": "lrcr",
    "aggregation": {"enabled": True, "p1": 0.4, "p2": 4.0, "gradient_scale": 0.5},
    "lrcr": {"hidden": [4, 4], "head_channels": 8, "steps": 2, "variant": "full", "residual": True,
             "share_views": True, "regression": "local", "normalize_input": True},
    "postprocess": {"subpixel": True, "median": False, "bilateral": False},
}


def write_config(path: Path, **kw) -> Path:
    cfg = {"stage": "lrcr_stage1", "preset": TINY_PRESET, "name": "t1", "output": str(path.parent / "run1"),
           "steps": 1, "epochs": 1, "batch_size": 2, "lr": 0.003, "seed": 0, "threads": 1, "peak_loss_weight": 0.5,
           "real_validation": False, "cache_dir": str(path.parent / "cache"),
           "data": {"train_samples": 4, "val_samples": 2, "height": 48, "width": 96, "seed": 5,
                    "synthetic": {"max_disparity": 16}}}
    cfg.update(kw)
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_masked_l1_counts_only_labelled_pixels():
    pred = torch.tensor([[[[1.0, 2.0, 10.0]]]])
    gt = torch.tensor([[[[0.0, 4.0, 0.0]]]])
    valid = torch.tensor([[[[True, True, False]]]])
    assert masked_l1(pred, gt, valid).item() == pytest.approx(1.5)


def test_capped_l1_truncates_each_error_and_drops_the_gradient_of_outliers(tmp_path: Path):
    pred = torch.tensor([[[[1.0, 7.0, 0.5, 9.0]]]], requires_grad=True)
    gt = torch.tensor([[[[0.0, 0.0, 0.0, 0.0]]]])
    valid = torch.tensor([[[[True, True, True, False]]]])
    loss = masked_l1(pred, gt, valid, cap=3.0)  # errors 1, 7 -> 3, 0.5 over three labelled pixels
    assert loss.item() == pytest.approx(4.5 / 3)
    loss.backward()
    torch.testing.assert_close(pred.grad, torch.tensor([[[[1 / 3, 0.0, 1 / 3, 0.0]]]]))
    from lrcr_ros.errors import InputError

    with pytest.raises(InputError, match="l1_cap"):
        load_train_config(write_config(tmp_path / "a.yaml"), {"l1_cap": -1.0})


def test_set_overrides_any_setting_with_yaml_values_and_dotted_keys(tmp_path: Path):
    from lrcr_ros.errors import InputError
    from lrcr_ros.train.config import apply_settings

    base = {"lr": 0.1, "data": {"seed": 5, "height": 48}}
    out = apply_settings(base, ["l1_cap=3", "data.refresh_every=1", "lrcr.accumulate=true", "name=probe"])
    assert out == {"lr": 0.1, "l1_cap": 3, "name": "probe", "lrcr": {"accumulate": True},
                   "data": {"seed": 5, "height": 48, "refresh_every": 1}}
    assert base == {"lr": 0.1, "data": {"seed": 5, "height": 48}}  # not modified in place
    for bad, match in (("l1_cap", "KEY=VALUE"), ("=3", "KEY=VALUE"), ("lr.x=1", "lr is 0.1, not a mapping"),
                       ("lr=[1", "not valid YAML")):
        with pytest.raises(InputError, match=match):
            apply_settings(base, [bad])
    cfg = load_train_config(write_config(tmp_path / "a.yaml"), {"epochs": 3},
                            ["l1_cap=2.5", "data.refresh_every=2", "epochs=4"])
    assert (cfg.l1_cap, cfg.data.refresh_every, cfg.data.seed, cfg.epochs) == (2.5, 2, 5, 4)
    with pytest.raises(InputError, match="unknown training settings l1cap"):
        load_train_config(write_config(tmp_path / "b.yaml"), None, ["l1cap=2"])
    with pytest.raises(InputError, match="unknown data settings: refresh"):
        load_train_config(write_config(tmp_path / "c.yaml"), None, ["data.refresh=2"])


def test_step_weights_are_the_paper_mean_or_favour_later_steps(tmp_path: Path):
    torch.testing.assert_close(step_weights(4), torch.full((4,), 0.25))
    w = step_weights(3, 0.5)  # 0.25, 0.5, 1 normalised
    torch.testing.assert_close(w, torch.tensor([0.25, 0.5, 1.0]) / 1.75)
    assert float(w.sum()) == pytest.approx(1.0)
    from lrcr_ros.errors import InputError

    with pytest.raises(InputError, match="step_gamma"):
        load_train_config(write_config(tmp_path / "a.yaml"), {"step_gamma": 0.0})
    with pytest.raises(InputError, match="train_scales"):
        load_train_config(write_config(tmp_path / "a.yaml"), {"train_scales": [0.5, 2.0]})
    with pytest.raises(InputError, match="train_scales"):
        load_train_config(write_config(tmp_path / "a.yaml"), {"train_scales": 0.5})
    for bad in ({"error_weight": -1.0}, {"error_threshold": 0.0}):
        with pytest.raises(InputError, match="error_weight must be >= 0 and error_threshold > 0"):
            load_train_config(write_config(tmp_path / "a.yaml"), bad)


def test_bad_lrcr_settings_in_a_training_config_are_one_clear_error(tmp_path: Path):
    from lrcr_ros.errors import InputError

    with pytest.raises(InputError, match="lrcr must be a mapping"):
        load_train_config(write_config(tmp_path / "a.yaml", lrcr="fast"))
    for bad, message in (({"colour": 1}, "unknown LRCR settings: colour"),
                         ({"accumulate": True, "residual": False}, "accumulate needs residual")):
        cfg = load_train_config(write_config(tmp_path / "b.yaml", lrcr=bad, output=str(tmp_path / "bad")))
        with pytest.raises(InputError, match=message):
            train_lrcr(cfg, progress=False)


def test_two_stages_train_resume_and_load(tmp_path: Path):
    torch.set_num_threads(1)
    cfg1 = load_train_config(write_config(tmp_path / "s1.yaml"))
    last1 = train_lrcr(cfg1, progress=False)
    ck1 = read_checkpoint(last1)
    assert ck1["meta"]["stage"] == "lrcr_stage1" and ck1["preset"]["lrcr"]["steps"] == 1
    assert ck1["preset"]["description"].endswith("trained by lrcr_ros train (lrcr_stage1, variant full)")
    rows = list(csv.DictReader((tmp_path / "run1" / "log.csv").open()))
    assert any(r["loss"] for r in rows) and any(r["val_epe"] for r in rows)
    assert (tmp_path / "run1" / "curves.png").stat().st_size > 0

    cfg2 = load_train_config(write_config(tmp_path / "s2.yaml", stage="lrcr_stage2", name="t2", steps=2,
                                          output=str(tmp_path / "run2"), init_from=str(last1),
                                          lrcr={"accumulate": True, "attention_gate": True,
                                                "comparative_init": "consistency"}, step_gamma=0.8))
    last2 = train_lrcr(cfg2, progress=False)
    ck2 = read_checkpoint(last2)
    assert ck2["preset"]["lrcr"]["accumulate"] is True  # the config's LRCR settings over the preset's
    # a comparative branch set up as a left-right check starts as one, not from stage 1's untrained branch
    bias1, bias2 = ck1["lrcr"]["comparative.0.conv2.bias"], ck2["lrcr"]["comparative.0.conv2.bias"]
    assert abs(float(bias2) + 4.0) < 0.5 and not torch.allclose(bias1, bias2)
    # stage 2 starts from stage 1: the input weights moved, but started from stage 1's values
    w1 = ck1["lrcr"]["views.0.lstm.layers.0.conv_x.weight"]
    w2 = ck2["lrcr"]["views.0.lstm.layers.0.conv_x.weight"]
    assert not torch.equal(w1, w2) and (w1 - w2).abs().max() < 0.5
    # the recurrent weights (untouched in stage 1) are trained in stage 2
    assert torch.count_nonzero(ck1["lrcr"]["views.0.lstm.layers.0.w_ci"]) == 0
    assert torch.count_nonzero(ck2["lrcr"]["views.0.lstm.layers.0.w_ci"]) > 0

    # the checkpoint is a loadable model for the pipeline
    pipe = StereoPipeline.from_model(str(last2))
    rng = np.random.default_rng(0)
    left = rng.integers(0, 255, (48, 96, 3), dtype=np.uint8)
    res = pipe(left, np.roll(left, -3, axis=1), keep_steps=True)
    assert res.steps_run == 2 and res.disparity.shape == (48, 96)

    # resume: a second call with more epochs continues from resume.pt instead of starting again
    cfg2b = load_train_config(tmp_path / "s2.yaml", {"epochs": 2})
    train_lrcr(cfg2b, progress=False)
    ck2b = read_checkpoint(last2)
    assert ck2b["meta"]["epoch"] == 2 and ck2b["meta"]["iteration"] == 2 * ck2["meta"]["iteration"]


def test_cost_net_patch_training_lowers_its_loss(tmp_path: Path):
    torch.set_num_threads(1)
    preset = {**TINY_PRESET, "method": "wta", "cost_network": {"kind": "highway_fast", "channels": 16}}
    path = write_config(tmp_path / "c.yaml", stage="cost_net", preset=preset, name="c", epochs=6, batch_size=2,
                        patches_per_batch=128, output=str(tmp_path / "cost"), lr=0.003)
    from lrcr_ros.train.cost_trainer import train_cost_net

    last = train_cost_net(load_train_config(path), progress=False)
    losses = [float(r["loss"]) for r in csv.DictReader((tmp_path / "cost" / "log.csv").open())]
    assert np.mean(losses[-3:]) < np.mean(losses[:3])
    pipe = StereoPipeline.from_model(str(last))
    assert not pipe.is_learned  # a cost network alone is a WTA model


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ddp_two_cpu_ranks_keep_identical_weights(tmp_path: Path):
    cfg = write_config(tmp_path / "d.yaml", name="ddp", output=str(tmp_path / "ddp"), debug_dump_rank_weights=True,
                       epochs=1, data={"train_samples": 8, "val_samples": 0, "height": 48, "width": 96, "seed": 3,
                                       "synthetic": {"max_disparity": 16}})
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nnodes", "1", "--nproc_per_node", "2",
           "--master_addr", "127.0.0.1", "--master_port", str(_free_port()),
           "-m", "lrcr_ros", "train", "--config", str(cfg), "--no-progress"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    w0 = torch.load(tmp_path / "ddp" / "rank0_weights.pt")
    w1 = torch.load(tmp_path / "ddp" / "rank1_weights.pt")
    init = read_checkpoint(tmp_path / "ddp" / "last.pt")["lrcr"]
    assert w0.keys() == w1.keys()
    for k in w0:
        assert torch.equal(w0[k], w1[k]), k
    assert all(torch.equal(init[k], w0[k]) for k in w0)
    # and training moved them away from the common initial weights
    from lrcr_ros.model.stereo_model import StereoModel
    from lrcr_ros.train.lrcr_trainer import seed_everything, training_preset

    train_cfg = load_train_config(cfg)
    seed_everything(train_cfg.seed)
    start = StereoModel(training_preset(train_cfg)).lrcr.state_dict()
    assert any(not torch.equal(start[k], w0[k]) for k in w0)


def test_volume_cache_returns_the_same_volumes(tmp_path: Path):
    from lrcr_ros.model.stereo_model import StereoModel
    from lrcr_ros.train.lrcr_trainer import training_preset, volume_set

    cfg = load_train_config(write_config(tmp_path / "v.yaml"))
    preset = training_preset(cfg)
    model = StereoModel(preset)
    first = volume_set(model, cfg, preset, 3, 9, 0, 0.5, 1, False)
    assert len(list((tmp_path / "cache").glob("volumes_*.pt"))) == 1
    second = volume_set(model, cfg, preset, 3, 9, 0, 0.5, 1, False)
    for a, b in zip(first.items, second.items):
        assert all(torch.equal(x, y) for x, y in zip(a, b))
    # the same pairs built without the cache (batched differently) give the same volumes
    rebuilt = volume_set(model, load_train_config(tmp_path / "v.yaml", {"cache_dir": None}), preset, 3, 9, 0, 0.5,
                         1, False)
    for a, b in zip(first.items, rebuilt.items):
        assert torch.allclose(a[0].float(), b[0].float(), atol=1e-2) and torch.equal(a[2], b[2])


def test_peak_loss_prefers_one_sharp_peak_at_the_truth():
    from lrcr_ros.train.lrcr_trainer import peak_loss

    gt = torch.full((1, 1, 1, 1), 2.25)
    valid = torch.ones_like(gt, dtype=torch.bool)
    sharp = torch.full((1, 6, 1, 1), 10.0)
    sharp[0, 2] = sharp[0, 3] = 0.0
    blend = torch.full((1, 6, 1, 1), 10.0)
    blend[0, 0] = blend[0, 5] = 0.0  # soft-argmin of this blend is 2.5, close to the truth, but no peak there
    assert peak_loss(sharp, gt, valid) < peak_loss(blend, gt, valid)
    # value: -(0.75 log p2 + 0.25 log p3) with p2 = p3 ~ 1/2
    p = torch.softmax(-sharp, 1)[0, :, 0, 0]
    expect = -(0.75 * torch.log(p[2]) + 0.25 * torch.log(p[3]))
    assert peak_loss(sharp, gt, valid).item() == pytest.approx(expect.item(), rel=1e-5)


def test_loss_pixels_noc_labels_only_pixels_visible_in_the_other_view(tmp_path: Path):
    from lrcr_ros.data.sample import StereoSample
    from lrcr_ros.errors import InputError
    from lrcr_ros.model.stereo_model import StereoModel
    from lrcr_ros.train.lrcr_trainer import only_visible_labelled, training_preset, volume_set

    img = np.zeros((2, 3, 3), np.uint8)
    valid = np.array([[True, True, False], [True, True, True]])
    noc = np.array([[True, False, True], [False, True, True]])
    s = StereoSample(img, img, np.ones((2, 3), np.float32), valid, np.ones((2, 3), np.float32), None,
                     valid_noc=noc, valid_noc_right=~noc)
    narrowed = only_visible_labelled(s)
    assert np.array_equal(narrowed.valid, valid & noc)
    assert np.array_equal(narrowed.valid_right, ~noc)  # no right mask: every right pixel was labelled
    assert np.array_equal(s.valid, valid)  # the original is left alone
    assert only_visible_labelled(StereoSample(img, img, valid=valid)).valid is valid  # no noc mask: unchanged

    cfg_all = load_train_config(write_config(tmp_path / "a.yaml"))
    cfg_noc = load_train_config(tmp_path / "a.yaml", {"loss_pixels": "noc"})
    preset = training_preset(cfg_all)
    model = StereoModel(preset)
    every = volume_set(model, cfg_all, preset, 2, 9, 0, 0.0, 1, False)
    visible = volume_set(model, cfg_noc, preset, 2, 9, 0, 0.0, 1, False, cfg_noc.loss_pixels)
    assert len(list((tmp_path / "cache").glob("volumes_*.pt"))) == 2  # cached apart
    for a, b in zip(every.items, visible.items):
        assert torch.equal(a[0], b[0]) and torch.equal(a[2], b[2])  # same volumes and disparities
        for v_all, v_noc in ((a[4], b[4]), (a[5], b[5])):
            assert bool((v_noc <= v_all).all()) and 0 < int(v_noc.sum()) < int(v_all.sum())
    with pytest.raises(InputError, match="loss_pixels"):
        load_train_config(tmp_path / "a.yaml", {"loss_pixels": "occluded"})


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[1] / "config" / "train").glob("*.yaml")),
                         ids=lambda p: p.stem)
def test_every_committed_training_config_loads(path: Path):
    """Each config/train/*.yaml is valid: known settings, a preset that resolves, LRCR settings that build."""
    from lrcr_ros.model.stereo_model import lrcr_config
    from lrcr_ros.train.lrcr_trainer import training_preset

    cfg = load_train_config(path)
    if cfg.stage == "distil_tower":
        from lrcr_ros.train.distil import DistilConfig

        assert DistilConfig.from_dict(cfg.distil).hidden_channels >= 1
    elif cfg.stage == "fine_lrcr":
        from lrcr_ros.train.fine_trainer import fine_config, fine_training_preset

        assert fine_config(fine_training_preset(cfg)).steps == cfg.steps
    elif cfg.stage != "cost_net":
        lrcr = lrcr_config(training_preset(cfg))
        assert lrcr.steps == cfg.steps and (cfg.variant is None or lrcr.variant == cfg.variant)


def test_coarse_lrcr_trains_on_pooled_volumes_and_real_pairs_choose_the_checkpoint(tmp_path: Path):
    """A coarse-to-fine preset trains on volumes pooled to its levels (ground truth at that resolution, in pooled
    levels), and validation pairs keep the best checkpoint as best.pt with best.json saying when."""
    import json

    from pairs_fixture import write_pair as _write_pair

    torch.set_num_threads(1)
    pairs = tmp_path / "pairs"
    for k, name in enumerate(("mb_a", "kitti_b")):
        _write_pair(pairs / name, 10 + k, max_disparity=32)
    coarse = {**TINY_PRESET, "name": "tiny_coarse", "max_disparity": 64, "coarse_lrcr": {"levels": 8, "min_pool": 2}}
    cfg = load_train_config(write_config(
        tmp_path / "c.yaml", preset=coarse, name="tc", output=str(tmp_path / "runc"), epochs=2,
        val_every_iterations=2, validation_pairs={"root": str(pairs), "names": ["mb_a", "kitti_b"]},
        data={"train_samples": 4, "val_samples": 2, "height": 64, "width": 128, "seed": 5,
              "synthetic": {"max_disparity": 64}, "real_pairs": {"root": str(pairs), "names": ["mb_a"],
                                                                  "repeats": 2}}))
    from lrcr_ros.model.stereo_model import StereoModel
    from lrcr_ros.train.lrcr_trainer import training_preset, volume_set

    preset = training_preset(cfg)
    model = StereoModel(preset)
    assert model.pool_factor == 4  # 64 px at half resolution: 32 levels, pooled by 4 to the LRCR's 8
    data = volume_set(model, cfg, preset, 2, 5, 0, 0.0, 0, False)
    vol_l, _, gt_l, _, valid_l, _ = data.items[0]
    assert vol_l.shape == (8, 8, 16) and gt_l.shape == (1, 8, 16)  # 64x128 -> 32x64 -> pooled by 4
    assert float(gt_l[valid_l].max()) <= 7 and float(gt_l[valid_l].min()) >= -0.5

    from lrcr_ros.train.lrcr_trainer import real_pair_set

    real = real_pair_set(model, preset, cfg.data.real_pairs)
    assert len(real) == 2  # one pair, twice
    _, _, rgt_l, rgt_r, rvalid_l, rvalid_r = real.items[0]
    assert rvalid_l.any() and not rvalid_r.any()  # left ground truth only
    mixed = data.extend(real)
    assert mixed.crop_size() == (6, 12)  # the 48x96 real pair at range 32: half resolution, pooled by 2
    batch = next(mixed.batches(4, np.random.default_rng(0)))
    assert batch.vol_l.shape == (4, 8, 6, 12) and batch.ctx_l is None

    last = train_lrcr(cfg, progress=False)
    best = json.loads((tmp_path / "runc" / "best.json").read_text())
    assert best["iteration"] is not None and best["pairs_geo"] > 0 and best["pairs_geo_steps0"] > 0
    assert (tmp_path / "runc" / "best.pt").is_file()
    rows = list(csv.DictReader((tmp_path / "runc" / "log.csv").open()))
    assert sum(1 for r in rows if r["pairs_geo"]) == 3  # 6 items / batch 2 x 2 epochs = 6 iterations, every 2nd
    pipe = StereoPipeline.from_model(str(last), max_disparity=48)  # any range with the same weights
    rng = np.random.default_rng(1)
    left = rng.integers(0, 255, (64, 128, 3), dtype=np.uint8)
    assert pipe(left, np.roll(left, -5, axis=1)).disparity.shape == (64, 128)


def test_validation_pairs_that_are_absent_are_skipped_with_a_warning(tmp_path: Path, capsys):
    from lrcr_ros.train.lrcr_trainer import validation_folder

    cfg = load_train_config(write_config(tmp_path / "a.yaml", validation_pairs={"root": str(tmp_path / "none")}))
    assert validation_folder(cfg) is None
    assert "does not exist" in capsys.readouterr().out
    assert validation_folder(load_train_config(write_config(tmp_path / "b.yaml"))) is None
