"""Checkpoints: self-contained loading, strictness, and clear errors for bad files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import lrcr_ros.model.cost_net as cost_net
from lrcr_ros.checkpoint import read_checkpoint, write_checkpoint
from lrcr_ros.errors import InputError
from lrcr_ros.model.stereo_model import StereoModel
from lrcr_ros.pipeline import StereoPipeline
from lrcr_ros.presets import Preset

PRESET = {"name": "ck", "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"}, "cost_head": "fast",
          "max_disparity": 16, "scale": 0.5, "method": "lrcr",
          "lrcr": {"hidden": [4, 4], "head_channels": 8, "steps": 2, "residual": True, "share_views": True},
          "postprocess": {"median": False, "bilateral": False}}


def _save(tmp_path: Path) -> tuple[Path, StereoModel]:
    model = StereoModel(Preset.from_dict(PRESET))
    torch.nn.init.normal_(model.lrcr.views[0].head[-1].weight, std=0.1)
    path = tmp_path / "m.pt"
    write_checkpoint(path, PRESET, model.cost_net.state_dict(), model.lrcr.state_dict(), {"note": "test"})
    return path, model


def test_checkpoint_with_cost_weights_needs_no_mccnn_wheel(tmp_path, monkeypatch):
    path, model = _save(tmp_path)

    def no_wheel(kind):
        raise AssertionError("the mccnn wheel must not be read for a self-contained checkpoint")

    monkeypatch.setattr(cost_net, "mccnn_weights_path", no_wheel)
    pipe = StereoPipeline.from_model(str(path))
    for k, v in model.state_dict().items():
        assert torch.equal(pipe.model.state_dict()[k], v), k
    rng = np.random.default_rng(1)
    img = rng.integers(0, 255, (40, 64), dtype=np.uint8)
    assert pipe(img, np.roll(img, -2, axis=1)).disparity.shape == (40, 64)


def test_bad_checkpoints_give_one_clear_error(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="cannot read checkpoint"):
        read_checkpoint(junk)
    other = tmp_path / "other.pt"
    torch.save({"model": {}}, other)
    with pytest.raises(InputError, match="not an lrcr_ros checkpoint"):
        StereoPipeline.from_model(str(other))
    with pytest.raises(InputError, match="no such checkpoint"):
        StereoPipeline.from_model(str(tmp_path / "missing.pt"))


class _RunsCodeWhenUnpickled:
    ran = False

    def __reduce__(self):
        return (_mark_ran, ())


def _mark_ran():
    _RunsCodeWhenUnpickled.ran = True
    return {}


def test_a_checkpoint_with_python_objects_is_refused_without_running_them(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"format": "lrcr_ros/1", "preset": _RunsCodeWhenUnpickled(), "cost_net": None, "lrcr": None}, path)
    with pytest.raises(InputError, match="holds Python objects besides plain data") as info:
        StereoPipeline.from_model(str(path))
    assert "\n" not in str(info.value)
    assert not _RunsCodeWhenUnpickled.ran


def test_mismatched_weights_are_refused(tmp_path):
    path, model = _save(tmp_path)
    ck = read_checkpoint(path)
    ck["lrcr"].pop(next(iter(ck["lrcr"])))
    torch.save(ck, path)
    with pytest.raises(InputError, match="does not fit preset .*Missing key"):
        StereoPipeline.from_model(str(path))


def test_a_preset_that_runs_weights_with_other_trained_settings_is_refused(tmp_path):
    """accumulate (or variant, normalize_input, ...) changes what the weights compute but not their shapes: a
    preset file pointing at a checkpoint must agree on them, while the steps and read-out may differ."""
    import yaml

    acc = {**PRESET, "lrcr": {**PRESET["lrcr"], "accumulate": True}}
    model = StereoModel(Preset.from_dict(acc))
    path = tmp_path / "acc.pt"
    write_checkpoint(path, acc, model.cost_net.state_dict(), model.lrcr.state_dict(), {})
    preset_file = tmp_path / "p.yaml"
    preset_file.write_text(yaml.safe_dump({**PRESET, "name": "p", "weights": str(path)}))
    with pytest.raises(InputError, match=r"trained with other LRCR settings .*accumulate: True \(the preset: False\)"):
        StereoPipeline.from_model(str(preset_file))
    preset_file.write_text(yaml.safe_dump({**acc, "name": "p", "weights": str(path),
                                           "lrcr": {**acc["lrcr"], "steps": 4, "regression": "local"}}))
    assert StereoPipeline.from_model(str(preset_file)).steps == 4
    assert StereoPipeline.from_model(str(path)).model.lrcr.cfg.accumulate
