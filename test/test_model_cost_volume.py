"""Cost volumes: the banded product equals the per-disparity reference, the right volume's index relation, the
decision head's volume against a direct evaluation, and the optimum of a shifted texture at the true shift."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from lrcr_ros.model.cost_net import CostNetSpec, MatchingCostNet, load_pretrained_mccnn
from lrcr_ros.model import cost_volume
from lrcr_ros.model.cost_volume import (
    cost_volumes, cropped_right_volume, decision_cost_volume, dot_cost_volume, dot_cost_volume_naive, INVALID_COST,
    is_channels_last, one_sided_cost_volumes, one_sided_layout, right_volume_from_left, two_sided_frame,
)
from lrcr_ros.model.stereo_model import StereoModel, replicate_columns
from lrcr_ros.presets import Preset

torch.set_num_threads(1)


@pytest.mark.parametrize("num_disparities", [1, 5, 16, 37, 64])
@pytest.mark.parametrize("tile", [None, 7, 16, 64])
def test_banded_volume_equals_naive(num_disparities: int, tile: int | None) -> None:
    """Widths that are not multiples of the tile, D larger than the width, and row chunking (small chunks)."""
    torch.manual_seed(num_disparities)
    for width in (10, 33, 100):
        left, right = torch.randn(2, 6, 3, width), torch.randn(2, 6, 3, width)
        ref = dot_cost_volume_naive(left, right, num_disparities, invalid_cost=1.0)
        for chunk in (300, 24_000_000):
            out = dot_cost_volume(left, right, num_disparities, 1.0, tile=tile, max_chunk_elements=chunk)
            assert out.shape == (2, num_disparities, 3, width)
            torch.testing.assert_close(out, ref, atol=1e-5, rtol=1e-5)


def test_naive_volume_values_written_out() -> None:
    torch.manual_seed(0)
    left, right = torch.randn(1, 4, 2, 9), torch.randn(1, 4, 2, 9)
    vol = dot_cost_volume_naive(left, right, 4, invalid_cost=7.0)
    for d in range(4):
        for x in range(9):
            expected = 7.0 if x < d else -float((left[0, :, 1, x] * right[0, :, 1, x - d]).sum())
            assert vol[0, d, 1, x].item() == pytest.approx(expected, abs=1e-5)


def test_right_volume_obeys_index_relation_and_direct_definition() -> None:
    """C_R[d, y, x] = C_L[d, y, x + d] = cost(R(x), L(x + d)); x + d >= W is invalid."""
    torch.manual_seed(1)
    w, dnum = 20, 6
    left, right = torch.randn(1, 5, 4, w), torch.randn(1, 5, 4, w)
    vol_l = dot_cost_volume(left, right, dnum, 1.0)
    vol_r = right_volume_from_left(vol_l, 1.0)
    for d in range(dnum):
        torch.testing.assert_close(vol_r[:, d, :, : w - d], vol_l[:, d, :, d:])
        assert bool((vol_r[:, d, :, w - d:] == 1.0).all())
        direct = -(right[..., : w - d] * left[..., d:]).sum(1)
        torch.testing.assert_close(vol_r[:, d, :, : w - d], direct, atol=1e-5, rtol=1e-5)


def _small_hybrid_net() -> MatchingCostNet:
    torch.manual_seed(2)
    net = MatchingCostNet(CostNetSpec(kind="highway_hybrid", channels=8, hybrid_hidden=16, hybrid_layers=2))
    return net.eval()


def test_decision_volume_matches_direct_per_disparity_evaluation() -> None:
    """-sigmoid(fl_blocks(concat(f_L(x), f_R(x - d)))) per disparity, row chunking on."""
    net = _small_hybrid_net()
    w, dnum = 17, 5
    left, right = torch.randn(1, 8, 3, w), torch.randn(1, 8, 3, w)
    with torch.no_grad():
        vol = decision_cost_volume(net, left, right, dnum, invalid_cost=0.0, max_chunk_elements=100)
        for d in range(dnum):
            shifted = right[..., : w - d]
            direct = -torch.sigmoid(net.decision.fl_blocks(torch.cat([left[..., d:], shifted], 1)))[:, 0]
            torch.testing.assert_close(vol[:, d, :, d:], direct, atol=1e-6, rtol=1e-5)
            assert bool((vol[:, d, :, :d] == 0.0).all())


def test_hybrid_head_averages_fast_and_decision_costs() -> None:
    net = _small_hybrid_net()
    w, dnum = 15, 4
    left = F.normalize(torch.randn(1, 8, 2, w), dim=1)
    right = F.normalize(torch.randn(1, 8, 2, w), dim=1)
    with torch.no_grad():
        vol_l, vol_r = cost_volumes(net, left, right, dnum, head="hybrid")
        assert cost_volumes(net, left, right, dnum, head="auto")[0].equal(vol_l)  # highway hybrid -> hybrid
        for d in range(dnum):
            fast = -(left[..., d:] * right[..., : w - d]).sum(1)
            dec = -torch.sigmoid(net.decision.fl_blocks(torch.cat([left[..., d:], right[..., : w - d]], 1)))[:, 0]
            torch.testing.assert_close(vol_l[:, d, :, d:], 0.5 * (fast + dec), atol=1e-6, rtol=1e-5)
            assert bool((vol_l[:, d, :, :d] == 0.5).all())
        torch.testing.assert_close(vol_r, right_volume_from_left(vol_l, 0.5))
    with pytest.raises(ValueError, match="decision network"):
        cost_volumes(MatchingCostNet(CostNetSpec("highway_fast", channels=8)), left, right, dnum, head="decision")
    with pytest.raises(ValueError, match="unknown cost head"):
        cost_volumes(net, left, right, dnum, head="bogus")


def test_entries_without_a_partner_get_the_worst_cost_of_each_head() -> None:
    torch.manual_seed(0)
    left, right = torch.randn(1, 8, 4, 10), torch.randn(1, 8, 4, 10)
    fast = MatchingCostNet(CostNetSpec("highway_fast", channels=8))
    for head, net in (("fast", fast), ("decision", _small_hybrid_net()), ("hybrid", _small_hybrid_net())):
        feats_l, feats_r = (left, right) if head == "fast" else (left[:, :net.spec.channels], right[:, :net.spec.channels])
        vol_l, vol_r = cost_volumes(net, feats_l, feats_r, 4, head=head)
        assert torch.all(vol_l[0, 3, :, :3] == INVALID_COST[head]) and torch.all(vol_r[0, 3, :, -3:] == INVALID_COST[head])
    assert INVALID_COST == {"fast": 1.0, "decision": 0.0, "hybrid": 0.5}


def _shifted_texture(shift: int, h: int = 48, w: int = 96, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Random smoothed texture; the right view is the scene shifted: L(x) = R(x - shift)."""
    rng = np.random.default_rng(seed)
    big = rng.normal(size=(h, w + shift))
    big = (big + np.roll(big, 1, 1) + np.roll(big, 1, 0)) / 3
    left = big[:, :w]
    right = big[:, shift: shift + w]
    return left.astype(np.float32), right.astype(np.float32)


@pytest.mark.parametrize("shift", [3, 9])
def test_random_feature_volume_has_its_minimum_at_the_true_shift(shift: int) -> None:
    """Features that are the texture itself (random per-pixel vectors) shifted by k px: argmin C_L = k."""
    torch.manual_seed(3)
    h, w, dnum = 6, 40, 16
    big = F.normalize(torch.randn(1, 8, h, w + shift), dim=1)
    left, right = big[..., :w], big[..., shift:]
    vol_l, vol_r = cost_volumes(MatchingCostNet(CostNetSpec("mccnn_fast")), left, right, dnum, head="fast")
    assert bool((vol_l.argmin(1)[..., shift:] == shift).all())
    assert bool((vol_r.argmin(1)[..., : w - shift] == shift).all())


def test_mccnn_volume_of_shifted_texture_has_its_minimum_at_the_true_shift() -> None:
    """Pretrained MC-CNN fast features of a shifted random texture: WTA = shift away from the borders."""
    net = load_pretrained_mccnn("mccnn_fast").eval()
    shift, dnum = 7, 16
    left, right = _shifted_texture(shift)
    std = lambda a: torch.from_numpy((a - a.mean()) / a.std())[None, None]  # noqa: E731
    with torch.no_grad():
        feats = net.features(torch.cat([std(left), std(right)], 0))
        vol_l, vol_r = cost_volumes(net, feats[:1], feats[1:], dnum)
    interior = (slice(5, -5), slice(shift + 5, -5))  # 5 px: the receptive radius, padded by replication
    wta_l = vol_l.argmin(1)[0][interior]
    assert float((wta_l == shift).float().mean()) > 0.99
    wta_r = vol_r.argmin(1)[0][5:-5, 5: -shift - 5]
    assert float((wta_r == shift).float().mean()) > 0.99


def test_cropped_volumes_equal_the_crop_of_the_full_ones_in_both_layouts() -> None:
    """``crop`` (the border padding): the skewed right volume of a channels-last left volume equals the right
    volume cut out of the full one; a plain (B, D, H, W) volume takes the per-disparity path to the same values."""
    torch.manual_seed(4)
    dnum, pad = 6, 7
    left = torch.nn.functional.normalize(torch.randn(2, 8, 5, 40), dim=1)
    right = torch.nn.functional.normalize(torch.randn(2, 8, 5, 40), dim=1)
    net = MatchingCostNet(CostNetSpec("mccnn_fast"))
    full_l, full_r = cost_volumes(net, left, right, dnum, head="fast")
    crop_l, crop_r = cost_volumes(net, left, right, dnum, head="fast", crop=pad)
    assert is_channels_last(crop_l) and is_channels_last(crop_r)
    torch.testing.assert_close(crop_l, full_l[..., pad:-pad])
    torch.testing.assert_close(crop_r, full_r[..., pad:-pad])
    torch.testing.assert_close(cropped_right_volume(full_l, pad), full_r[..., pad:-pad])
    plain = full_l.contiguous()
    torch.testing.assert_close(right_volume_from_left(plain, 1.0), full_r)
    with pytest.raises(ValueError, match="pad >= D - 1"):
        cropped_right_volume(full_l, dnum - 2)


@pytest.mark.parametrize("width,dnum", [(37, 7), (50, 20), (10, 16), (480, 96), (61, 2)])
def test_one_sided_layout_tiles_cover_every_column_the_volumes_read(width: int, dnum: int) -> None:
    tile, cols = one_sided_layout(width, dnum)
    assert tile >= dnum - 1 and cols % tile == 0
    assert width + dnum - 1 <= cols < width + dnum - 1 + tile


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
@pytest.mark.parametrize("channels_last", [True, False])
@pytest.mark.parametrize("b,width,dnum,extra", [(1, 37, 7, 0), (2, 50, 20, 0), (1, 10, 16, 3), (1, 45, 9, 5)])
def test_one_sided_volumes_equal_the_two_sided_ones(dtype, channels_last, b, width, dnum, extra) -> None:
    """The fused path (aligned tile products + the compiled read-out) gives exactly the values of the banded
    product on the two-sided frame, cropped, for both views; features as wide as the layout or wider, in either
    memory format."""
    torch.manual_seed(width + dnum)
    cols = one_sided_layout(width, dnum)[1] + extra
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    left, right = (torch.randn(b, 8, 4, cols).to(dtype).contiguous(memory_format=fmt) for _ in range(2))
    got_l, got_r = one_sided_cost_volumes(left, right, dnum, width)
    both_l, both_r = two_sided_frame(left, right, dnum, width)
    full = dot_cost_volume(both_l, both_r, dnum)
    assert got_l.shape == got_r.shape == (b, dnum, 4, width)
    assert is_channels_last(got_l) and is_channels_last(got_r) and got_l.dtype == torch.float32
    assert torch.equal(got_l, full[..., dnum - 1: dnum - 1 + width])
    assert torch.equal(got_r, cropped_right_volume(full, dnum - 1))
    # the index relations themselves, on the one-sided columns: C_L(x, d) = -<L(x), R(x - d)>, C_R = C_L(x + d)
    lf, rf = left.float(), right.float()
    for x, d in [(0, dnum - 1), (width - 1, 0), (width // 2, dnum // 2)]:
        want = -(lf[:, :, :, x] * rf[:, :, :, x - d + dnum - 1]).sum(1)
        torch.testing.assert_close(got_l[:, d, :, x], want, rtol=0.02 if dtype == torch.bfloat16 else 1e-5,
                                   atol=0.05 if dtype == torch.bfloat16 else 1e-5)
        torch.testing.assert_close(got_r[:, d, :, x], -(lf[:, :, :, x + d] * rf[:, :, :, x + dnum - 1]).sum(1),
                                   rtol=0.02 if dtype == torch.bfloat16 else 1e-5,
                                   atol=0.05 if dtype == torch.bfloat16 else 1e-5)


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_one_sided_volumes_in_several_chunks_equal_those_in_one(dtype) -> None:
    """Frames larger than one chunk of tile products (every real frame) read strided chunks of one buffer: the
    values are those of a single chunk, for float32 and for bfloat16 products."""
    from lrcr_ros.model.cost_volume import _fused_one_sided_volumes

    torch.manual_seed(4)
    width, dnum = 40, 9
    cols = one_sided_layout(width, dnum)[1]
    left, right = (torch.randn(1, 8, 6, cols).to(dtype).contiguous(memory_format=torch.channels_last)
                   for _ in range(2))
    whole = _fused_one_sided_volumes(left, right, dnum, width, max_chunk_elements=10**9)
    whole = tuple(v.clone() for v in whole)  # the volumes live in kept buffers (lrcr_ros/runtime.py)
    tile = one_sided_layout(width, dnum)[0]
    per_row = (cols // tile) * 2 * tile * tile
    for rows in (1, 4):  # 4 rows a chunk: the last of the 6 rows' chunks is a strided part of the buffer
        chunked = _fused_one_sided_volumes(left, right, dnum, width, max_chunk_elements=rows * per_row)
        for a, b in zip(whole, chunked):
            assert torch.equal(a, b)


def test_one_sided_volumes_take_the_torch_path_with_gradients_and_check_their_inputs() -> None:
    torch.manual_seed(1)
    dnum, width = 5, 20
    cols = one_sided_layout(width, dnum)[1]
    left = torch.randn(1, 4, 3, cols, requires_grad=True)
    right = torch.randn(1, 4, 3, cols)
    vol_l, vol_r = one_sided_cost_volumes(left, right, dnum, width)
    with torch.no_grad():
        ref_l, ref_r = one_sided_cost_volumes(left.detach(), right, dnum, width)
    torch.testing.assert_close(vol_l, ref_l)
    torch.testing.assert_close(vol_r, ref_r)
    (vol_l.sum() + vol_r.sum()).backward()
    assert left.grad is not None and bool(left.grad.abs().sum() > 0)
    with pytest.raises(ValueError, match="narrower"):
        one_sided_cost_volumes(left.detach()[..., : width + dnum - 2], right[..., : width + dnum - 2], dnum, width)
    with pytest.raises(ValueError, match="differ in shape"):
        one_sided_cost_volumes(left.detach(), right[..., :-1], dnum, width)


@pytest.mark.parametrize("head", ["fast", "hybrid"])
def test_padded_model_volumes_equal_matching_on_images_padded_on_both_sides(head: str, monkeypatch) -> None:
    """``pad_borders``: the one-sided layout (left image extended on its right, right image on its left) gives
    the volumes of the two-sided one (both images extended by the range on both sides, matched, cropped); the
    fast head takes the fused path."""
    fused_calls = []
    fused = cost_volume._fused_one_sided_volumes
    monkeypatch.setattr(cost_volume, "_fused_one_sided_volumes", lambda *a, **k: fused_calls.append(1) or fused(*a, **k))
    kind = "mccnn_fast" if head == "fast" else "highway_hybrid"
    dnum = 9
    preset = Preset.from_dict({"name": "p", "cost_network": {"kind": kind, "channels": 8}, "cost_head": head,
                               "max_disparity": dnum, "scale": 1.0, "method": "wta", "pad_borders": True})
    model = StereoModel(preset).eval()
    torch.manual_seed(2)
    left, right = torch.randn(1, 1, 6, 30), torch.randn(1, 1, 6, 30)
    with torch.no_grad():
        feats = model.features(left, right)
        vol_l, vol_r = model.volumes_from_features(feats)
        both = F.pad(torch.cat([left, right]), (dnum, dnum, 0, 0), mode="replicate")
        ref = model.cost_net.features(both)
        ref_l, ref_r = cost_volumes(model.cost_net, ref[:1], ref[1:], dnum, head, crop=dnum)
    assert feats.right_lead == dnum - 1 and feats.width == 30
    assert len(fused_calls) == (1 if head == "fast" else 0)
    torch.testing.assert_close(vol_l, ref_l)
    torch.testing.assert_close(vol_r, ref_r)
    view_l, view_r = feats.views()
    torch.testing.assert_close(view_l, ref[:1, ..., dnum:-dnum])
    torch.testing.assert_close(view_r, ref[1:, ..., dnum:-dnum])


def test_replicate_columns_picks_each_maps_columns_and_repeats_its_borders() -> None:
    maps = torch.arange(2 * 3 * 2 * 5, dtype=torch.float32).view(2, 3, 2, 5)
    got = replicate_columns(maps, [-2, 3], 6)
    cols = [np.clip(np.arange(-2, 4), 0, 4), np.clip(np.arange(3, 9), 0, 4)]  # [0 0 0 1 2 3], [3 4 4 4 4 4]
    expected = torch.stack([maps[i][..., torch.from_numpy(c)] for i, c in enumerate(cols)])
    assert got.shape == (2, 3, 2, 6) and is_channels_last(got)
    torch.testing.assert_close(got, expected, rtol=0, atol=0)


@pytest.mark.parametrize("dnum, width", [(3, 17), (20, 30)])
def test_padded_features_equal_the_tower_run_on_the_whole_one_sided_extension(dnum: int, width: int) -> None:
    """The tower runs on the images extended by its receptive radius only; the rest of the one-sided extension
    (the left image to the tiled width on its right, the right image by D - 1 on its left) is copied. Equal to
    running the tower on the whole extension, also for a range shorter than the radius."""
    preset = Preset.from_dict({"name": "p", "cost_network": {"kind": "mccnn_fast", "channels": 8},
                               "cost_head": "fast", "max_disparity": dnum, "scale": 1.0, "method": "wta",
                               "pad_borders": True})
    model = StereoModel(preset).eval()
    torch.manual_seed(3)
    left, right = torch.randn(1, 1, 7, width), torch.randn(1, 1, 7, width)
    lead = dnum - 1
    _, tiled = one_sided_layout(width, dnum)
    with torch.no_grad():
        maps = model.features(left, right).maps
        whole = torch.cat([F.pad(left, (0, tiled - width, 0, 0), mode="replicate"),
                           F.pad(right, (lead, tiled - width - lead, 0, 0), mode="replicate")])
        ref = model.cost_net.features(whole)
    assert maps.shape == ref.shape and is_channels_last(maps)
    torch.testing.assert_close(maps, ref)
