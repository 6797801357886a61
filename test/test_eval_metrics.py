"""Metric values on hand-made examples (docs/interfaces.md, "Metrics"), and the StereoSGBM reference."""
from __future__ import annotations

import numpy as np
import pytest

from lrcr_ros.eval.metrics import (bad_pixel_rate, consistency_split, d1_outliers, disparity_metrics, epe,
                                   left_right_consistent, pooled_metrics)
from lrcr_ros.eval.sgbm import sgbm_disparity

PRED = np.array([[1.0, 2.0, np.nan, 10.0, 7.0]])
GT = np.array([[1.0, 4.5, 3.0, 20.0, 0.0]])
VALID = np.array([[True, True, True, True, False]])


def test_values_by_hand():
    m = disparity_metrics(PRED, GT, VALID, d1=True)
    # errors over the 4 valid pixels: 0, 2.5, hole (inf), 10
    assert m["epe"] == pytest.approx((0 + 2.5 + 10) / 3)  # holes are left out of the mean ...
    assert m["holes"] == pytest.approx(25.0)
    assert m["bad1"] == pytest.approx(75.0) and m["bad2"] == pytest.approx(75.0)  # ... but are bad everywhere
    assert m["bad3"] == pytest.approx(50.0) and m["bad5"] == pytest.approx(50.0)
    assert m["d1"] == pytest.approx(50.0)  # 2.5 px is no D1 outlier; inf and 10 px (> 5 % of 20) are
    assert m["pixels"] == 4
    assert epe(PRED, GT, VALID) == pytest.approx(m["epe"])
    assert bad_pixel_rate(PRED, GT, VALID, 2) == pytest.approx(75.0)


def test_d1_needs_both_the_absolute_and_the_relative_threshold():
    gt = np.array([[100.0, 100.0, 10.0]])
    pred = np.array([[104.0, 106.0, 13.5]])  # 4 px < 5 % of 100; 6 px > 5 %; 3.5 px > 3 and > 0.5
    assert d1_outliers(pred, gt, np.ones_like(gt, bool)) == (2, 3)


def test_pooled_metrics_weight_by_pixels():
    a = (np.zeros((1, 1)), np.full((1, 1), 3.0), np.ones((1, 1), bool))  # one pixel, 3 px off
    b = (np.zeros((1, 3)), np.zeros((1, 3)), np.ones((1, 3), bool))  # three exact pixels
    assert pooled_metrics([a, b])["epe"] == pytest.approx(0.75)
    assert pooled_metrics([a, b])["bad2"] == pytest.approx(25.0)


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="shapes differ"):
        disparity_metrics(np.zeros((2, 2)), np.zeros((2, 3)), np.ones((2, 3), bool))


def test_sgbm_recovers_a_known_shift_without_holes():
    rng = np.random.default_rng(0)
    tex = (rng.random((60, 120)) * 255).astype(np.uint8)
    left = np.repeat(np.kron(tex, np.ones((1, 1), np.uint8))[:, :, None], 3, 2)
    right = np.roll(left, -6, axis=1)  # right(x) = left(x + 6): disparity 6 everywhere
    disp = sgbm_disparity(left, right, 16)
    assert np.isfinite(disp).all()
    inner = disp[5:-5, 20:-10]
    assert np.median(np.abs(inner - 6.0)) < 0.25


def test_left_right_consistency_by_hand():
    # a fronto-parallel plane at disparity 2 seen by both views, except one wrong left pixel
    d_r = np.full((1, 8), 2.0)
    d_l = np.full((1, 8), 2.0)
    d_l[0, 5] = 4.5  # D_R(5 - 4.5) = 2.0: off by 2.5 px
    cons = left_right_consistent(d_l, d_r, threshold=1.0)
    assert cons.tolist() == [[True] * 5 + [False] + [True] * 2]
    # fractional disparities sample the right view linearly: D_R(3 - 1.5) = (0 + 2) / 2 = 1, within 1 px of 1.5
    d_r2 = np.array([[0.0, 0.0, 2.0, 2.0, 2.0, 2.0]])
    d_l2 = np.array([[0.0, 0.0, 0.0, 1.5, 2.0, 2.0]])
    assert left_right_consistent(d_l2, d_r2, threshold=1.0)[0].tolist() == [True, True, False, True, True, True]
    assert not left_right_consistent(d_l2, d_r2, threshold=0.4)[0, 3]
    with pytest.raises(ValueError, match="differ in shape"):
        left_right_consistent(d_l, d_r[:, :4])


def test_consistency_split_adds_up_to_bad2_and_pools_by_pixels():
    d_r = np.full((1, 8), 2.0)
    d_l = np.full((1, 8), 2.0)
    d_l[0, 5] = 4.5   # inconsistent and wrong (gt 2)
    d_l[0, 1] = 2.5   # consistent and right
    gt = np.full((1, 8), 2.0)
    gt[0, 7] = 6.0    # consistent but wrong by 4
    valid = np.ones((1, 8), bool)
    valid[0, 0] = False
    split = consistency_split([(d_l, d_r, gt, valid)])
    assert split["inconsistent"] == pytest.approx(100 / 7)
    assert split["bad_inconsistent"] == pytest.approx(100 / 7)
    assert split["bad_consistent"] == pytest.approx(100 / 7)
    bad2 = pooled_metrics([(d_l, gt, valid)])["bad2"]
    assert split["bad_inconsistent"] + split["bad_consistent"] == pytest.approx(bad2)
    # a second, error-free frame of 8 valid pixels counts in the pixel-weighted shares
    both = consistency_split([(d_l, d_r, gt, valid), (d_r, d_r, np.full((1, 8), 2.0), np.ones((1, 8), bool))])
    assert both["bad_consistent"] == pytest.approx(100 / 15)
    # holes (NaN predictions) are inconsistent and bad
    holes = consistency_split([(np.full((1, 4), np.nan), np.full((1, 4), 1.0), np.ones((1, 4)), np.ones((1, 4), bool))])
    assert holes == {"inconsistent": 100.0, "bad_inconsistent": 100.0, "bad_consistent": 0.0}
