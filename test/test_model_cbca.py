"""Values of cross-based cost aggregation: arms by hand, a naive per-pixel reference, and its place in the model."""
from __future__ import annotations

import weakref

import numpy as np
import pytest
import torch

from lrcr_ros.model import stereo_model
from lrcr_ros.model.cbca import CBCAConfig, arm_lengths, cross_aggregate, cross_aggregate_pair, segment_sum
from lrcr_ros.model.sgm import sgm_aggregate
from lrcr_ros.model.stereo_model import StereoModel
from lrcr_ros.presets import Preset


def test_arms_by_hand():
    img = torch.tensor([[0.0, 0.0, 0.0, 1.0, 1.0]])
    arms = arm_lengths(img, intensity=0.5, distance=3)  # arms shorter than 3 pixels: at most 2
    assert arms["left"].tolist() == [[0, 1, 2, 0, 1]]
    assert arms["right"].tolist() == [[2, 1, 0, 1, 0]]
    assert arms["up"].tolist() == [[0, 0, 0, 0, 0]] and arms["down"].tolist() == [[0, 0, 0, 0, 0]]


def test_arms_stop_at_the_first_failing_pixel():
    # the pixel two to the right is similar again, but the arm stopped at the dissimilar one in between
    img = torch.tensor([[0.0], [1.0], [0.0], [0.0]])
    arms = arm_lengths(img, intensity=0.5, distance=4)
    assert arms["down"][:, 0].tolist() == [0, 0, 1, 0]
    assert arms["up"][:, 0].tolist() == [0, 0, 0, 1]


def test_segment_sum():
    v = torch.arange(1.0, 6.0)[None]  # 1..5
    before = torch.tensor([[0, 1, 5, 0, 2]])
    after = torch.tensor([[1, 0, 1, 9, 0]])
    assert segment_sum(v, before, after).tolist() == [[1 + 2, 1 + 2, 1 + 2 + 3 + 4, 4 + 5, 3 + 4 + 5]]


def _naive(cost: np.ndarray, own: np.ndarray, other: np.ndarray, view: str, tau: float, dist: int,
           iterations: int) -> np.ndarray:
    """Per pixel and disparity: the union over the vertical arm of p of the horizontal arms of each q on it,
    every arm the intersection of this view's and the partner's (partner outside: own arm only)."""
    dnum, h, w = cost.shape

    def arm(img, y, x, dy, dx):
        n = 0
        for k in range(1, dist):
            yy, xx = y + k * dy, x + k * dx
            if not (0 <= yy < h and 0 <= xx < w) or abs(img[yy, xx] - img[y, x]) >= tau:
                break
            n += 1
        return n

    def arms(y, x, d):
        px = x - d if view == "left" else x + d
        out = []
        for dy, dx in ((0, -1), (0, 1), (-1, 0), (1, 0)):
            a = arm(own, y, x, dy, dx)
            if 0 <= px < w:
                a = min(a, arm(other, y, px, dy, dx))
            out.append(a)
        return out

    table = {(d, y, x): arms(y, x, d) for d in range(dnum) for y in range(h) for x in range(w)}
    out = cost.copy()
    for _ in range(iterations):
        prev = out.copy()
        for (d, y, x), (_, _, up, down) in table.items():
            total, count = 0.0, 0
            for yy in range(y - up, y + down + 1):
                lq, rq, _, _ = table[(d, yy, x)]
                total += prev[d, yy, x - lq: x + rq + 1].sum()
                count += lq + rq + 1
            out[d, y, x] = total / count
    return out


@pytest.mark.parametrize("view", ["left", "right"])
def test_matches_the_naive_reference(view):
    g = torch.Generator().manual_seed(3)
    own = (torch.rand(7, 9, generator=g) > 0.5).float() + 0.1 * torch.rand(7, 9, generator=g)
    other = (torch.rand(7, 9, generator=g) > 0.5).float()
    cost = torch.rand(1, 4, 7, 9, generator=g)
    cfg = CBCAConfig(enabled=True, intensity=0.5, distance=4, iterations=2, chunk=3)
    got = cross_aggregate(cost, own, other, view, cfg)[0].numpy()
    want = _naive(cost[0].numpy(), own.numpy(), other.numpy(), view, 0.5, 4, 2)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_flat_images_give_a_box_mean_and_constant_costs_stay_constant():
    cost = torch.rand(1, 2, 9, 9)
    flat = torch.zeros(9, 9)
    cfg = CBCAConfig(enabled=True, intensity=0.1, distance=2, iterations=1)  # arms of one pixel: 3x3 boxes
    got = cross_aggregate(cost, flat, flat, "left", cfg)
    assert torch.allclose(got[0, :, 4, 4], cost[0, :, 3:6, 3:6].mean(dim=(1, 2)), atol=1e-6)
    assert torch.allclose(got[0, :, 0, 0], cost[0, :, 0:2, 0:2].mean(dim=(1, 2)), atol=1e-6)  # clipped corner
    const = torch.full((1, 3, 6, 8), 0.25)
    noisy = torch.rand(6, 8)
    assert torch.allclose(cross_aggregate(const, noisy, noisy.flip(-1), "right", cfg), const, atol=1e-6)


def test_off_leaves_volumes_untouched_and_bad_settings_are_refused():
    vol = torch.rand(2, 3, 4, 5)
    img = torch.rand(2, 1, 4, 5)
    assert cross_aggregate_pair(vol, vol, img, img, CBCAConfig())[0] is vol
    with pytest.raises(ValueError, match="unknown cross aggregation settings: radius"):
        CBCAConfig.from_dict({"radius": 3})
    with pytest.raises(ValueError, match="distance >= 1"):
        CBCAConfig(enabled=True, distance=0)


def test_model_aggregates_cross_then_semi_global():
    preset = Preset(name="t", cost_network={"kind": "mccnn_fast", "channels": 8}, method="wta",
                    max_disparity=6, cross_aggregation={"enabled": True, "intensity": 0.3, "distance": 3},
                    aggregation={"enabled": False})
    model = StereoModel(preset)
    assert model.aggregates
    left, right = torch.rand(1, 1, 8, 12), torch.rand(1, 1, 8, 12)
    vol_l, vol_r = model.volumes_from_features(model.features(left, right))
    agg_l, agg_r = model.aggregate(vol_l, vol_r, left, right)
    want = cross_aggregate(vol_l, left[0, 0], right[0, 0], "left", model.cross_aggregation)
    assert torch.allclose(agg_l, want)
    assert not torch.allclose(agg_l, vol_l)


def test_each_raw_volume_is_freed_once_its_aggregate_exists(monkeypatch):
    """aggregate_in_place holds three volumes at its peak, not four: the left raw volume is gone before the
    right view is aggregated (the list held the only reference), and the aggregates are sgm_aggregate's."""
    preset = Preset(name="t", cost_network={"kind": "mccnn_fast", "channels": 8}, method="wta",
                    max_disparity=6, aggregation={"enabled": True, "p1": 0.4, "p2": 4.0, "gradient_scale": 0.5})
    model = StereoModel(preset)
    left, right = torch.rand(1, 1, 8, 12), torch.rand(1, 1, 8, 12)
    volumes = list(model.volumes_from_features(model.features(left, right)))
    want = [sgm_aggregate(v, model.aggregation, g) for v, g in zip(volumes, (left, right))]
    raw = [weakref.ref(v) for v in volumes]
    left_raw_alive = []

    def spy(cost, cfg, guide=None):
        left_raw_alive.append(raw[0]() is not None)
        return sgm_aggregate(cost, cfg, guide)

    monkeypatch.setattr(stereo_model, "sgm_aggregate", spy)
    model.aggregate_in_place(volumes, left, right)
    assert left_raw_alive == [True, False]
    assert raw[1]() is None
    assert torch.equal(volumes[0], want[0]) and torch.equal(volumes[1], want[1])
    assert not torch.allclose(volumes[0], model.volumes_from_features(model.features(left, right))[0])
