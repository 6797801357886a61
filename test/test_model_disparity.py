"""Disparity read-outs: soft-argmin (equation (2)), WTA, local soft-argmin and parabola sub-pixel on known costs."""
from __future__ import annotations

import math

import pytest
import torch

from lrcr_ros.model.disparity import (
    disparity_values, local_soft_argmin, parabola_subpixel, soft_argmin, winner_takes_all,
)

torch.set_num_threads(1)
D = 16


def _column(costs: list[float] | torch.Tensor) -> torch.Tensor:
    """A (1, D, 1, 1) cost tensor from a list of per-disparity costs."""
    return torch.as_tensor(costs, dtype=torch.float64).view(1, -1, 1, 1)


def _parabola(d0: float, a: float = 1.0, offset: float = 3.0, n: int = D) -> torch.Tensor:
    return a * (disparity_values(n, torch.zeros(1, dtype=torch.float64)) - d0) ** 2 + offset


def test_soft_argmin_of_one_hot_is_its_index() -> None:
    for k in (0, 5, D - 1):
        cost = torch.zeros(D, dtype=torch.float64)
        cost[k] = -60.0  # softmax(-c) is one-hot up to e^-60
        assert soft_argmin(_column(cost)).item() == pytest.approx(k, abs=1e-9)


def test_soft_argmin_of_two_level_mix_is_the_weighted_mean() -> None:
    """softmax(-c) = p at d=a, 1-p at d=b, 0 elsewhere -> p a + (1 - p) b."""
    p, a, b = 0.3, 2, 11
    cost = torch.full((D,), 1e4, dtype=torch.float64)
    cost[a], cost[b] = -math.log(p), -math.log(1 - p)
    assert soft_argmin(_column(cost)).item() == pytest.approx(p * a + (1 - p) * b, abs=1e-9)


def test_soft_argmin_of_uniform_is_mean_of_range_and_shift_invariant() -> None:
    assert soft_argmin(_column([2.5] * D)).item() == pytest.approx((D - 1) / 2, abs=1e-9)
    torch.manual_seed(0)
    cost = torch.randn(2, D, 3, 4, dtype=torch.float64)
    torch.testing.assert_close(soft_argmin(cost), soft_argmin(cost + 7.0))
    # equation (2) written out
    prob = torch.exp(-cost) / torch.exp(-cost).sum(1, keepdim=True)
    ref = (prob * torch.arange(D, dtype=torch.float64).view(1, -1, 1, 1)).sum(1, keepdim=True)
    torch.testing.assert_close(soft_argmin(cost), ref)
    assert soft_argmin(cost).shape == (2, 1, 3, 4)


def test_soft_argmin_of_a_parabola_recovers_its_subpixel_minimum() -> None:
    """softmax(-a (d - d0)^2) is a sampled Gaussian centred on d0; its mean is d0 far from the range ends."""
    for d0 in (6.3, 7.5, 9.8):
        assert soft_argmin(_parabola(d0, a=0.5)).item() == pytest.approx(d0, abs=1e-3)


def test_winner_takes_all_picks_lowest_cost() -> None:
    cost = torch.tensor([[3.0, 1.0, 2.0, 0.5, 4.0], [0.0, 1.0, 2.0, 3.0, 4.0]]).T.reshape(1, 5, 1, 2)
    assert winner_takes_all(cost).flatten().tolist() == [3.0, 0.0]


def test_local_soft_argmin_recovers_a_parabola_minimum() -> None:
    for d0 in (7.3, 7.5, 7.8, 3.2):
        assert local_soft_argmin(_parabola(d0, a=1.0), radius=2).item() == pytest.approx(d0, abs=0.01)


def test_local_soft_argmin_ignores_a_distant_second_mode() -> None:
    """Two modes at 3 and 12: the global soft-argmin lands in between, the local one stays on the stronger."""
    cost = torch.full((D,), 20.0, dtype=torch.float64)
    cost[2], cost[3], cost[4] = 2.0, 0.0, 2.0
    cost[11], cost[12], cost[13] = 2.5, 0.5, 2.5
    local = local_soft_argmin(_column(cost), radius=2).item()
    assert local == pytest.approx(3.0, abs=1e-6)  # symmetric window around the winner
    assert soft_argmin(_column(cost)).item() > 5.0  # blended by the second mode


def test_local_soft_argmin_radius_zero_is_wta_and_range_ends_are_masked() -> None:
    torch.manual_seed(3)
    cost = torch.randn(1, D, 5, 6)
    torch.testing.assert_close(local_soft_argmin(cost, radius=0), winner_takes_all(cost))
    # winner at d=0: the window's d=-1, -2 entries must not count (they would pull the estimate below 0)
    edge = _parabola(0.0, a=1.0)
    est = local_soft_argmin(edge, radius=2).item()
    ref = sum(d * math.exp(-(d ** 2)) for d in range(3)) / sum(math.exp(-(d ** 2)) for d in range(3))
    assert est == pytest.approx(ref, abs=1e-9)


def test_parabola_subpixel_recovers_known_minimum_exactly() -> None:
    for d0 in (7.3, 7.45, 7.8, 1.45, 13.6):
        cost = _parabola(d0, a=0.7)
        wta = winner_takes_all(cost)
        assert wta.item() == round(d0)
        assert parabola_subpixel(cost, wta).item() == pytest.approx(d0, abs=1e-9)
    # the rounding of a sub-pixel input disparity selects the same centre
    cost = _parabola(7.3)
    assert parabola_subpixel(cost, torch.full((1, 1, 1, 1), 6.8, dtype=torch.float64)).item() == \
        pytest.approx(7.3, abs=1e-9)


def test_parabola_subpixel_leaves_range_ends_and_non_minima_unchanged() -> None:
    for d0 in (0.0, D - 1.0):  # winner at the ends: no neighbour on one side
        cost = _parabola(d0)
        wta = winner_takes_all(cost)
        assert parabola_subpixel(cost, wta).item() == d0
    flat = _column([1.0] * D)  # zero curvature
    d = torch.full((1, 1, 1, 1), 5.0, dtype=torch.float64)
    assert parabola_subpixel(flat, d).item() == 5.0
    peak = -_parabola(6.0)  # a maximum, not a minimum
    assert parabola_subpixel(peak, d.fill_(6.0)).item() == 6.0


def test_parabola_subpixel_offset_is_clamped_to_half_a_pixel() -> None:
    """Centre 5 given, costs -1 at 4, 0 at 5, 10 at 6: the vertex is 0.61 px left of 5 -> clamped to 4.5."""
    cost = torch.full((D,), 10.0, dtype=torch.float64)
    cost[4], cost[5], cost[6] = -1.0, 0.0, 10.0
    out = parabola_subpixel(_column(cost), torch.full((1, 1, 1, 1), 5.0, dtype=torch.float64)).item()
    assert out == pytest.approx(4.5, abs=1e-12)
