"""The cost network's number format: bfloat16 features and volume products against the float32 reference."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from lrcr_ros.errors import InputError
from lrcr_ros.model import precision
from lrcr_ros.model.cost_net import CostNetSpec, MatchingCostNet, normalise_low_precision
from lrcr_ros.model.cost_volume import dot_cost_volume, dot_cost_volume_naive, is_channels_last
from lrcr_ros.model.precision import LowPrecisionCopy, resolve_precision


def test_resolve_precision_names_and_auto(monkeypatch):
    assert resolve_precision("float32", "cpu") == torch.float32
    assert resolve_precision("bfloat16", "cpu") == torch.bfloat16
    monkeypatch.setattr(precision, "bfloat16_is_fast", lambda device: False)
    monkeypatch.setattr(precision, "int8_is_fast", lambda device: False)
    assert resolve_precision("auto", "cpu") == torch.float32
    monkeypatch.setattr(precision, "int8_is_fast", lambda device: True)
    assert resolve_precision("auto", "cpu") == torch.qint8
    assert resolve_precision("auto", "cpu", int8_ok=False) == torch.float32  # a tower that int8 cannot run
    monkeypatch.setattr(precision, "bfloat16_is_fast", lambda device: True)
    assert resolve_precision("auto", "cpu") == torch.bfloat16  # native bfloat16 first
    with pytest.raises(InputError, match="precision must be one of auto, float32, bfloat16, int8"):
        resolve_precision("fp16", "cpu")


def test_bfloat16_and_int8_probes_answer_for_this_cpu():
    assert isinstance(precision.bfloat16_is_fast("cpu"), bool)
    assert isinstance(precision.int8_is_fast("cpu"), bool)
    assert not precision.int8_is_fast("cuda")


def test_bfloat16_features_match_float32_and_are_channels_last():
    torch.manual_seed(0)
    net = MatchingCostNet(CostNetSpec("mccnn_fast")).eval()
    image = torch.randn(2, 1, 20, 30)
    with torch.no_grad():
        ref = net.features(image)
        low = net.features(image, torch.bfloat16)
    assert low.dtype == torch.bfloat16 and low.shape == ref.shape
    assert low.is_contiguous(memory_format=torch.channels_last)
    # unit feature vectors: bfloat16 keeps about 3 significant digits
    assert float((low.float() - ref).abs().max()) < 0.03
    cos = (low.float() * ref).sum(1)
    assert float(cos.min()) > 0.995 and float((cos - 1).abs().mean()) < 3e-3


def test_compiled_bfloat16_normalisation_rounds_as_torch_does():
    """The compiled pass (channels-last bfloat16) against torch's ops (the same features, contiguous): equal
    but for the rare quotient whose float32 norm rounded differently, and then by one bfloat16 unit."""
    torch.manual_seed(3)
    feats = (torch.randn(2, 64, 30, 41) * torch.rand(2, 1, 30, 41) * 3).bfloat16()
    feats[0, :, 0, 0] = 0  # a zero vector: the 1e-12 floor, as F.normalize's
    compiled = normalise_low_precision(feats.contiguous(memory_format=torch.channels_last))
    reference = normalise_low_precision(feats.contiguous())
    assert compiled.dtype == torch.bfloat16 and compiled.is_contiguous(memory_format=torch.channels_last)
    differ = compiled.float() != reference.float()
    assert float(differ.float().mean()) < 1e-3
    ulp = reference.float().abs() * 2.0 ** -7
    assert bool(((compiled.float() - reference.float()).abs() <= ulp + 1e-30).all())
    assert bool((compiled[0, :, 0, 0] == 0).all())
    norms = compiled.float().norm(dim=1)[feats.float().norm(dim=1) > 0]
    assert float((norms - 1).abs().max()) < 0.02


def test_dot_cost_volume_in_bfloat16_matches_the_float32_reference():
    torch.manual_seed(1)
    left = torch.nn.functional.normalize(torch.randn(1, 16, 5, 37), dim=1)
    right = torch.nn.functional.normalize(torch.randn(1, 16, 5, 37), dim=1)
    ref = dot_cost_volume_naive(left, right, 12)
    for feats in ((left.bfloat16(), right.bfloat16()),
                  (left.bfloat16().contiguous(memory_format=torch.channels_last),
                   right.bfloat16().contiguous(memory_format=torch.channels_last))):
        vol = dot_cost_volume(*feats, 12, tile=16)
        assert vol.dtype == torch.float32 and is_channels_last(vol)
        torch.testing.assert_close(vol, ref, atol=0.01, rtol=0)
    # channels-last float32 features give the float32 result exactly as contiguous ones do
    cl = dot_cost_volume(left.contiguous(memory_format=torch.channels_last),
                         right.contiguous(memory_format=torch.channels_last), 12)
    torch.testing.assert_close(cl, dot_cost_volume(left, right, 12))


def test_low_precision_copy_follows_the_source_weights():
    conv = torch.nn.Conv2d(1, 2, 3)
    cache = LowPrecisionCopy()
    first = cache.get(conv, torch.bfloat16, torch.device("cpu"))
    assert first.weight.dtype == torch.bfloat16
    assert cache.get(conv, torch.bfloat16, torch.device("cpu")) is first  # unchanged weights: the same copy
    with torch.no_grad():
        conv.weight.add_(1.0)  # an optimiser step
    second = cache.get(conv, torch.bfloat16, torch.device("cpu"))
    assert second is not first
    torch.testing.assert_close(second.weight.float(), conv.weight.detach(), atol=0.02, rtol=0.01)
    assert "_low_precision" not in dict(MatchingCostNet().named_modules())
    assert not any("low_precision" in k for k in MatchingCostNet().state_dict())


@pytest.mark.parametrize("low", ["bfloat16", "int8"])
def test_pipeline_in_a_low_precision_gives_the_float32_disparity_up_to_rounding(low):
    from lrcr_ros.model.tower_inference import int8_supported
    from lrcr_ros.pipeline import StereoPipeline

    if low == "int8" and not int8_supported():
        pytest.skip("torch build without the oneDNN quantized engine")

    rng = np.random.default_rng(3)
    left = (rng.random((48, 96)) * 255).astype(np.uint8)
    left = np.repeat(np.repeat(left[::2, ::2], 2, 0), 2, 1)
    right = np.roll(left, -6, axis=1)
    out = {}
    for name in ("float32", low):
        pipe = StereoPipeline.from_model("mccnn_wta", max_disparity=16, precision=name)
        assert pipe.precision == name
        out[name] = pipe(left, right, right_view=False).disparity
    inside = np.s_[:, 24:-8]
    agree = np.abs(out["float32"][inside] - out[low][inside]) <= 0.5
    assert agree.mean() > 0.97
    assert np.median(out[low][inside]) == pytest.approx(6.0, abs=0.5)
    with pytest.raises(InputError, match="precision must be one of"):
        StereoPipeline.from_model("mccnn_wta", precision="half")


def test_a_pipeline_on_a_shallow_copy_leaves_the_training_model_in_float32():
    """The trainer's validations run the pipeline on ``model.at_geometry(preset)``: its number format is the copy's."""
    from lrcr_ros.model.stereo_model import StereoModel
    from lrcr_ros.pipeline import StereoPipeline
    from lrcr_ros.presets import resolve_model

    preset = resolve_model("mccnn_wta")
    model = StereoModel(preset)
    pipe = StereoPipeline(preset, model.at_geometry(preset), precision="bfloat16")
    assert pipe.precision == "bfloat16" and model.feature_dtype == torch.float32
    assert pipe.model.cost_net is model.cost_net  # the same weights
