"""Matching-cost networks: the pretrained MC-CNN state dicts load strictly and compute what the raw weights say;
the constant highway network's blocks and receptive field."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from lrcr_ros.model.cost_net import (
    RECEPTIVE_RADIUS, ConstantHighwayBlock, CostNetSpec, MatchingCostNet, convert_mccnn_state_dict,
    load_pretrained_mccnn, mccnn_weights_path,
)

torch.set_num_threads(1)


def _raw_state(kind: str) -> dict[str, torch.Tensor]:
    raw = torch.load(mccnn_weights_path(kind), map_location="cpu", weights_only=False)
    return raw["model"]


def _np_conv_valid(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unpadded cross-correlation: x (Cin, H, W), w (Cout, Cin, k, k) -> (Cout, H-k+1, W-k+1)."""
    k = w.shape[-1]
    h, wd = x.shape[1] - k + 1, x.shape[2] - k + 1
    out = np.zeros((w.shape[0], h, wd))
    for dy in range(k):
        for dx in range(k):
            out += np.einsum("oc,chw->ohw", w[:, :, dy, dx], x[:, dy: dy + h, dx: dx + wd])
    return out + b[:, None, None]


def _np_tower(patch: np.ndarray, state: dict[str, torch.Tensor], relu_last: bool) -> np.ndarray:
    """Five convolutions with ReLU between them (and after the last one for MC-CNN accurate)."""
    x = patch[None].astype(np.float64)
    for i, key in enumerate(("conv_blocks.0", "conv_blocks.2", "conv_blocks.4", "conv_blocks.6", "conv_blocks.8")):
        x = _np_conv_valid(x, state[key + ".weight"].double().numpy(), state[key + ".bias"].double().numpy())
        if i < 4 or relu_last:
            x = np.maximum(x, 0)
    return x[:, 0, 0]


@pytest.mark.parametrize("kind,channels", [("mccnn_fast", 64), ("mccnn_accurate", 112)])
def test_pretrained_state_dict_loads_strictly_with_identical_values(kind: str, channels: int) -> None:
    raw = _raw_state(kind)
    net = MatchingCostNet(CostNetSpec(kind=kind, channels=channels))
    result = net.load_state_dict(convert_mccnn_state_dict(raw), strict=True)
    assert not result.missing_keys and not result.unexpected_keys
    assert set(net.state_dict()) == set(convert_mccnn_state_dict(raw))
    loaded = load_pretrained_mccnn(kind)
    for key, value in raw.items():
        prefix = "features_net." if key.startswith("conv_blocks") else "decision."
        mine = loaded.state_dict()[prefix + key]
        torch.testing.assert_close(mine.reshape(value.shape), value, rtol=0, atol=0)


def test_unexpected_key_in_state_dict_is_refused() -> None:
    with pytest.raises(KeyError, match="unexpected key"):
        convert_mccnn_state_dict({"something.weight": torch.zeros(1)})


def test_fast_features_of_a_patch_match_a_numpy_recomputation() -> None:
    """One 11x11 patch through the raw state dict in numpy, L2-normalised, against the loaded network."""
    raw = _raw_state("mccnn_fast")
    net = load_pretrained_mccnn("mccnn_fast").double().eval()
    rng = np.random.default_rng(0)
    patches = rng.normal(size=(3, 11, 11))
    ref = np.stack([_np_tower(p, raw, relu_last=False) for p in patches])
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)
    with torch.no_grad():
        mine = net.patch_features(torch.from_numpy(patches)[:, None]).numpy()
    np.testing.assert_allclose(mine, ref, atol=1e-10)
    # dense inference: the feature at an interior pixel is the feature of the 11x11 patch centred on it
    image = rng.normal(size=(20, 24))
    with torch.no_grad():
        dense = net.features(torch.from_numpy(image)[None, None])[0].numpy()
    r = RECEPTIVE_RADIUS
    for y, x in ((5, 5), (9, 14), (14, 18)):
        f = _np_tower(image[y - r: y + r + 1, x - r: x + r + 1], raw, relu_last=False)
        np.testing.assert_allclose(dense[:, y, x], f / np.linalg.norm(f), atol=1e-10)
    assert dense.shape == (64, 20, 24)


def test_accurate_decision_of_a_patch_pair_matches_a_numpy_recomputation() -> None:
    """MC-CNN accurate: unnormalised ReLU features, concatenated, FC 224-384-384-384-1, sigmoid."""
    raw = {k: v.double().numpy() for k, v in _raw_state("mccnn_accurate").items()}
    net = load_pretrained_mccnn("mccnn_accurate").double().eval()
    rng = np.random.default_rng(1)
    left, right = rng.normal(size=(11, 11)), rng.normal(size=(11, 11))
    raw_t = _raw_state("mccnn_accurate")
    fl, fr = _np_tower(left, raw_t, True), _np_tower(right, raw_t, True)
    x = np.concatenate([fl, fr])
    for i in (0, 2, 4):
        x = np.maximum(raw[f"fl_blocks.{i}.weight"] @ x + raw[f"fl_blocks.{i}.bias"], 0)
    p = 1 / (1 + np.exp(-(raw["fl_blocks.6.weight"] @ x + raw["fl_blocks.6.bias"])))
    with torch.no_grad():
        feats = net.patch_features(torch.from_numpy(np.stack([left, right]))[:, None])
        np.testing.assert_allclose(feats[0].numpy(), fl, atol=1e-9)
        mine = net.decision(feats[:1, :, None, None], feats[1:, :, None, None])
    assert mine.item() == pytest.approx(float(p[0]), abs=1e-10)


def test_constant_highway_block_is_residual_with_learned_scalar_skip() -> None:
    torch.manual_seed(0)
    block = ConstantHighwayBlock(4).double()
    assert block.skip.item() == 1.0 and block.skip.requires_grad
    x = torch.randn(1, 4, 3, 3, dtype=torch.float64)
    with torch.no_grad():
        block.skip.fill_(0.3)
        expected = block.conv2(torch.relu(block.conv1(x))) + 0.3 * x
        torch.testing.assert_close(block(x), expected)


@pytest.mark.parametrize("kind", ["highway_fast", "highway_hybrid"])
def test_highway_features_have_an_11x11_receptive_field(kind: str) -> None:
    """Dense features equal patch features at interior pixels; a change 6 px away does not reach a pixel."""
    torch.manual_seed(1)
    net = MatchingCostNet(CostNetSpec(kind=kind, channels=8, blocks_per_stage=2)).double().eval()
    img = torch.randn(1, 1, 16, 18, dtype=torch.float64)
    with torch.no_grad():
        dense = net.features(img)
        patch = net.patch_features(img[:, :, 3:14, 4:15])  # centred on (8, 9)
        torch.testing.assert_close(dense[0, :, 8, 9], patch[0])
        assert torch.linalg.vector_norm(dense, dim=1).sub(1).abs().max() < 1e-9  # fast heads normalise
        moved = img.clone()
        moved[0, 0, 8, 15] += 5.0  # 6 px right of (8, 9)
        torch.testing.assert_close(net.features(moved)[0, :, 8, 9], dense[0, :, 8, 9])
        moved[0, 0, 8, 14] += 5.0  # 5 px: inside the receptive field
        assert not torch.allclose(net.features(moved)[0, :, 8, 9], dense[0, :, 8, 9])


def test_unknown_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown cost network kind"):
        MatchingCostNet(CostNetSpec(kind="resnet"))
