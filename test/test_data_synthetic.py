"""Synthetic stereo generator: exact ground truth (warp reconstruction, left-right consistency), determinism,
disparity range and flat distribution, photometric differences, moving sequences."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from lrcr_ros.data.sample import StereoSample
from lrcr_ros.data.synthetic import SyntheticConfig, SyntheticStereo, generate_pair, generate_sequence
from lrcr_ros.data.textures import PHOTO_NAMES, load_photo
from lrcr_ros.errors import InputError
from lrcr_ros.model.warp import warp_image_right_to_left

torch.set_num_threads(1)

SMALL = dict(height=96, width=128, max_disparity=32)
MODES = ("shapes", "photo_regions")


def interp_rows(values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Sample (H, W) ``values`` at columns ``x`` (H, W), linear along the row, clamped at the borders."""
    w = values.shape[1]
    x = np.clip(x, 0, w - 1)
    x0 = np.floor(x).astype(np.intp)
    x1 = np.minimum(x0 + 1, w - 1)
    f = x - x0
    return np.take_along_axis(values, x0, 1) * (1 - f) + np.take_along_axis(values, x1, 1) * f


def reconstruction_error(sample: StereoSample, disparity: np.ndarray) -> float:
    """Mean abs error (grey levels) over NOC pixels of the left image rebuilt from the right one by warping."""
    to_t = lambda a: torch.from_numpy(np.ascontiguousarray(a, np.float32))  # noqa: E731
    right = to_t(sample.right).permute(2, 0, 1)[None]
    warped = warp_image_right_to_left(right, to_t(disparity)[None, None])[0].permute(1, 2, 0).numpy()
    return float(np.abs(warped - sample.left.astype(np.float32))[sample.valid_noc].mean())


@pytest.mark.parametrize("mode", MODES)
def test_warping_right_with_left_truth_rebuilds_left(mode):
    cfg = SyntheticConfig(mode=mode, photometric=False, height=120, width=160, max_disparity=40)
    errors, shifted = [], []
    for seed in range(6):
        s = generate_pair(seed, cfg)
        assert s.valid_noc.mean() > 0.4
        errors.append(reconstruction_error(s, s.disparity))
        shifted.append(reconstruction_error(s, s.disparity + 1.5))  # a wrong disparity must do clearly worse
    print(f"{mode}: reconstruction MAE {np.mean(errors):.2f} grey levels, with +1.5 px error {np.mean(shifted):.2f}")
    # what is left is linear interpolation done twice (texture -> right view, right view -> warped left)
    assert np.mean(errors) < {"shapes": 2.5, "photo_regions": 3.5}[mode]
    assert np.mean(errors) < 0.5 * np.mean(shifted)


@pytest.mark.parametrize("mode", MODES)
def test_left_and_right_disparities_are_consistent(mode):
    cfg = SyntheticConfig(mode=mode, **SMALL)
    xs = np.arange(cfg.width, dtype=np.float32)[None, :]
    for seed in range(3):
        s = generate_pair(seed, cfg)
        seen = interp_rows(s.disparity_right, xs - s.disparity)
        np.testing.assert_allclose(seen[s.valid_noc], s.disparity[s.valid_noc], atol=2e-4)
        back = interp_rows(s.disparity, xs + s.disparity_right)
        np.testing.assert_allclose(back[s.valid_noc_right], s.disparity_right[s.valid_noc_right], atol=2e-4)
        # occluded left pixels (their match lies inside the right image) are hidden by a NEARER surface there
        pos = xs - s.disparity
        inside = (pos >= 0) & (pos <= cfg.width - 1)
        occluded = inside & ~s.valid_noc
        assert occluded.any()
        x0 = np.clip(np.floor(pos), 0, cfg.width - 1).astype(np.intp)
        x1 = np.clip(x0 + 1, 0, cfg.width - 1)
        d0 = np.take_along_axis(s.disparity_right, x0, 1)[occluded]
        d1 = np.take_along_axis(s.disparity_right, x1, 1)[occluded]
        d = s.disparity[occluded]
        nearer = np.maximum(d0, d1) > d + 1e-3
        # or the pixel is on its surface's edge: one neighbour is the same plane (up to 1 px of slant), the
        # other a farther surface, so interpolating between them would not give this surface
        on_edge = np.minimum(np.abs(d0 - d), np.abs(d1 - d)) < cfg.max_slope + 1e-3
        # (the rare rest: slivers under a pixel wide that one view's sampling grid misses)
        assert np.mean(nearer | on_edge) > 0.99
        assert np.mean(nearer) > 0.75
        # and pixels whose match falls off the right image are never NOC
        assert not s.valid_noc[pos < 0].any()


@pytest.mark.parametrize("mode", MODES)
def test_ground_truth_is_complete_and_in_range(mode):
    cfg = SyntheticConfig(mode=mode, height=80, width=112, min_disparity=5, max_disparity=40)
    for seed in range(4):
        s = generate_pair(seed, cfg)
        assert s.left.shape == s.right.shape == (80, 112, 3) and s.left.dtype == np.uint8
        for d, valid in ((s.disparity, s.valid), (s.disparity_right, s.valid_right)):
            assert d.shape == (80, 112) and d.dtype == np.float32
            assert valid.all()
            assert d.min() >= 5 - 1e-3 and d.max() <= 39 + 1e-3
        assert s.valid_noc.dtype == bool and s.valid_noc.any() and not s.valid_noc.all()
        assert s.max_disparity == 40
        assert set(s.calibration) == {"fx", "cx", "cy", "baseline"}
    # slanted planes: disparity varies inside surfaces, not only between them
    s = generate_pair(0, dataclasses.replace(cfg, slant_probability=1.0))
    assert len(np.unique(np.round(s.disparity, 3))) > 200


@pytest.mark.parametrize("mode", (*MODES, "mixed"))
def test_same_seed_same_pair_and_other_seed_other_pair(mode):
    cfg = SyntheticConfig(mode=mode, **SMALL)
    a, b, c = generate_pair(7, cfg), generate_pair(7, cfg), generate_pair(8, cfg)
    for field in ("left", "right", "disparity", "disparity_right", "valid_noc"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.left, c.left)
    assert not np.array_equal(a.disparity, c.disparity)


def test_mixed_mode_makes_both_kinds():
    cfg = SyntheticConfig(mode="mixed", **SMALL)
    names = {generate_pair(seed, cfg).name.split("_")[1] for seed in range(12)}
    assert names == {"shapes", "photo"}


@pytest.mark.parametrize("mode", MODES)
def test_disparity_histogram_is_roughly_flat(mode):
    cfg = SyntheticConfig(mode=mode, height=64, width=96, max_disparity=32)
    values = np.concatenate([generate_pair(seed, cfg).disparity.ravel() for seed in range(150)])
    hist = np.histogram(values, bins=8, range=(0, 31))[0].astype(np.float64)
    ratio = hist / hist.mean()
    print(f"{mode}: disparity histogram / mean over 8 bins: {np.round(ratio, 2)}")
    assert ratio.min() > 0.5 and ratio.max() < 1.6


def test_photometric_differences_change_images_not_geometry():
    base = SyntheticConfig(mode="shapes", **SMALL)
    clean = generate_pair(3, dataclasses.replace(base, photometric=False))
    noisy = generate_pair(3, base)
    np.testing.assert_array_equal(clean.disparity, noisy.disparity)
    np.testing.assert_array_equal(clean.valid_noc, noisy.valid_noc)
    assert np.abs(noisy.right.astype(int) - clean.right).mean() > 1.0
    # the two views get different cameras: the NOC reconstruction error grows beyond the clean one
    assert reconstruction_error(noisy, noisy.disparity) > reconstruction_error(clean, clean.disparity) + 1.0


def test_sequence_moves_smoothly_and_is_reproducible():
    cfg = SyntheticConfig(**SMALL)
    frames = generate_sequence(11, 6, cfg)
    again = generate_sequence(11, 6, cfg)
    assert len(frames) == 6 and all(isinstance(f, StereoSample) for f in frames)
    np.testing.assert_array_equal(frames[5].left, again[5].left)
    np.testing.assert_array_equal(frames[5].disparity, again[5].disparity)
    steps = [np.abs(frames[t + 1].disparity - frames[t].disparity).mean() for t in range(5)]
    jump = np.abs(frames[0].disparity - generate_pair(99, cfg).disparity).mean()
    assert all(0 < step < 0.25 * jump for step in steps), (steps, jump)
    xs = np.arange(cfg.width, dtype=np.float32)[None, :]
    last = frames[-1]
    np.testing.assert_allclose(interp_rows(last.disparity_right, xs - last.disparity)[last.valid_noc],
                               last.disparity[last.valid_noc], atol=2e-4)


def test_dataset_items_are_stable_and_distinct():
    ds = SyntheticStereo(SyntheticConfig(**SMALL), n=4, seed=5)
    assert len(ds) == 4
    np.testing.assert_array_equal(ds[1].left, ds[1].left)
    np.testing.assert_array_equal(ds[-1].left, ds[3].left)
    assert not np.array_equal(ds[0].left, ds[1].left)
    assert not np.array_equal(SyntheticStereo(SyntheticConfig(**SMALL), n=4, seed=6)[0].left, ds[0].left)
    with pytest.raises(IndexError):
        ds[4]


def test_bad_settings_are_input_errors():
    with pytest.raises(InputError, match="mode"):
        generate_pair(0, SyntheticConfig(mode="cubes"))
    with pytest.raises(InputError, match="min_disparity"):
        SyntheticConfig(min_disparity=64, max_disparity=64).validate()
    with pytest.raises(InputError, match="unknown synthetic setting"):
        SyntheticConfig.from_dict({"heigth": 10})
    cfg = SyntheticConfig.from_dict({"height": 50, "object_radius": [0.1, 0.2], "photometric_ranges": {"gain": 0.1}})
    assert cfg.object_radius == (0.1, 0.2) and cfg.photometric_ranges.gain == 0.1


def test_evaluation_pair_is_never_a_texture():
    assert "stereo_motorcycle" not in PHOTO_NAMES
    with pytest.raises(ValueError, match="evaluation"):
        load_photo("stereo_motorcycle")


def test_preview_montage_tiles_the_views():
    from lrcr_ros.data.preview import montage

    s = generate_pair(1, SyntheticConfig(**SMALL))
    image = montage([s, s], full=True)
    assert image.shape == (2 * 96 + 4, 5 * 128, 3)
    np.testing.assert_array_equal(image[30:96, :128], s.left[30:])  # below the tile's label
    np.testing.assert_array_equal(image[30:96, 128:256], s.right[30:])
    np.testing.assert_array_equal(image[96:100], 255)  # the gap between rows
