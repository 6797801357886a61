"""The coarse-to-fine pieces: pooling a cost volume, placing pooled disparities back, the guided read-out, the
compiled SGM."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from lrcr_ros.model.coarse import (CoarseConfig, guided_disparity, guided_disparity_torch, pool_volume,
                                   upsample_coarse_disparity)
from lrcr_ros.model.disparity import winner_takes_all
from lrcr_ros.model.sgm import SGMConfig, sgm_aggregate, sgm_aggregate_compiled, sgm_aggregate_torch
from lrcr_ros.settings import InputError


def _ramp_volume(true_d: float, dnum: int, h: int = 8, w: int = 12) -> torch.Tensor:
    """Costs |d - true_d| at every pixel."""
    d = torch.arange(dnum, dtype=torch.float32).view(1, -1, 1, 1)
    return (d - true_d).abs().expand(1, dnum, h, w).contiguous()


def test_pool_factor_brings_any_range_to_the_levels() -> None:
    cfg = CoarseConfig(levels=32, min_pool=2)
    assert [cfg.pool_factor(n) for n in (8, 32, 64, 65, 128, 129)] == [2, 2, 2, 4, 4, 8]
    assert CoarseConfig(levels=32, min_pool=1).pool_factor(32) == 1
    assert cfg.window(4) == 4 and CoarseConfig(radius=3).window(4) == 3
    with pytest.raises(InputError, match="power of two"):
        CoarseConfig.from_dict({"min_pool": 3})
    whole = CoarseConfig(levels=32, min_pool=2, factors="integers")
    assert [whole.pool_factor(n) for n in (8, 32, 64, 65, 96, 97, 128, 192)] == [2, 2, 2, 3, 3, 4, 4, 6]
    assert CoarseConfig(levels=32, min_pool=3, factors="integers").pool_factor(40) == 3
    with pytest.raises(InputError, match="factors"):
        CoarseConfig.from_dict({"factors": "odd"})


@pytest.mark.parametrize("shape,factor,levels", [((1, 7, 5, 9), 2, 4), ((2, 20, 9, 13), 4, 8), ((1, 13, 6, 6), 1, 16),
                                                 ((1, 96, 30, 41), 4, 32),
                                                 ((1, 96, 31, 40), 3, 32)])
def test_compiled_pool_volume_equals_the_torch_one(shape, factor, levels) -> None:
    """A channels-last float32 volume takes the compiled pass; a plain one the torch ops: the same values."""
    torch.manual_seed(shape[1])
    vol = torch.randn(*shape)
    compiled = pool_volume(vol.contiguous(memory_format=torch.channels_last), factor, levels)
    reference = pool_volume(vol.contiguous(), factor, levels)
    assert compiled.is_contiguous() and compiled.shape == reference.shape
    assert torch.equal(compiled, reference)


def test_pool_volume_takes_the_group_minimum_and_the_block_mean() -> None:
    vol = torch.arange(4 * 2 * 4, dtype=torch.float32).view(1, 4, 2, 4)  # D=4, H=2, W=4
    out = pool_volume(vol, 2, 3)
    assert out.shape == (1, 3, 1, 2)
    # level 0 = min over d in {0, 1} = the d = 0 slice; its 2x2 blocks: (0 + 1 + 4 + 5) / 4, (2 + 3 + 6 + 7) / 4
    assert out[0, 0, 0].tolist() == [2.5, 4.5]
    assert out[0, 1, 0].tolist() == [18.5, 20.5]  # the d = 2 slice (16..23)
    # the padded level is each block's worst cost: the d = 3 slice's block means (24..31)
    assert out[0, 2, 0].tolist() == [26.5, 28.5]
    with pytest.raises(ValueError, match="more than"):
        pool_volume(vol, 1, 3)


def test_pool_volume_keeps_the_minimum_at_the_pooled_level_of_the_true_disparity() -> None:
    for true_d in (0.0, 5.0, 17.0, 30.0):
        coarse = pool_volume(_ramp_volume(true_d, 32), 4, 16)
        assert int(winner_takes_all(coarse)[0, 0, 0, 0]) == int(true_d // 4)


def test_upsampled_coarse_disparity_lands_on_the_fine_level_centres() -> None:
    coarse = torch.full((1, 1, 3, 5), 2.0)
    up = upsample_coarse_disparity(coarse, 4, (12, 20))
    assert up.shape == (1, 1, 12, 20)
    assert torch.allclose(up, torch.full_like(up, 2 * 4 + 1.5))  # level 2 pooled fine levels 8..11
    assert upsample_coarse_disparity(coarse, 1, (3, 5)) is coarse
    third = upsample_coarse_disparity(torch.full((1, 1, 4, 7), 2.0), 3, (11, 20))  # a whole factor, not 2^k
    assert third.shape == (1, 1, 11, 20) and torch.allclose(third, torch.full_like(third, 2 * 3 + 1.0))
    cropped = upsample_coarse_disparity(torch.zeros(1, 1, 3, 5), 2, (5, 9))  # odd sizes: ceil on the way down
    assert cropped.shape == (1, 1, 5, 9)


def test_guided_disparity_finds_the_true_minimum_near_the_guide_and_only_there() -> None:
    vol = _ramp_volume(13.3, 40)
    vol[:, 30] = -5.0  # a stronger but distant minimum: outside the window it must not win
    guide = torch.full((1, 1, 8, 12), 12.0)
    out = guided_disparity(vol, guide, radius=3)
    assert torch.allclose(out, torch.full_like(out, 13.3), atol=0.21)  # parabola on |d - 13.3| is close
    assert torch.equal(guided_disparity(vol, guide, 3, subpixel=False), torch.full_like(out, 13.0))
    far = guided_disparity(vol, torch.full((1, 1, 8, 12), 29.0), radius=2, subpixel=False)
    assert torch.equal(far, torch.full_like(far, 30.0))
    edge = guided_disparity(vol, torch.full((1, 1, 8, 12), 39.6), radius=2, subpixel=False)
    assert float(edge.max()) <= 39  # windows clipped at the last level


def test_compiled_guided_read_out_equals_the_torch_one_in_both_layouts() -> None:
    """Same winners (ties to the lowest level), same parabola bits; guides off the range and on .5 included."""
    torch.manual_seed(5)
    vol = torch.rand(2, 17, 9, 13)
    vol[:, 4:6] = 0.25  # ties
    guide = torch.cat([torch.rand(1, 1, 9, 13) * 20 - 2, torch.full((1, 1, 9, 13), 4.5)], 0)
    for volume in (vol, vol.contiguous(memory_format=torch.channels_last)):
        for radius in (0, 1, 3):
            for sub in (True, False):
                got = guided_disparity(volume, guide, radius, sub)
                assert got.shape == (2, 1, 9, 13) and got.dtype == torch.float32
                assert torch.equal(got, guided_disparity_torch(vol, guide, radius, sub)), (radius, sub)
    assert guided_disparity(vol.requires_grad_(), guide, 2).requires_grad  # gradients: the torch path


@pytest.mark.parametrize("shape", [(2, 9, 7, 11), (1, 5, 6, 37), (1, 3, 1, 20), (1, 4, 5, 1), (1, 1, 4, 6)])
def test_compiled_sgm_equals_the_torch_recurrence(shape) -> None:
    """Also where the vertical paths run in several bands of columns (the last one partial), and on single
    rows, single columns and a single level."""
    torch.manual_seed(0)
    cost = torch.rand(*shape)
    guide = torch.randn(shape[0], 1, *shape[2:])
    for cfg in (SGMConfig(enabled=True, p1=0.2, p2=1.0, gradient_scale=0.5), SGMConfig(enabled=True, p1=0.1, p2=2.0)):
        ref = sgm_aggregate_torch(cost, cfg, guide)
        assert torch.allclose(sgm_aggregate_compiled(cost, cfg, guide), ref, atol=1e-5)
        assert torch.allclose(sgm_aggregate(cost, cfg, guide), ref, atol=1e-5)


@pytest.mark.parametrize("shape", [(5, 37, 150), (3, 20, 70), (9, 6, 129), (1, 5, 7), (2, 1, 1), (4, 3, 64)])
def test_the_plane_sgm_equals_the_torch_recurrence(shape) -> None:
    """The full-resolution step's kernel on (K, H, W) planes: several column bands (the last one partial, or
    exactly one band of 64), single rows and columns, a single level; penalties edge-aware and constant."""
    from lrcr_ros.model.sgm import edge_penalties, sgm_aggregate_planes

    rng = np.random.default_rng(sum(shape))
    cost = rng.random(shape, dtype=np.float32)
    guide = torch.from_numpy(rng.normal(size=(1, 1, *shape[1:])).astype(np.float32))
    for cfg in (SGMConfig(enabled=True, p1=0.3, p2=2.0, gradient_scale=0.25), SGMConfig(enabled=True, p1=0.0, p2=1.0)):
        ref = sgm_aggregate_torch(torch.from_numpy(cost)[None], cfg, guide)[0].numpy()
        pen_x, pen_y = edge_penalties(guide, cfg, (1, *shape[1:]))
        got = sgm_aggregate_planes(cost, pen_x[0].numpy(), pen_y[0].numpy(), cfg.p1)
        assert got.shape == shape and got.dtype == np.float32
        np.testing.assert_allclose(got, ref, atol=1e-5)
    with pytest.raises(ValueError, match="p1"):
        sgm_aggregate_planes(cost, pen_x[0].numpy(), pen_y[0].numpy(), -0.1)


def test_a_model_at_another_range_shares_its_weights_and_pools_more() -> None:
    from lrcr_ros.model.stereo_model import StereoModel
    from lrcr_ros.presets import resolve_model

    preset = resolve_model("lrcr_coarse")
    model = StereoModel(preset, load_pretrained=False)
    wide = model.at_geometry(preset.with_max_disparity(256))
    assert wide.lrcr is model.lrcr and wide.cost_net is model.cost_net
    assert (model.pool_factor, wide.pool_factor) == (2, 4) and model.preset.max_disparity == 128
    with pytest.raises(ValueError, match="same preset"):
        model.at_geometry(resolve_model("fast"))
