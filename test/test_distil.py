"""The distilled tower: its pieces' values, its training stage, and a preset that loads it."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from lrcr_ros.errors import InputError
from lrcr_ros.model.cost_net import CostNetSpec, MatchingCostNet
from lrcr_ros.train.config import load_train_config
from lrcr_ros.train.distil import (DistilConfig, distil_loss, pruned_student, similarity_volume, student_net,
                                   tower_convs)

from pairs_fixture import write_pair


def _wide_teacher(seed: int = 0) -> MatchingCostNet:
    torch.manual_seed(seed)
    return MatchingCostNet(CostNetSpec(kind="mccnn_fast", channels=16)).eval()


def test_similarity_volume_pairs_each_left_pixel_with_the_right_one_d_px_to_its_left():
    torch.manual_seed(0)
    left, right = torch.randn(2, 3, 4, 9), torch.randn(2, 3, 4, 9)
    vol = similarity_volume(left, right, 4)
    assert vol.shape == (2, 4, 4, 6)
    for d in range(4):
        for j in range(6):
            x = j + 3
            expected = (left[:, :, :, x] * right[:, :, :, x - d]).sum(1)
            torch.testing.assert_close(vol[:, d, :, j], expected)
    with pytest.raises(ValueError, match="partners"):
        similarity_volume(left[..., :3], right[..., :3], 4)


def test_a_narrow_tower_keeps_its_feature_channels_and_has_fewer_weights():
    narrow = MatchingCostNet(CostNetSpec(kind="mccnn_fast", channels=64, hidden_channels=32))
    wide = MatchingCostNet(CostNetSpec(kind="mccnn_fast", channels=64))
    convs = tower_convs(narrow)
    assert [c.out_channels for c in convs] == [32, 32, 32, 32, 64]
    assert [c.in_channels for c in convs] == [1, 32, 32, 32, 32]
    n = sum(p.numel() for p in narrow.parameters())
    assert n < 0.35 * sum(p.numel() for p in wide.parameters())
    with torch.no_grad():
        feats = narrow.features(torch.randn(1, 1, 20, 30))
    assert feats.shape == (1, 64, 20, 30)
    torch.testing.assert_close(feats.norm(dim=1), torch.ones(1, 20, 30))


@pytest.mark.parametrize("spec, text", [({"kind": "highway_fast", "hidden_channels": 8}, "MC-CNN layouts"),
                                        ({"kind": "mccnn_fast", "widht": 8}, "unknown cost_network settings")])
def test_bad_tower_settings_are_one_clear_error(spec: dict, text: str):
    with pytest.raises(InputError, match=text):
        CostNetSpec.from_dict(spec)


def test_pruning_to_the_teachers_width_keeps_its_function_and_narrower_keeps_the_strongest_channels():
    teacher = _wide_teacher()
    images = [torch.randn(1, 1, 24, 40) for _ in range(3)]
    full = pruned_student(teacher, 16, images)
    # the same channels in another order: the same features
    x = torch.randn(1, 1, 30, 30)
    with torch.no_grad():
        torch.testing.assert_close(full.features_net(x), teacher.features_net(x), atol=1e-5, rtol=1e-5)
        narrow = pruned_student(teacher, 6, images)
        first_t, first_s = tower_convs(teacher)[0], tower_convs(narrow)[0]
        energy = sum(torch.relu(first_t(a)).pow(2).mean((0, 2, 3)) for a in images)
        top = torch.argsort(energy, descending=True)[:6]
        torch.testing.assert_close(first_s.weight, first_t.weight[top])
    assert [c.out_channels for c in tower_convs(narrow)] == [6, 6, 6, 6, 16]


def test_the_loss_is_zero_for_the_teachers_features_and_grows_with_their_difference():
    cfg = DistilConfig(levels=4)
    torch.manual_seed(1)
    t = tuple(torch.nn.functional.normalize(torch.randn(1, 8, 3, 12), dim=1) for _ in range(2))
    assert float(distil_loss(t, t, cfg)) == pytest.approx(0.0, abs=1e-6)
    near = tuple(torch.nn.functional.normalize(v + 0.1 * torch.randn_like(v), dim=1) for v in t)
    far = tuple(torch.nn.functional.normalize(v + 1.0 * torch.randn_like(v), dim=1) for v in t)
    assert 0 < float(distil_loss(near, t, cfg)) < float(distil_loss(far, t, cfg))


def test_bad_distil_settings_are_one_clear_error():
    with pytest.raises(InputError, match="unknown distil settings"):
        DistilConfig.from_dict({"hiden_channels": 8})
    with pytest.raises(InputError, match="scales"):
        DistilConfig.from_dict({"scales": [0.8, 0.4]})


def _distil_config(tmp_path: Path, iterations: int) -> Path:
    root = tmp_path / "pairs"
    for i, name in enumerate(["a", "b", "c"]):
        write_pair(root / name, seed=40 + i)
    cfg = {"stage": "distil_tower", "preset": "default", "name": "t", "output": str(tmp_path / "run"),
           "iterations": iterations, "batch_size": 2, "crop_rows": 8, "lr": 3e-4, "seed": 3, "threads": 1,
           "val_every_iterations": 2,
           "distil": {"hidden_channels": 8, "crop_width": 24, "levels": 8, "scales": [0.8, 1.0], "val_scale": 1.0},
           "validation_pairs": {"root": str(root), "names": ["c"]},
           "data": {"real_pairs": {"root": str(root), "names": ["a", "b"]}}}
    path = tmp_path / "distil.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_the_stage_trains_resumes_and_its_tower_loads_into_a_preset(tmp_path: Path):
    pytest.importorskip("mc_cnn")
    from lrcr_ros.pipeline import StereoPipeline
    from lrcr_ros.train.distil import train_distil_tower

    path = _distil_config(tmp_path, 2)
    best = train_distil_tower(load_train_config(path))
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    assert log[0].startswith("iteration") and len(log) == 3  # the pruned start, then iteration 2
    resumed = train_distil_tower(load_train_config(path, {"iterations": 4}))  # continues from resume.pt
    rows = [r.split(",")[0] for r in (tmp_path / "run" / "log.csv").read_text().splitlines()[1:]]
    assert rows == ["0", "2", "4"] and resumed == best
    ckpt = torch.load(best, weights_only=False)
    assert ckpt["preset"]["cost_network"]["hidden_channels"] == 8
    bare = StereoPipeline.from_model(str(best), max_disparity=16, precision="float32")  # the tower + WTA alone
    assert not bare.is_learned and [c.out_channels for c in tower_convs(bare.model.cost_net)] == [8, 8, 8, 8, 64]

    preset_file = tmp_path / "narrow.yaml"
    preset_file.write_text(yaml.safe_dump({"extends": "fast", "name": "narrow",
                                           "cost_network": {"hidden_channels": 8, "weights": str(best)}}))
    pipe = StereoPipeline.from_model(str(preset_file), max_disparity=16, precision="float32")
    net = pipe.model.cost_net
    assert [c.out_channels for c in tower_convs(net)] == [8, 8, 8, 8, 64]
    torch.testing.assert_close(net.state_dict()["features_net.conv_blocks.0.weight"],
                               ckpt["cost_net"]["features_net.conv_blocks.0.weight"])
    rng = np.random.default_rng(0)
    img = (rng.random((40, 64, 3)) * 255).astype(np.uint8)
    out = pipe(img, np.roll(img, -3, axis=1))
    assert out.disparity.shape == (40, 64) and np.isfinite(out.disparity).any()

    wrong = tmp_path / "wrong.yaml"  # the tower file does not fit the layout the preset asks for
    wrong.write_text(yaml.safe_dump({"extends": "fast", "name": "wrong",
                                     "cost_network": {"hidden_channels": 12, "weights": str(best)}}))
    with pytest.raises(InputError, match="does not fit preset 'wrong'"):
        StereoPipeline.from_model(str(wrong), max_disparity=16, precision="float32")


def test_the_student_is_the_narrow_layout():
    assert [c.out_channels for c in tower_convs(student_net(12))] == [12, 12, 12, 12, 64]


def test_the_learning_rate_rises_to_its_peak_then_falls_to_a_small_fraction_of_it():
    from lrcr_ros.train.distil import one_cycle_lr

    lrs = [one_cycle_lr(i, 1000, 1e-3) for i in range(1000)]
    assert lrs[0] == pytest.approx(1e-3 / 25)
    peak = int(np.argmax(lrs))
    assert 40 <= peak <= 50 and lrs[peak] == pytest.approx(1e-3)
    assert all(a >= b for a, b in zip(lrs[peak:], lrs[peak + 1:]))
    assert lrs[-1] == pytest.approx(1e-3 / 25e4)
