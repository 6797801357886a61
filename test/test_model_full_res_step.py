"""The full-resolution sub-pixel step (lrcr_ros/model/full_res_step.py): recovered shifts, kept pixels, both
views, the compiled selection against its plain-Python source, and its place in the pipeline."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from lrcr_ros.model import full_res_step
from lrcr_ros.model.full_res_step import full_res_subpixel, sample_along_rows, select_offsets, zncc_costs
from lrcr_ros.model.postprocess import PostProcessConfig


def textured(h: int = 64, w: int = 160, seed: int = 0) -> np.ndarray:
    """Smooth random texture in [0, 1] (blurred noise: bilinear sampling of it is close to exact)."""
    noise = np.random.default_rng(seed).random((h, w)).astype(np.float32)
    img = cv2.GaussianBlur(noise, (0, 0), 1.5)
    return (img - img.min()) / (img.max() - img.min())


def shifted_pair(true_d: float, h: int = 64, w: int = 160) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) with left(x) = right(x - true_d): the right image is the left one moved by true_d."""
    left = textured(h, w)
    right = sample_along_rows(left, np.full((h, w), true_d, np.float32))
    return left, right


def interior(a: np.ndarray, margin: int = 24) -> np.ndarray:
    return a[8:-8, margin:-8]


def test_zncc_cost_is_lowest_at_the_true_disparity() -> None:
    left, right = shifted_pair(7.0)
    offsets = np.arange(-3, 4, dtype=np.float32)
    costs = zncc_costs(left, right, np.full(left.shape, 5.0, np.float32), offsets, window=3)
    assert costs.shape == (7,) + left.shape
    assert np.all(interior(costs.argmin(axis=0)) == 5)  # 5 + offsets[5] = 7
    assert np.allclose(interior(costs[5]), 0.0, atol=1e-3)  # a perfect match: ZNCC 1
    # gain and offset between the views do not change the cost
    gained = zncc_costs(left, 0.5 * right + 0.2, np.full(left.shape, 5.0, np.float32), offsets, window=3)
    assert np.allclose(interior(gained), interior(costs), atol=1e-3)


@pytest.mark.parametrize("start_error", [-3.4, -1.7, 0.0, 1.2, 2.6])
def test_a_disparity_off_by_up_to_the_radius_is_corrected_to_the_sub_pixel_shift(start_error: float) -> None:
    true_d = 10.3
    left, right = shifted_pair(true_d)
    start = np.full(left.shape, true_d + start_error, np.float32)
    out = full_res_subpixel(start, left, right, radius=4, window=4)
    err = np.abs(interior(out) - true_d)
    assert np.median(err) < 0.05 and np.mean(err < 0.15) > 0.95, (start_error, float(np.median(err)))


def test_the_right_view_is_corrected_against_the_left_image() -> None:
    true_d = 6.6
    left, right = shifted_pair(true_d)
    start = np.full(left.shape, true_d - 2.2, np.float32)
    out = full_res_subpixel(start, right, left, radius=3, window=4, view="right")
    err = np.abs(out[8:-8, 8:-24] - true_d)
    assert np.median(err) < 0.05


def test_pixels_it_cannot_mend_keep_their_disparity() -> None:
    left, right = shifted_pair(10.0)
    # off by more than the radius: no pixel can reach the truth; a correction never exceeds radius - 1 + 0.5
    # (the best offset at an end keeps the pixel), and a pixel whose texture has no interior minimum is kept
    far = np.full(left.shape, 16.0, np.float32)
    out = full_res_subpixel(far, left, right, radius=3, window=4)
    assert np.all(np.abs(out - 16.0) <= 2.5 + 1e-5) and np.mean(out == 16.0) > 0.5
    # candidates left of the image's first column: those pixels are kept whatever their cost
    near_edge = np.full(left.shape, 11.0, np.float32)
    out = full_res_subpixel(near_edge, left, right, radius=3, window=4)
    assert np.array_equal(out[:, :14], near_edge[:, :14])  # x - 11 - 3 < 0
    assert not np.array_equal(out[8:-8, 24:-8], near_edge[8:-8, 24:-8])


def test_semi_global_aggregation_of_the_offsets_removes_isolated_wrong_minima() -> None:
    """Noise in the right image gives a small ZNCC window wrong minima; aggregating the offsets' costs over the
    image (p2 > 0) brings most of those pixels back to the true shift."""
    true_d = 8.3
    left, right = shifted_pair(true_d, 80, 200)
    right = right + np.random.default_rng(7).normal(0.0, 0.08, right.shape).astype(np.float32)
    start = np.full(left.shape, true_d + 1.6, np.float32)
    plain = full_res_subpixel(start, left, right, radius=4, window=1)
    aggregated = full_res_subpixel(start, left, right, radius=4, window=1, p1=0.4, p2=4.0)
    bad_plain = float(np.mean(np.abs(interior(plain) - true_d) > 0.5))
    bad_aggregated = float(np.mean(np.abs(interior(aggregated) - true_d) > 0.5))
    assert bad_plain > 0.05 and bad_aggregated < 0.5 * bad_plain, (bad_plain, bad_aggregated)


def test_the_compiled_costs_match_the_opencv_reference() -> None:
    if full_res_step._zncc_compiled is None:
        pytest.skip("numba is not installed")
    left, right = shifted_pair(5.5, 40, 90)
    disp = (np.random.default_rng(2).random(left.shape) * 4 + 3).astype(np.float32)
    offsets = np.arange(-2, 3, dtype=np.float32)
    matcher = full_res_step.ZnccMatcher(left, right, 3, "left")
    expected = np.stack([matcher.cost(disp + off) for off in offsets])
    assert np.allclose(zncc_costs(left, right, disp, offsets, 3, "left"), expected, atol=2e-3)
    matcher = full_res_step.ZnccMatcher(right, left, 2, "right")
    expected = np.stack([matcher.cost(disp + off) for off in offsets])
    assert np.allclose(zncc_costs(right, left, disp, offsets, 2, "right"), expected, atol=2e-3)


def test_the_compiled_costs_do_not_depend_on_the_bands_of_rows() -> None:
    """Jobs of (offset, band of rows), each band computed with a halo of ``window`` rows: the same costs for any
    number of bands, also more bands than rows."""
    if full_res_step._zncc_compiled is None:
        pytest.skip("numba is not installed")
    left, right = shifted_pair(5.5, 11, 40)
    disp = (np.random.default_rng(4).random(left.shape) * 4 + 3).astype(np.float32)
    offsets = np.arange(-2, 3, dtype=np.float32)
    mean_t, var_t = full_res_step.box_moments(left, 3)
    runs = [full_res_step._zncc_compiled(left, right, disp, offsets, 3, np.float32(-1.0), mean_t, var_t, bands)
            for bands in (1, 2, 3, 16)]
    for got in runs[1:]:
        np.testing.assert_allclose(got, runs[0], atol=1e-6)


def test_the_compiled_selection_matches_its_plain_python_source() -> None:
    if full_res_step._select_compiled is None:
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(3)
    costs = rng.random((7, 9, 13)).astype(np.float32)
    disp = (rng.random((9, 13)) * 6).astype(np.float32)
    for left_view in (True, False):
        expected = select_offsets(costs, disp, 3, left_view)
        assert np.allclose(full_res_step._select_compiled(costs, disp, 3, left_view), expected, atol=1e-5)
    # one pixel by hand: best offset index 4 (offset +1) with costs 0.5, 0.1, 0.3 around it
    costs = np.ones((7, 1, 9), np.float32)
    costs[3:6, 0, 4] = (0.5, 0.1, 0.3)
    out = select_offsets(costs, np.full((1, 9), 0.25, np.float32), 3, True)
    assert out[0, 4] == pytest.approx(0.25 + 1.0 + 0.5 * (0.5 - 0.3) / (0.5 - 0.2 + 0.3))


def test_holes_stay_holes_and_do_not_disturb_their_neighbours() -> None:
    true_d = 10.3
    left, right = shifted_pair(true_d)
    start = np.full(left.shape, true_d + 1.2, np.float32)
    start[30, 80] = np.nan
    start[31, 81] = np.inf
    out = full_res_subpixel(start, left, right, radius=3, window=4)
    assert np.isnan(out[30, 80]) and not np.isfinite(out[31, 81])
    finite = np.isfinite(start)
    assert np.median(np.abs(out[finite] - true_d)[::7]) < 0.1


def test_bad_arguments_are_one_clear_error() -> None:
    img = textured(16, 32)
    with pytest.raises(ValueError, match="one size"):
        full_res_subpixel(np.zeros((16, 31), np.float32), img, img)
    with pytest.raises(ValueError, match="radius and window"):
        full_res_subpixel(np.zeros_like(img), img, img, radius=0)
    with pytest.raises(ValueError, match="view must be"):
        full_res_subpixel(np.zeros_like(img), img, img, view="up")
    with pytest.raises(ValueError, match="p1, p2"):
        full_res_subpixel(np.zeros_like(img), img, img, p2=-1.0)
    with pytest.raises(ValueError, match="full_res_radius"):
        PostProcessConfig(full_res_radius=0)
    with pytest.raises(ValueError, match="full_res_p1"):
        PostProcessConfig(full_res_p1=-0.1)


def test_the_fast_preset_runs_the_step_and_it_sharpens_a_sub_pixel_shift(tmp_path) -> None:
    """``fast``'s chain held at 3/8 (where the coarse disparity is further off than at fast's 0.5) on a pair
    shifted by 9.4 px: the step (fast's settings: +-2 px, 7x7 ZNCC, SGM over the offsets) is timed, and the error of the
    published disparity falls with it (the default's pipeline leaves it off). The pair is small, so the scale is
    held (``small_images`` would run it at full resolution, where the step has less to mend)."""
    from lrcr_ros.pipeline import StereoPipeline

    true_d = 9.4
    left = (textured(96, 320, seed=5) * 255).astype(np.float32)
    right = sample_along_rows(left, np.full(left.shape, true_d, np.float32))
    left, right = left.astype(np.uint8), right.astype(np.uint8)
    held = tmp_path / "fast_held.yaml"
    held.write_text("extends: fast\nsmall_images: null\nscale: 0.375\n")
    pipe = StereoPipeline.from_model(str(held), max_disparity=32)
    on = pipe(left, right, channel_order="gray", right_view=False)
    pipe.set_postprocess(full_res_step=False)
    off = pipe(left, right, channel_order="gray", right_view=False)
    assert "full_res_step" in on.timings and "full_res_step" not in off.timings
    err_on = float(np.mean(np.abs(on.disparity[16:-16, 48:-16] - true_d)))
    err_off = float(np.mean(np.abs(off.disparity[16:-16, 48:-16] - true_d)))
    assert err_on < 0.5 * err_off, (err_on, err_off)
    assert not StereoPipeline.from_model("default").postprocess.full_res_step
