"""Values of semi-global aggregation, border padding, the left-right check and hole filling."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from lrcr_ros.model.disparity import winner_takes_all
from lrcr_ros.model.postprocess import (PostProcessConfig, disparity_edges, error_refill, fill_holes_from_left,
                                       filter_disparity, joint_bilateral_filter, left_right_fill, refill,
                                       weighted_median_fill)
from lrcr_ros.model.sgm import SGMConfig, _aggregate_rows, sgm_aggregate
from lrcr_ros.model.stereo_model import StereoModel
from lrcr_ros.presets import Preset


def test_zero_penalties_leave_the_volume_unchanged():
    cost = torch.rand(1, 5, 6, 7)
    out = sgm_aggregate(cost, SGMConfig(enabled=True, p1=0.0, p2=0.0))
    assert torch.allclose(out, cost, atol=1e-6)


def test_one_pass_by_hand():
    # one scanline, 3 disparities, 2 columns: L(x1, d) = C(x1, d) + min(L(x0, d), L(x0, d+-1) + P1, min L(x0) + P2)
    # - min L(x0)
    c = torch.tensor([[[0.0, 1.0], [2.0, 0.0], [3.0, 5.0]]])  # (N=1, D=3, W=2)
    p1, p2 = 0.5, 1.5
    out = _aggregate_rows(c, p1, torch.full((1, 2), p2))
    prev = [0.0, 2.0, 3.0]
    m = min(prev)
    expect = [1.0 + min(prev[0], prev[1] + p1, m + p2) - m,
              0.0 + min(prev[1], min(prev[0], prev[2]) + p1, m + p2) - m,
              5.0 + min(prev[2], prev[1] + p1, m + p2) - m]
    assert out[0, :, 0].tolist() == [0.0, 2.0, 3.0]
    assert out[0, :, 1].tolist() == pytest.approx(expect)


def test_smoothness_removes_an_isolated_outlier():
    d_true, dnum = 3, 8
    cost = torch.ones(1, dnum, 9, 9)
    cost[:, d_true] = 0.0
    cost[:, 6, 4, 4] = -0.3  # one pixel prefers disparity 6, slightly
    assert winner_takes_all(cost)[0, 0, 4, 4] == 6
    agg = sgm_aggregate(cost, SGMConfig(enabled=True, p1=0.2, p2=1.0))
    assert (winner_takes_all(agg) == d_true).all()


def test_edge_aware_penalty_is_smaller_across_image_edges():
    from lrcr_ros.model.sgm import _edge_penalty

    guide = torch.zeros(1, 1, 2, 4)
    guide[..., 2:] = 3.0
    pen = _edge_penalty(guide, 2.0, 1.0, -1)
    assert pen[0, 0, 2] == pytest.approx(2.0 / (1 + 3.0)) and pen[0, 0, 1] == pytest.approx(2.0)


def test_fill_holes_from_left_values():
    row = np.array([[np.nan, 5.0, np.nan, np.nan, 2.0, np.nan], [np.nan] * 6], np.float32)
    out = fill_holes_from_left(row)
    assert out[0].tolist() == [5.0, 5.0, 5.0, 5.0, 2.0, 2.0]  # the leading hole takes its right neighbour
    assert out[1].tolist() == [0.0] * 6


def test_left_right_fill_replaces_only_inconsistent_pixels():
    disp = torch.tensor([[[[4.0, 4.0, 9.0, 4.0]]]])
    induced = torch.tensor([[[[4.0, 4.2, 4.0, 4.0]]]])
    out = left_right_fill(disp, induced, 1.0, "left")
    assert out.flatten().tolist() == [4.0, 4.0, 4.0, 4.0]
    disp_r = torch.tensor([[[[4.0, 9.0, 2.0, 2.0]]]])
    out_r = left_right_fill(disp_r, torch.tensor([[[[4.0, 2.0, 2.0, 2.0]]]]), 1.0, "right")
    assert out_r.flatten().tolist() == [4.0, 2.0, 2.0, 2.0]  # the right view fills from its right


def test_left_right_fill_also_refills_the_pixels_of_an_extra_mask():
    """``also`` (the attention mask of ``attention_fill``): those pixels are refilled like inconsistent ones,
    from the background side; without it they are kept."""
    disp = torch.tensor([[[[4.0, 6.0, 7.0, 5.0, 5.0]]]])
    induced = disp.clone()  # every pixel consistent
    also = torch.tensor([[[[False, False, True, False, False]]]])
    assert left_right_fill(disp, induced, 1.0, "left").equal(disp)
    assert left_right_fill(disp, induced, 1.0, "left", also=also).flatten().tolist() == [4.0, 6.0, 6.0, 5.0, 5.0]
    assert left_right_fill(disp, induced, 1.0, "right", also=also).flatten().tolist() == [4.0, 6.0, 5.0, 5.0, 5.0]
    induced[0, 0, 0, 4] = 9.0  # one inconsistent pixel besides the mask: both are refilled
    assert left_right_fill(disp, induced, 1.0, "left", also=also).flatten().tolist() == [4.0, 6.0, 6.0, 5.0, 5.0]


def test_attention_fill_and_error_refill_settings_are_checked():
    assert PostProcessConfig(attention_fill=0.5).attention_fill == 0.5
    assert PostProcessConfig(error_refill=0.4).error_refill == 0.4
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="attention_fill"):
            PostProcessConfig(attention_fill=bad)
        with pytest.raises(ValueError, match="error_refill"):
            PostProcessConfig(error_refill=bad)


def test_refill_replaces_exactly_the_flagged_pixels_from_the_background_side():
    disp = torch.tensor([[[[4.0, 6.0, 7.0, 9.0, 5.0]]]])
    flagged = torch.tensor([[[[False, False, True, True, False]]]])
    assert refill(disp, flagged, "left").flatten().tolist() == [4.0, 6.0, 6.0, 6.0, 5.0]
    assert refill(disp, flagged, "right").flatten().tolist() == [4.0, 6.0, 5.0, 5.0, 5.0]
    assert refill(disp, torch.zeros_like(flagged), "left") is disp  # nothing flagged: the input itself
    error_map = flagged.float() * 0.8  # error_refill: the pixels whose map exceeds the setting
    assert error_refill(disp, error_map, "left", None, PostProcessConfig(error_refill=0.5)).equal(
        refill(disp, flagged, "left"))
    assert error_refill(disp, error_map, "left", None, PostProcessConfig(error_refill=0.9)) is disp
    assert error_refill(disp, error_map, "left", None, PostProcessConfig()) is disp  # 0: off


def test_weighted_median_by_hand():
    # a 1x3 window around the middle pixel: values 1, 7, 3 with weights exp(-|dI|/0.5 - |d|/1)
    disp = np.array([[1.0, 7.0, 3.0]], np.float32)
    guide = np.array([[0.0, 0.0, 1.0]], np.float32)
    mask = np.array([[False, True, False]])
    w = {1.0: np.exp(-1.0), 7.0: 1.0, 3.0: np.exp(-2.0 - 1.0)}  # sorted: 1, 3, 7; half of the total weight
    assert w[1.0] + w[3.0] < sum(w.values()) / 2  # ... is only reached at 7
    out = weighted_median_fill(disp, mask, guide, radius=1, sigma_intensity=0.5, sigma_space=1.0)
    assert out.tolist() == [[1.0, 7.0, 3.0]]
    # a flat guide and a wide spatial sigma: nearly equal weights, the plain median 3
    flat = np.zeros((1, 3), np.float32)
    assert weighted_median_fill(disp, mask, flat, 1, 0.5, 100.0).tolist() == [[1.0, 3.0, 3.0]]
    assert weighted_median_fill(disp, np.zeros_like(mask), flat, 1, 0.5, 100.0).tolist() == disp.tolist()


def test_the_compiled_weighted_median_is_the_sorting_reference():
    """The weighted quickselect (lrcr_ros/model/weighted_median.py) gives exactly the torch reference's values,
    ties included; the reference hand-checked above runs both."""
    from lrcr_ros.model import weighted_median
    from lrcr_ros.model.postprocess import weighted_median_fill_torch

    if weighted_median._compiled is None:
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(4)
    disp = (rng.random((40, 60)) * 30).astype(np.float32)
    disp[:, 30:] = np.round(disp[:, 30:] / 4)  # many equal values
    guide = rng.random((40, 60)).astype(np.float32)
    mask = rng.random((40, 60)) < 0.3
    # sigma_intensity 0.0005: k (guide range) / 2 = 1000 would overflow the product form, so the weights take
    # the exponential directly
    for radius, s_int, s_space in ((1, 0.5, 1.0), (4, 0.05, 4.0), (13, 0.05, 13.0), (3, 0.0005, 3.0)):
        expected = weighted_median_fill_torch(disp, mask, guide, radius, s_int, s_space)
        np.testing.assert_array_equal(weighted_median_fill(disp, mask, guide, radius, s_int, s_space), expected)
    # windows of one value, and of two values (each bucket search ends at the range's ends)
    flat = np.full((20, 20), 5.0, np.float32)
    assert (weighted_median_fill(flat, mask[:20, :20], guide[:20, :20], 3, 0.05, 3.0) == 5.0).all()
    step = np.where(np.arange(20) < 10, 2.0, 9.0).astype(np.float32)[None].repeat(20, 0)
    for s_int in (0.05, 1.0):
        np.testing.assert_array_equal(weighted_median_fill(step, mask[:20, :20], guide[:20, :20], 3, s_int, 3.0),
                                      weighted_median_fill_torch(step, mask[:20, :20], guide[:20, :20], 3, s_int, 3.0))
    one = np.array([[1.0, 7.0, 3.0]], np.float32)
    assert weighted_median_fill_torch(one, np.array([[False, True, False]]), np.array([[0.0, 0.0, 1.0]], np.float32),
                                      1, 0.5, 1.0).tolist() == [[1.0, 7.0, 3.0]]


def test_weighted_median_fill_follows_the_image_edge():
    # an occluded band was refilled along the rows with the wrong value in its lower half; the guide says the
    # lower half belongs to the region below, so the weighted median takes that region's disparity there
    guide = np.zeros((12, 12), np.float32)
    guide[6:] = 1.0
    truth = np.where(guide > 0, 20.0, 5.0).astype(np.float32)
    disp = truth.copy()
    disp[6:, 4] = 5.0  # row-wise fill carried the upper region's value into the lower half
    mask = np.zeros((12, 12), bool)
    mask[:, 4] = True
    out = weighted_median_fill(disp, mask, guide, radius=3, sigma_intensity=0.05, sigma_space=3.0)
    np.testing.assert_array_equal(out, truth)
    # through the left-right check: the band at x = 4 fails; the row-wise background fill copies x = 3 (the
    # upper region's value) into the lower rows, where the guide joins x = 4 to the region on its right
    guide = np.zeros((12, 12), np.float32)
    guide[6:, 4:] = 1.0
    truth = np.where(guide > 0, 20.0, 5.0).astype(np.float32)
    t = torch.from_numpy(truth.copy())[None, None]
    t[..., 4] = 40.0  # a mismatch
    induced = t.clone()
    induced[..., 4] = -10.0
    background = left_right_fill(t, induced, 1.0, "left")[0, 0].numpy()
    assert (background[6:, 4] == 5.0).all()
    cfg = PostProcessConfig(lr_check=True, lr_fill="weighted_median", fill_radius=3, fill_sigma_intensity=0.05,
                            fill_sigma_space=3.0)
    got = left_right_fill(t, induced, 1.0, "left", guide, cfg)[0, 0].numpy()
    np.testing.assert_array_equal(got, truth)
    with pytest.raises(ValueError, match="lr_fill must be one of"):
        PostProcessConfig(lr_fill="nearest")


def test_weighted_median_filter_moves_a_disparity_edge_onto_the_image_edge():
    # foreground fattening: the disparity step sits one pixel right of the image edge
    guide = np.zeros((10, 16), np.float32)
    guide[:, 8:] = 1.0
    truth = np.where(guide > 0, 30.0, 10.0).astype(np.float32)
    fat = truth.copy()
    fat[:, 8] = 10.0
    cfg = PostProcessConfig(median=False, bilateral=False, weighted_median=True, weighted_median_radius=3,
                            weighted_median_sigma_intensity=0.1, weighted_median_sigma_space=3.0)
    out = filter_disparity(fat, guide, cfg)
    np.testing.assert_array_equal(out, truth)
    assert set(np.unique(out)) <= set(np.unique(fat))  # a median: no value that was not there
    with pytest.raises(ValueError, match="weighted_median_radius"):
        PostProcessConfig(weighted_median_radius=0)


def test_joint_bilateral_keeps_an_image_aligned_step_sharp():
    guide = np.zeros((8, 12), np.float32)
    guide[:, 6:] = 1.0
    disp = np.where(guide > 0, 10.0, 2.0).astype(np.float32)
    noisy = disp + np.random.default_rng(0).normal(0, 0.3, disp.shape).astype(np.float32)
    out = joint_bilateral_filter(noisy, guide, radius=2, sigma_space=2.0, sigma_intensity=0.1)
    assert np.abs(out - disp).max() < 0.6  # no blending across the edge
    assert np.abs(out - disp).mean() < np.abs(noisy - disp).mean()


def test_border_padding_changes_only_the_border_columns():
    base = {"name": "p", "cost_network": {"kind": "mccnn_fast", "weights": "pretrained"}, "cost_head": "fast",
            "max_disparity": 8, "scale": 1.0, "method": "wta"}
    plain = StereoModel(Preset.from_dict(base))
    padded = StereoModel(Preset.from_dict({**base, "pad_borders": True}))
    rng = torch.Generator().manual_seed(0)
    img = torch.randn(1, 1, 24, 48, generator=rng)
    right = torch.roll(img, -3, dims=-1)
    with torch.no_grad():
        vl0, vr0 = plain.volumes(img, right)
        vl1, vr1 = padded.volumes(img, right)
    assert vl1.shape == vl0.shape == (1, 8, 24, 48)
    # away from both borders (disparity range + the 5 px receptive field), the volumes are identical
    inner = slice(8 + 5, 48 - 8 - 5)
    assert torch.allclose(vl0[..., inner], vl1[..., inner], atol=1e-5)
    assert torch.allclose(vr0[..., inner], vr1[..., inner], atol=1e-5)
    # at the left border the padded volume has ordinary costs where the plain one forbids the disparity
    assert (vl0[0, 7, :, :7] == 1.0).all() and (vl1[0, 7, :, :7] < 1.0).any()


def test_disparity_edges_are_both_sides_of_a_step_larger_than_the_threshold():
    disp = np.zeros((5, 8), np.float32)
    disp[:, 4:] = 3.0  # a 3 px step between columns 3 and 4
    disp[0, 0] = 0.5  # a 0.5 px bump
    edges = disparity_edges(disp, 1.0)
    expected = np.zeros((5, 8), bool)
    expected[:, 3:5] = True
    np.testing.assert_array_equal(edges, expected)
    assert not disparity_edges(disp, 3.0).any()  # a spread must exceed the threshold
    assert disparity_edges(disp, 0.25)[:2, :2].all()  # the bump's neighbourhood, at a finer threshold


def test_the_weighted_median_at_depth_edges_moves_a_disparity_edge_onto_the_image_edge_and_nothing_else():
    """A disparity step one column left of the image's edge (a working-resolution edge upsampled): the edge-only
    weighted median puts it on the image edge; pixels away from the step keep their values."""
    h, w = 12, 16
    guide = np.zeros((h, w), np.float32)
    guide[:, 8:] = 1.0  # the image edge: between columns 7 and 8
    disp = np.full((h, w), 2.0, np.float32)
    disp[:, 7:] = 6.0  # the disparity edge, one column early
    disp[3, 12] = 9.0  # an outlier away from the step
    cfg = PostProcessConfig(median=False, bilateral=False, weighted_median=True, weighted_median_edge=1.0,
                            weighted_median_radius=3, weighted_median_sigma_intensity=0.05,
                            weighted_median_sigma_space=3.0)
    out = filter_disparity(disp, guide, cfg)
    np.testing.assert_array_equal(out[:, 5:8], 2.0)  # column 7 took the value of its side of the image edge
    np.testing.assert_array_equal(out[:, 8:11], 6.0)
    edges = disparity_edges(disp, 1.0)
    np.testing.assert_array_equal(out[~edges], disp[~edges])
    assert out[3, 12] == 6.0  # the outlier's neighbourhood spans 3 px: it is an "edge" and is filtered too
    assert edges.sum() == 2 * h + 9  # columns 6 and 7, and the outlier's 3x3 neighbourhood
    with pytest.raises(ValueError, match="weighted_median_edge must be >= 0"):
        PostProcessConfig(weighted_median_edge=-1.0)
