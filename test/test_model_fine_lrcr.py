"""The working-resolution LRCR: its cost window, its reads, its start as the identity, its config errors."""
from __future__ import annotations

import pytest
import torch

from lrcr_ros.errors import InputError
from lrcr_ros.model.fine_lrcr import (FineLRCR, FineLRCRConfig, FineView, cost_window, costs_at, normalise_window,
                                      partner_columns)


def test_cost_window_gathers_levels_around_the_centre_and_fills_outside_levels_with_the_highest_cost():
    volume = torch.arange(6, dtype=torch.float32).view(1, 6, 1, 1).repeat(1, 1, 1, 2)  # cost of level k: k
    volume[0, 2, 0, 1] = 10.0  # pixel 1's highest cost
    centre = torch.tensor([[[[1.0, 5.0]]]])
    win = cost_window(volume, centre, 2)
    assert win[0, :, 0, 0].tolist() == [5.0, 0.0, 1.0, 2.0, 3.0]  # level -1 is outside: the pixel's highest, 5
    assert win[0, :, 0, 1].tolist() == [3.0, 4.0, 5.0, 10.0, 10.0]  # levels 6, 7 outside: 10


def test_cost_window_keeps_a_bfloat16_volume_and_returns_float32():
    volume = torch.rand(1, 8, 3, 4).to(torch.bfloat16)
    win = cost_window(volume, torch.full((1, 1, 3, 4), 4.0), 1)
    assert win.dtype == torch.float32 and torch.equal(win, volume[:, 3:6].float())


def test_normalise_window_is_relative_to_each_pixels_lowest_cost_in_median_units_and_clipped():
    win = torch.tensor([3.0, 5.0, 7.0, 1003.0]).view(1, 4, 1, 1)
    out = normalise_window(win, clip=20.0)
    # relative costs 0, 2, 4, 1000; their median (torch: the lower middle) 2
    assert torch.allclose(out.flatten(), torch.tensor([0.0, 1.0, 2.0, 20.0]))


def test_costs_at_reads_the_window_linearly_between_levels_and_clamps_at_its_ends():
    win = torch.tensor([0.0, 10.0, 20.0, 30.0, 40.0]).view(1, 5, 1, 1)  # levels at offsets -2..2
    reads = costs_at(win, torch.tensor([[[[0.25]]]]), 1)  # offsets -0.75, 0.25, 1.25
    assert torch.allclose(reads.flatten(), torch.tensor([12.5, 22.5, 32.5]))
    far = costs_at(win, torch.tensor([[[[1.5]]]]), 1)  # 0.5, 1.5, 2.5 -> the last clamps to offset 2
    assert torch.allclose(far.flatten(), torch.tensor([25.0, 35.0, 40.0]))


def test_partner_columns_look_left_from_the_left_view_and_right_from_the_right_view():
    disp = torch.full((1, 1, 1, 4), 2.0)
    assert partner_columns(disp, "left").flatten().tolist() == [-2.0, -1.0, 0.0, 1.0]
    assert partner_columns(disp, "right").flatten().tolist() == [2.0, 3.0, 4.0, 5.0]


def views(h: int = 12, w: int = 20, seed: int = 0) -> tuple[FineView, FineView]:
    g = torch.Generator().manual_seed(seed)
    volume = torch.rand(1, 16, h, w, generator=g)
    image = torch.rand(1, 1, h, w, generator=g)
    disp = 4.0 + torch.rand(1, 1, h, w, generator=g)
    return FineView.from_volume(volume, disp, image, 4), FineView.from_volume(volume, disp + 0.5, image, 4)


@pytest.mark.parametrize("downsample,context", [(1, 0), (2, 0), (2, 4)])
def test_an_untrained_module_returns_its_input_disparities_and_attention_in_0_1(downsample: int, context: int):
    model = FineLRCR(FineLRCRConfig(downsample=downsample, context=context)).eval()
    left, right = views(h=13, w=21)  # odd sizes: the pooled grid is rounded up and upsampled back
    with torch.no_grad():
        out = model(left, right, 3)
    assert len(out) == 3
    for d_l, d_r, a_l, a_r in out:
        assert torch.equal(d_l, left.disparity) and torch.equal(d_r, right.disparity)
        assert a_l.shape == left.disparity.shape and 0 <= float(a_l.min()) and float(a_r.max()) <= 1


def test_a_trained_update_moves_the_disparities_by_at_most_max_update_per_step():
    model = FineLRCR(FineLRCRConfig(max_update=1.5)).eval()
    with torch.no_grad():
        model.update[-1].bias.fill_(100.0)  # saturate the update
        left, right = views()
        out = model(left, right, 2)
    assert torch.allclose(out[0][0] - left.disparity, torch.full_like(left.disparity, 1.5))
    assert torch.allclose(out[1][0] - left.disparity, torch.full_like(left.disparity, 3.0))


@pytest.mark.parametrize("context", [0, 4])
def test_the_module_runs_on_any_range_and_size_with_the_same_weights(context: int):
    model = FineLRCR(FineLRCRConfig(context=context)).eval()
    for h, w, d in ((8, 16, 6), (20, 40, 40), (3, 5, 4)):
        volume = torch.rand(1, d, h, w)
        disp = torch.rand(1, 1, h, w) * (d - 1)
        view = FineView.from_volume(volume, disp, torch.rand(1, 1, h, w), 4)
        with torch.no_grad():
            assert model(view, view, 1)[0][0].shape == (1, 1, h, w)


@pytest.mark.parametrize("context", [0, 4])
def test_gradients_reach_every_parameter_through_the_steps(context: int):
    model = FineLRCR(FineLRCRConfig(context=context))
    torch.nn.init.normal_(model.update[-1].weight, std=0.1)  # past the identity start
    left, right = views()
    out = model(left, right, 2)
    (out[-1][0].sum() + out[-1][2].sum()).backward()
    assert all(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in model.parameters())


@pytest.mark.parametrize("settings,text", [({"taps": 5, "radius": 4}, "taps"), ({"downsample": 3}, "downsample"),
                                           ({"channels": 0}, "channels"), ({"chanels": 8}, "unknown"),
                                           ({"context": 3}, "context"), ({"variant": "wo_x"}, "variant")])
def test_bad_settings_are_one_clear_error(settings: dict, text: str):
    with pytest.raises(InputError, match=text):
        FineLRCRConfig.from_dict(settings)


def trained(cfg: FineLRCRConfig) -> FineLRCR:
    model = FineLRCR(cfg).eval()
    torch.manual_seed(0)
    torch.nn.init.normal_(model.update[-1].weight, std=0.1)  # past the identity start
    return model


def test_the_wo_comp_ablation_never_compares_the_views():
    model = trained(FineLRCRConfig(variant="wo_comp"))
    assert model.comparative is None
    left, right = views()
    moved = FineView(right.disparity + 3.0, right.window, right.centre, right.image)  # another right disparity
    with torch.no_grad():
        a, b = model(left, right, 3), model(left, moved, 3)
    for (d_a, _, att_a, _), (d_b, _, _, _) in zip(a, b):
        assert torch.equal(d_a, d_b)  # the left view's refinement does not read the right view's disparity
        assert float(att_a.abs().max()) == 0.0  # and it has no error map
        assert not torch.equal(d_a, left.disparity)


def test_the_wo_atten_ablation_feeds_and_publishes_the_hand_made_map():
    from lrcr_ros.model.comparative import consistency_error
    from lrcr_ros.model.fine_lrcr import induced_disparity

    model = trained(FineLRCRConfig(variant="wo_atten", downsample=1))
    assert model.comparative is None
    left, right = views()
    with torch.no_grad():
        for d_l, d_r, a_l, a_r in model(left, right, 2):
            torch.testing.assert_close(a_l, consistency_error(d_l, induced_disparity(d_l, d_r, "left")))
            torch.testing.assert_close(a_r, consistency_error(d_r, induced_disparity(d_r, d_l, "right")))


def test_the_nonrecurrent_ablation_runs_one_step_and_the_full_model_keeps_its_weights():
    left, right = views()
    with torch.no_grad():
        assert len(trained(FineLRCRConfig(variant="nonrecurrent"))(left, right, 4)) == 1
    full = set(FineLRCR(FineLRCRConfig()).state_dict())
    assert {k for k in full if k.startswith("comparative.")}
    assert set(FineLRCR(FineLRCRConfig(variant="wo_atten")).state_dict()) == {
        k for k in full if not k.startswith("comparative.")}
