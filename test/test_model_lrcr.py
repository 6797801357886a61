"""The LRCR recurrence: gradients reach every parameter from the step losses, every variant runs and feeds back
what the paper says, early exit, and the shared-view layout's mirror symmetry."""
from __future__ import annotations

import pytest
import torch

from lrcr_ros.model.comparative import consistency_error, induced_disparities
from lrcr_ros.model.lrcr import LRCR, VARIANTS, LRCRConfig

torch.set_num_threads(1)
D, H, W = 8, 10, 14


def _volumes(seed: int = 0, batch: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(batch, D, H, W, generator=g), torch.randn(batch, D, H, W, generator=g)


def _model(seed: int = 0, **cfg) -> LRCR:
    torch.manual_seed(seed)
    return LRCR(LRCRConfig(num_disparities=D, comparative_channels=4, **cfg))


def _step_loss(model: LRCR, vol_l, vol_r, gt_l, gt_r) -> torch.Tensor:
    """L1 on every step, both views (the paper's training loss)."""
    out = model(vol_l, vol_r)
    assert out.steps_run == model.cfg.steps
    return sum((dl - gt_l).abs().mean() + (dr - gt_r).abs().mean()
               for dl, dr in zip(out.disp_left, out.disp_right))


def _params_without_gradient(model: LRCR) -> list[str]:
    return [n for n, p in model.named_parameters() if p.grad is None or not bool(p.grad.abs().max() > 0)]


@pytest.mark.parametrize("share_views", [False, True])
@pytest.mark.parametrize("residual", [False, True])
def test_gradients_reach_every_parameter_from_the_step_losses(share_views: bool, residual: bool) -> None:
    model = _model(1, steps=2, share_views=share_views, residual=residual).train()
    vol_l, vol_r = _volumes(1)
    g = torch.Generator().manual_seed(2)
    gt_l, gt_r = torch.rand(1, 1, H, W, generator=g) * (D - 1), torch.rand(1, 1, H, W, generator=g) * (D - 1)
    names = [n for n, _ in model.named_parameters()]
    assert any(n.startswith("comparative.") for n in names)
    assert any(n.endswith("conv_h.weight") for n in names) and any(n.endswith("w_cf") for n in names)
    loss = _step_loss(model, vol_l, vol_r, gt_l, gt_r)
    loss.backward()
    if residual:
        # the residual head's last layer starts at zero (step 1 = the raw volume's estimate), so at
        # initialisation only it and the cost scale see a gradient; after one update everything does
        missing = _params_without_gradient(model)
        assert all(".head.4." not in n and not n.endswith("cost_scale") for n in missing)
        with torch.no_grad():
            for p in model.parameters():
                if p.grad is not None:
                    p -= 0.1 * p.grad
        model.zero_grad()
        _step_loss(model, vol_l, vol_r, gt_l, gt_r).backward()
    assert _params_without_gradient(model) == []


def test_nonrecurrent_gradients_skip_only_the_recurrent_weights() -> None:
    """Stage 1 (T = 1, H = C = 0): the W_h* and peephole-on-C_prev weights get no gradient, the rest do."""
    model = _model(2, steps=1, variant="nonrecurrent").train()
    vol_l, vol_r = _volumes(2)
    out = model(vol_l, vol_r)
    (out.disp_left[0].mean() + out.disp_right[0].mean()).backward()
    missing = set(_params_without_gradient(model))
    recurrent = {n for n, _ in model.named_parameters() if n.endswith(("conv_h.weight", "w_ci", "w_cf"))}
    assert missing == recurrent
    assert not any(n.startswith("comparative.") for n, _ in model.named_parameters())


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_variant_runs_and_returns_its_steps(variant: str) -> None:
    model = _model(3, steps=3, variant=variant).eval()
    vol_l, vol_r = _volumes(3, batch=2)
    with torch.no_grad():
        out = model(vol_l, vol_r)
    expected = 1 if variant == "nonrecurrent" else 3
    assert out.steps_run == expected
    for maps in (out.disp_left, out.disp_right, out.attention_left, out.attention_right):
        assert len(maps) == expected
        assert all(m.shape == (2, 1, H, W) for m in maps)
    for att in out.attention_left + out.attention_right:
        assert float(att.min()) >= 0.0 and float(att.max()) <= 1.0
    for disp in out.disp_left + out.disp_right:
        assert float(disp.min()) >= 0.0 and float(disp.max()) <= D - 1
    assert out.cost_left is not None and out.cost_left.shape == (2, D, H, W)


def test_full_variant_attention_is_the_comparative_branch_on_d_and_warped_d() -> None:
    model = _model(4, steps=3).eval()
    vol_l, vol_r = _volumes(4)
    with torch.no_grad():
        out = model(vol_l, vol_r)
        for k in range(3):
            i_l, i_r = induced_disparities(out.disp_left[k], out.disp_right[k])
            torch.testing.assert_close(out.attention_left[k], model.comparative[0](out.disp_left[k], i_l))
            torch.testing.assert_close(out.attention_right[k], model.comparative[1](out.disp_right[k], i_r))
        # the error map of step 1 is an input of step 2: changing the branch changes step 2, never step 1
        for branch in model.comparative:
            branch.conv2.bias.fill_(10.0)  # attention ~1 everywhere instead of ~0.5
        again = model(vol_l, vol_r)
    assert torch.equal(again.disp_left[0], out.disp_left[0])
    assert float((again.disp_left[1] - out.disp_left[1]).abs().max()) > 1e-6


def test_wo_atten_feeds_back_the_left_right_difference() -> None:
    model = _model(5, steps=2, variant="wo_atten").eval()
    vol_l, vol_r = _volumes(5)
    with torch.no_grad():
        out = model(vol_l, vol_r)
    for k in range(2):
        i_l, i_r = induced_disparities(out.disp_left[k], out.disp_right[k])
        torch.testing.assert_close(out.attention_left[k], consistency_error(out.disp_left[k], i_l))
        torch.testing.assert_close(out.attention_right[k], consistency_error(out.disp_right[k], i_r))


def test_wo_comp_views_do_not_see_each_other() -> None:
    """Without comparison a view's disparities at every step depend on its own cost volume only."""
    model = _model(6, steps=3, variant="wo_comp").eval()
    vol_l, vol_r = _volumes(6)
    with torch.no_grad():
        out = model(vol_l, vol_r)
        other = model(vol_l, torch.randn_like(vol_r))
    for k in range(3):
        torch.testing.assert_close(other.disp_left[k], out.disp_left[k])
    assert not torch.allclose(other.disp_right[-1], out.disp_right[-1])
    # the published last-step attention still says where the views disagree
    i_l, _ = induced_disparities(out.disp_left[-1], out.disp_right[-1])
    torch.testing.assert_close(out.attention_left[-1], consistency_error(out.disp_left[-1], i_l))
    # steps >= 2 differ from step 1 (the ConvLSTM state carries over)
    assert not torch.allclose(out.disp_left[1], out.disp_left[0])


def test_nonrecurrent_runs_one_step_and_ignores_recurrent_weights() -> None:
    model = _model(7, steps=5, variant="nonrecurrent").eval()
    vol_l, vol_r = _volumes(7)
    with torch.no_grad():
        out = model(vol_l, vol_r, steps=5)
        for name, p in model.named_parameters():
            if name.endswith(("conv_h.weight", "w_ci", "w_cf")):
                p.normal_()
        again = model(vol_l, vol_r, steps=5)
    assert out.steps_run == again.steps_run == 1
    torch.testing.assert_close(again.disp_left[0], out.disp_left[0])


def test_early_exit_stops_before_t_when_the_threshold_is_high() -> None:
    model = _model(8, steps=4).eval()
    vol_l, vol_r = _volumes(8)
    with torch.no_grad():
        assert model(vol_l, vol_r, early_exit=1.01).steps_run == 1  # attention < 1 everywhere: quiet at once
        assert model(vol_l, vol_r, early_exit=0.0).steps_run == 4  # never quiet
        assert model(vol_l, vol_r).steps_run == 4
        full = model(vol_l, vol_r)
        first = max(float(full.attention_left[0].mean()), float(full.attention_right[0].mean()))
        assert model(vol_l, vol_r, early_exit=first + 1e-6).steps_run == 1  # both views just below
        lo, hi = sorted((float(full.attention_left[0].mean()), float(full.attention_right[0].mean())))
        assert lo < hi
        assert model(vol_l, vol_r, early_exit=(lo + hi) / 2).steps_run > 1  # one view quiet is not enough
        model.cfg.early_exit = 1.01
        assert model(vol_l, vol_r).steps_run == 1
        assert model(vol_l, vol_r, steps=2).steps_run == 1


def test_shared_views_layout_is_mirror_symmetric() -> None:
    """share_views: the right view is the left network on flipped volumes, so mirroring the pair and swapping
    the views swaps (and mirrors) the results, at every step and for the attention too."""
    model = _model(9, steps=3, share_views=True).eval()
    vol_l, vol_r = _volumes(9)
    with torch.no_grad():
        out = model(vol_l, vol_r)
        mir = model(vol_r.flip(-1), vol_l.flip(-1))
    for k in range(3):
        torch.testing.assert_close(mir.disp_left[k], out.disp_right[k].flip(-1), atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(mir.disp_right[k], out.disp_left[k].flip(-1), atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(mir.attention_left[k], out.attention_right[k].flip(-1), atol=1e-5, rtol=1e-5)


def test_read_out_is_soft_in_training_and_configurable_at_inference() -> None:
    vol_l, vol_r = _volumes(10)
    local = _model(10, steps=1, regression="local", local_radius=0)
    with torch.no_grad():
        out = local.eval()(vol_l, vol_r)
        assert torch.equal(out.disp_left[0], out.cost_left.argmin(1, keepdim=True).float())  # radius 0 = WTA
        trained = local.train()(vol_l, vol_r)
    assert not torch.equal(trained.disp_left[0], trained.disp_left[0].round())
    # train_regression local: the inference window while training too (radius 0: the winner, differentiably)
    same = _model(10, steps=1, regression="local", local_radius=0, train_regression="local").train()
    with torch.no_grad():
        out = same(vol_l, vol_r)
    assert torch.equal(out.disp_left[0], out.cost_left.argmin(1, keepdim=True).float())
    with pytest.raises(ValueError, match="train_regression"):
        LRCRConfig(num_disparities=D, train_regression="hard")


def test_bad_configuration_and_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="variant"):
        LRCRConfig(num_disparities=D, variant="bogus")
    with pytest.raises(ValueError, match="unknown LRCR settings"):
        LRCRConfig.from_dict({"num_disparities": D, "colour": 1})
    with pytest.raises(ValueError, match="steps"):
        LRCRConfig(num_disparities=D, steps=0)
    cfg = LRCRConfig(num_disparities=D)
    assert cfg.hidden == [D, 2 * D, 2 * D, D] and cfg.head_channels == D
    model = _model(11, steps=1)
    with pytest.raises(ValueError, match="cost volumes"):
        model(torch.zeros(1, D + 1, H, W), torch.zeros(1, D + 1, H, W))


def test_keep_costs_false_keeps_only_the_last_step_cost():
    from lrcr_ros.model.lrcr import LRCR, LRCRConfig

    torch.manual_seed(0)
    model = LRCR(LRCRConfig(num_disparities=6, hidden=[3, 3], head_channels=6, steps=3)).eval()
    vl, vr = torch.rand(1, 6, 8, 12), torch.rand(1, 6, 8, 12)
    with torch.no_grad():
        every = model(vl, vr)
        last = model(vl, vr, keep_costs=False)
    assert len(every.costs_left) == 3 and len(last.costs_left) == 1 == len(last.costs_right)
    assert torch.equal(last.cost_left, every.cost_left) and torch.equal(last.disp_left[-1], every.disp_left[-1])


@pytest.mark.parametrize("share_views", [False, True])
def test_accumulate_adds_each_step_to_the_previous_one(share_views: bool) -> None:
    """With a head that outputs a constant c, step t's cost is scale x input + c (independent corrections) or
    scale x input + t x c (accumulate: successive updates); both views, both layouts."""
    vol_l, vol_r = _volumes(12)
    outs = {}
    for accumulate in (False, True):
        model = _model(12, steps=3, residual=True, accumulate=accumulate, share_views=share_views).eval()
        c = torch.linspace(-1.0, 1.0, D)
        with torch.no_grad():
            for view in model.views:
                view.head[-1].bias.copy_(c)
            outs[accumulate] = model(vol_l, vol_r)
        scale = float(model.views[0].cost_scale.detach())
        for t in range(3):
            n = t + 1 if accumulate else 1
            for cost, vol in ((outs[accumulate].costs_left[t], vol_l), (outs[accumulate].costs_right[t], vol_r)):
                torch.testing.assert_close(cost, scale * vol + n * c.view(1, D, 1, 1), atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="accumulate needs residual"):
        LRCRConfig(num_disparities=D, accumulate=True, residual=False)


@pytest.mark.parametrize("share_views", [False, True])
def test_attention_gate_weights_each_later_update_by_the_error_map(share_views: bool) -> None:
    """Head output c, error maps a_t: step 1 is scale x input + c, step t + 1 adds a_t x c pixel by pixel (a_t of
    that view, from step t); w/o comp has no map and stays ungated."""
    vol_l, vol_r = _volumes(12)
    c = torch.linspace(-1.0, 1.0, D).view(1, D, 1, 1)
    for variant in ("wo_atten", "wo_comp"):
        model = _model(12, steps=3, residual=True, accumulate=True, attention_gate=True, variant=variant,
                       share_views=share_views).eval()
        with torch.no_grad():
            for view in model.views:
                view.head[-1].bias.copy_(c.flatten())
            out = model(vol_l, vol_r)
        scale = float(model.views[0].cost_scale.detach())
        for costs, atts, vol in ((out.costs_left, out.attention_left, vol_l),
                                 (out.costs_right, out.attention_right, vol_r)):
            expected = scale * vol + c
            torch.testing.assert_close(costs[0], expected, atol=1e-5, rtol=1e-5)
            for t in (1, 2):
                gate = atts[t - 1] if variant == "wo_atten" else torch.ones_like(atts[t - 1])
                expected = expected + gate * c
                torch.testing.assert_close(costs[t], expected, atol=1e-5, rtol=1e-5)
        if variant == "wo_atten":
            assert float(out.attention_left[0].std()) > 0  # a real map, so the gate is not a constant
    with pytest.raises(ValueError, match="attention_gate needs accumulate"):
        LRCRConfig(num_disparities=D, residual=True, attention_gate=True)


def test_comparative_branch_can_start_as_a_left_right_check() -> None:
    """comparative_init consistency: sigmoid(4.5 |D - D'| - 4) per pixel, whatever the disparity range."""
    from lrcr_ros.model.comparative import ComparativeBranch

    for dnum in (16, 64):
        branch = ComparativeBranch(dnum, channels=4, init="consistency")
        disp = torch.full((1, 1, 5, 7), 10.0)
        induced = disp.clone()
        induced[0, 0, :, 1], induced[0, 0, :, 3], induced[0, 0, :, 5] = 11.0, 8.0, 10.5
        with torch.no_grad():
            err = branch(disp, induced)[0, 0]
        delta = (disp - induced).abs()[0, 0]
        torch.testing.assert_close(err, torch.sigmoid(4.5 * delta - 4.0))
        assert float(err[2, 0]) < 0.02 and 0.6 < float(err[2, 1]) < 0.65 and float(err[2, 3]) > 0.99
    with pytest.raises(ValueError, match="comparative_init"):
        ComparativeBranch(16, init="zeros")


@pytest.mark.parametrize("context_channels", [0, 3])
def test_first_layer_gates_computed_once_equal_the_convolution_of_the_whole_input(context_channels: int) -> None:
    """The cost volume's (and context's) part of the first layer is computed once per frame; each step adds the
    error map's part: the same gates as convolving concat(cost, error, context) every step."""
    from lrcr_ros.model.lrcr import ViewNetwork

    torch.manual_seed(0)
    cfg = LRCRConfig(num_disparities=6, hidden=[4, 4], head_channels=8, context_channels=context_channels)
    net = ViewNetwork(cfg)
    cost, error = torch.randn(2, 6, 5, 7), torch.rand(2, 1, 5, 7)
    context = torch.randn(2, context_channels, 5, 7) if context_channels else None
    whole, _ = net(cost, error, None, context=context)
    split, _ = net(cost, error, None, cost_gates=net.cost_gates(cost, context))
    assert torch.allclose(whole, split, atol=1e-5)


def test_an_lrcr_with_context_channels_needs_its_context() -> None:
    cfg = LRCRConfig(num_disparities=6, hidden=[4, 4], head_channels=8, context_channels=2, steps=2)
    model = LRCR(cfg).eval()
    vol = torch.rand(1, 6, 5, 7)
    with pytest.raises(ValueError, match="context_left must be"):
        model(vol, vol)
    ctx = torch.randn(1, 2, 5, 7)
    out = model(vol, vol, context_left=ctx, context_right=ctx)
    assert out.steps_run == 2
    # the context reaches the result: another context, another cost tensor after training-like perturbation
    with torch.no_grad():
        model.views[0].head[-1].weight.normal_()
    a = model(vol, vol, context_left=ctx, context_right=ctx).cost_left
    b = model(vol, vol, context_left=-ctx, context_right=-ctx).cost_left
    assert not torch.allclose(a, b)
