"""The MC-CNN tower's inference forms: the float32 view and the int8 copy (lrcr_ros/model/tower_inference.py)."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from lrcr_ros.errors import InputError
from lrcr_ros.model.cost_net import CostNetSpec, MatchingCostNet, MCCNNFeatures, ConstantHighwayFeatures
from lrcr_ros.model import precision
from lrcr_ros.model.precision import dtype_name, resolve_precision
from lrcr_ros.model.tower_inference import (FastFloatTower, calibration_images, int8_supported, is_plain_tower,
                                            quantize_tower, single_channel_conv)

needs_int8 = pytest.mark.skipif(not int8_supported(), reason="torch build without the oneDNN quantized engine")


def _textured(h: int = 40, w: int = 64, seed: int = 0) -> torch.Tensor:
    """A standardised image with structure at several scales (smoothed noise plus fine noise)."""
    rng = np.random.default_rng(seed)
    coarse = rng.standard_normal((h // 4 + 1, w // 4 + 1)).astype(np.float32)
    img = np.kron(coarse, np.ones((4, 4), np.float32))[:h, :w] + 0.3 * rng.standard_normal((h, w)).astype(np.float32)
    img = (img - img.mean()) / img.std()
    return torch.from_numpy(img)[None, None]


@pytest.mark.parametrize("bias", [True, False])
def test_single_channel_conv_equals_the_convolution(bias):
    torch.manual_seed(0)
    conv = torch.nn.Conv2d(1, 8, 3, bias=bias)
    x = torch.randn(2, 1, 9, 13)
    out = single_channel_conv(x, conv)
    assert out.shape == (2, 8, 7, 11)
    assert out.is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(out, conv(x), atol=1e-5, rtol=1e-5)
    # one value by hand: the top-left output of channel 0 is the 3x3 window times the kernel, plus the bias
    expected = (x[0, 0, :3, :3] * conv.weight[0, 0]).sum() + (conv.bias[0] if bias else 0.0)
    assert out[0, 0, 0, 0].item() == pytest.approx(expected.item(), abs=1e-5)


def test_plain_towers_are_the_mccnn_layouts():
    assert is_plain_tower(MCCNNFeatures(16))
    assert is_plain_tower(MCCNNFeatures(16, relu_last=True))
    assert not is_plain_tower(ConstantHighwayFeatures(16))
    assert not is_plain_tower(MCCNNFeatures(16, in_channels=3))


def test_the_float32_view_equals_the_tower_and_shares_its_weights():
    torch.manual_seed(1)
    tower = MCCNNFeatures(16).eval()
    x = F.pad(_textured(), [5] * 4, mode="replicate")
    with torch.no_grad():
        torch.testing.assert_close(FastFloatTower(tower)(x), tower(x), atol=1e-5, rtol=1e-4)
    view = FastFloatTower(tower)
    assert {id(p) for p in view.parameters()} == {id(p) for p in tower.parameters()}


def test_features_take_the_view_only_without_gradients():
    """Training keeps the plain tower (its gradients); inference gets the same features through the view."""
    net = MatchingCostNet(CostNetSpec("mccnn_fast", channels=16)).eval()
    x = _textured()
    trained = net.features(x)
    assert trained.requires_grad
    with torch.no_grad():
        inferred = net.features(x)
    torch.testing.assert_close(inferred, trained.detach(), atol=1e-5, rtol=1e-4)


def test_calibration_images_are_deterministic_and_standardised():
    a, b = calibration_images(2), calibration_images(2)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    inner = a[0][0, 0, 5:-5, 5:-5]
    assert float(inner.mean()) == pytest.approx(0.0, abs=1e-4) and float(inner.std()) == pytest.approx(1.0, abs=0.01)
    assert a[0].shape == (1, 1, 130, 210)


@needs_int8
def test_int8_features_follow_the_float32_features():
    torch.manual_seed(2)
    net = MatchingCostNet(CostNetSpec("mccnn_fast", channels=32)).eval()
    x = _textured(48, 80, seed=5)
    with torch.no_grad():
        ref = net.features(x)
        q = net.features(x, torch.qint8)
    assert q.dtype == torch.float32 and q.shape == ref.shape
    cos = (ref * q).sum(1)
    assert float(cos.mean()) > 0.99 and float(cos.min()) > 0.9
    # what the int8 copy quantizes: the four convolutions after the first, which stays float32
    tower = quantize_tower(net.features_net)
    assert isinstance(tower.first, torch.nn.Conv2d)
    assert sum("Quantized" in m._get_name() for m in tower.rest) == 4


@needs_int8
def test_the_calibrated_copy_is_kept_per_set_of_weights():
    torch.manual_seed(4)
    a, b = MCCNNFeatures(8).eval(), MCCNNFeatures(8).eval()
    same_as_a = MCCNNFeatures(8).eval()
    same_as_a.load_state_dict(a.state_dict())
    assert quantize_tower(a) is quantize_tower(same_as_a)  # equal weights: calibrated once
    assert quantize_tower(a) is not quantize_tower(b)
    assert quantize_tower(a, calibration_images(1)) is not quantize_tower(a)  # explicit images: a new copy


@needs_int8
def test_int8_is_refused_for_a_highway_tower_with_one_clear_message(monkeypatch):
    from lrcr_ros.pipeline import StereoPipeline
    from lrcr_ros.presets import Preset
    from lrcr_ros.model.stereo_model import StereoModel

    with pytest.raises(ValueError, match="MC-CNN feature towers only"):
        quantize_tower(ConstantHighwayFeatures(8))
    preset = Preset(name="highway_wta", cost_network={"kind": "highway_fast", "channels": 8}, max_disparity=16,
                    method="wta")
    model = StereoModel(preset, load_pretrained=False)
    with pytest.raises(InputError, match="int8 runs the MC-CNN feature towers only"):
        StereoPipeline(preset, model, precision="int8")
    # auto never picks int8 for such a tower
    monkeypatch.setattr(precision, "bfloat16_is_fast", lambda device: False)
    monkeypatch.setattr(precision, "int8_is_fast", lambda device: True)
    assert StereoPipeline(preset, model, precision="auto").precision == "float32"
    mccnn = StereoPipeline.from_model("mccnn_wta", max_disparity=16, precision="auto")
    assert mccnn.precision == "int8"


def test_int8_names_and_devices():
    assert dtype_name(torch.qint8) == "int8" and dtype_name(torch.float32) == "float32"
    with pytest.raises(InputError, match="int8 runs on the CPU only"):
        resolve_precision("int8", "cuda")
    if int8_supported():
        assert resolve_precision("int8", "cpu") == torch.qint8


@needs_int8
@pytest.mark.parametrize("preset", ["default", "fast"])
def test_the_shipped_ranges_are_what_the_calibration_gives_and_skip_it(monkeypatch, preset: str):
    """lrcr_ros/weights/int8_calibration.json (scripts/int8_calibration.py) holds the default calibration of
    the shipped towers (``default``'s: the pretrained MC-CNN; ``fast``'s: the distilled one); with it, the int8
    copy is built without calibrating, and computes the same."""
    from lrcr_ros.model import tower_inference
    from lrcr_ros.model.stereo_model import load_stereo_model
    from lrcr_ros.presets import resolve_model

    tower = load_stereo_model(resolve_model(preset)).cost_net.features_net.eval()
    key = tower_inference.weights_fingerprint(tower)
    shipped = tower_inference.shipped_calibrations()[key]
    assert preset in shipped["presets"]
    fresh = tower_inference.activation_ranges(quantize_tower(tower, calibration_images()))
    for (s_scale, s_zp), (f_scale, f_zp) in zip([shipped["input"], *shipped["layers"]],
                                               [fresh["input"], *fresh["layers"]]):
        assert s_scale == pytest.approx(f_scale, rel=1e-4) and abs(s_zp - f_zp) <= 1

    asked: list[tuple] = []
    real = tower_inference.calibration_images
    monkeypatch.setattr(tower_inference, "calibration_images", lambda *a: asked.append(a) or real(*a))
    monkeypatch.setattr(tower_inference, "_CALIBRATED", {})
    from_file = quantize_tower(tower)
    assert asked == [(1, 16, 16)]  # only the observers' priming image: no calibration
    assert tower_inference.activation_ranges(from_file) == {k: shipped[k] for k in ("input", "layers")}
    x = F.pad(_textured(48, 80, seed=7), [5] * 4, mode="replicate")
    with torch.no_grad():
        torch.testing.assert_close(from_file(x), quantize_tower(tower, calibration_images())(x), atol=0.02, rtol=0)
