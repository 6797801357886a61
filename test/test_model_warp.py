"""Horizontal warping by known disparity fields, and the comparative branch's inputs for consistent pairs."""
from __future__ import annotations

import numpy as np
import torch

from lrcr_ros.model.comparative import ComparativeBranch, consistency_error, induced_disparities
from lrcr_ros.model.warp import (
    column_grid, left_to_right, right_to_left, sample_rows, warp_image_right_to_left,
)

torch.set_num_threads(1)
H, W = 5, 24


def _map(a: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(a, dtype=torch.float64).reshape(1, 1, *a.shape[-2:])


def test_sample_rows_integer_fractional_and_border() -> None:
    rng = np.random.default_rng(0)
    values = rng.normal(size=(H, W))
    x = np.arange(W)[None, :].repeat(H, 0).astype(float)
    # integer shift by 3: v(x - 3); columns x < 3 clamp to column 0 (replicate border)
    out = sample_rows(_map(values), _map(x - 3))[0, 0].numpy()
    np.testing.assert_allclose(out[:, 3:], values[:, : W - 3], atol=1e-12)
    np.testing.assert_allclose(out[:, :3], values[:, :1].repeat(3, 1), atol=1e-12)
    # fractional shift by 2.25: coordinate (x - 3) + 0.75 -> 0.25 v(x - 3) + 0.75 v(x - 2)
    out = sample_rows(_map(values), _map(x - 2.25))[0, 0].numpy()
    np.testing.assert_allclose(out[:, 3:], 0.25 * values[:, : W - 3] + 0.75 * values[:, 1: W - 2], atol=1e-12)
    # right border: x + 4.5 past W - 1 -> the last column
    out = sample_rows(_map(values), _map(x + 4.5))[0, 0].numpy()
    np.testing.assert_allclose(out[:, W - 5:], values[:, -1:].repeat(5, 1), atol=1e-12)
    np.testing.assert_allclose(out[:, : W - 5], 0.5 * values[:, 4: W - 1] + 0.5 * values[:, 5:], atol=1e-12)
    # coordinate exactly W - 1 is the last value (no read past the end)
    assert sample_rows(_map(values), _map(np.full((H, W), W - 1.0)))[0, 0, 2, 0].item() == values[2, -1]


def test_sample_rows_reproduces_linear_functions_exactly() -> None:
    """Linear interpolation of a linear row function is exact at any real coordinate inside the row."""
    x = np.arange(W, dtype=float)
    values = np.stack([2.0 * x + r for r in range(H)])
    coords = np.random.default_rng(1).uniform(0, W - 1, (H, W))
    out = sample_rows(_map(values), _map(coords))[0, 0].numpy()
    np.testing.assert_allclose(out, 2.0 * coords + np.arange(H)[:, None], atol=1e-12)


def test_sample_rows_multichannel_and_batch() -> None:
    v = torch.randn(2, 3, H, W, dtype=torch.float64)
    coords = torch.full((2, 1, H, W), 4.0, dtype=torch.float64)
    out = sample_rows(v, coords)
    torch.testing.assert_close(out, v[..., 4:5].expand(-1, -1, -1, W))


def test_constant_disparity_warps() -> None:
    """D_left = 4 everywhere: D'_left(x) = D_right(x - 4), D'_right(x) = D_left(x + D_right(x))."""
    rng = np.random.default_rng(2)
    d_right = rng.uniform(0, 6, (H, W))
    d_left = np.full((H, W), 4.0)
    out = right_to_left(_map(d_left), _map(d_right))[0, 0].numpy()
    np.testing.assert_allclose(out[:, 4:], d_right[:, : W - 4], atol=1e-12)
    np.testing.assert_allclose(out[:, :4], d_right[:, :1].repeat(4, 1), atol=1e-12)
    d_right_const = np.full((H, W), 2.5)
    field = rng.uniform(0, 6, (H, W))
    out = left_to_right(_map(d_right_const), _map(field))[0, 0].numpy()
    np.testing.assert_allclose(out[:, : W - 3], 0.5 * field[:, 2: W - 1] + 0.5 * field[:, 3:], atol=1e-12)


def test_linear_disparity_field_warps_match_numpy_interp() -> None:
    """D_left(x) = 0.2 x + 1 (a slanted plane): D'_left(x) = D_right(0.8 x - 1), linear along the row with the
    border value outside (what np.interp does); D'_right(x) = D_left(x + D_right(x)) likewise."""
    rng = np.random.default_rng(6)
    x = np.arange(W, dtype=float)
    d_left = np.tile(0.2 * x + 1.0, (H, 1))
    d_right = rng.uniform(0, 8, (H, W))
    out = right_to_left(_map(d_left), _map(d_right))[0, 0].numpy()
    ref = np.stack([np.interp(x - d_left[r], x, d_right[r]) for r in range(H)])
    np.testing.assert_allclose(out, ref, atol=1e-12)
    out_r = left_to_right(_map(d_right), _map(d_left))[0, 0].numpy()
    ref_r = np.stack([np.interp(x + d_right[r], x, d_left[r]) for r in range(H)])
    np.testing.assert_allclose(out_r, ref_r, atol=1e-12)


def test_image_reconstruction_from_a_shifted_view() -> None:
    """R(x) = L(x + 5) (the scene shifted by disparity 5): warping R by D_left = 5 gives L where x >= 5."""
    rng = np.random.default_rng(3)
    big = rng.uniform(size=(H, W + 5))
    left, right = big[:, :W], big[:, 5:]
    rec = warp_image_right_to_left(_map(right), _map(np.full((H, W), 5.0)))[0, 0].numpy()
    np.testing.assert_allclose(rec[:, 5:], left[:, 5:], atol=1e-12)


def _consistent_slanted_pair(a: float = 0.1, b: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A slanted plane seen by both views: D_L(x) = a x + b; the right-view point x_r = x - D_L(x) sees
    D_R(x_r) = (a x_r + b) / (1 - a) (solve x = (x_r + b) / (1 - a)), with a per-row offset in b."""
    x = np.arange(W, dtype=float)[None, :]
    rows = np.arange(H, dtype=float)[:, None] * 0.5
    d_left = a * x + b + rows
    d_right = (a * x + b + rows) / (1 - a)
    return d_left, d_right


def test_induced_disparity_equals_own_for_consistent_pair() -> None:
    d_left, d_right = _consistent_slanted_pair()
    ind_l, ind_r = induced_disparities(_map(d_left), _map(d_right))
    x = np.arange(W)[None, :]
    inside_l = (x - d_left) >= 0  # the partner pixel lies inside the right image
    inside_r = (x + d_right) <= W - 1
    assert inside_l.sum() > H * W // 2 and inside_r.sum() > H * W // 2
    np.testing.assert_allclose(ind_l[0, 0].numpy()[inside_l], d_left[inside_l], atol=1e-10)
    np.testing.assert_allclose(ind_r[0, 0].numpy()[inside_r], d_right[inside_r], atol=1e-10)
    err_l = consistency_error(_map(d_left), ind_l)[0, 0].numpy()
    err_r = consistency_error(_map(d_right), ind_r)[0, 0].numpy()
    np.testing.assert_allclose(err_l[inside_l], 0.0, atol=1e-10)
    np.testing.assert_allclose(err_r[inside_r], 0.0, atol=1e-10)


def test_consistency_error_values_for_an_inconsistent_pair() -> None:
    """Right view off by 1.5 px everywhere: |D - D'| = 1.5 -> error 1 - e^-1.5 on both views."""
    d_left = np.full((H, W), 3.0)
    d_right = np.full((H, W), 4.5)
    ind_l, ind_r = induced_disparities(_map(d_left), _map(d_right))
    expected = 1.0 - np.exp(-1.5)
    np.testing.assert_allclose(consistency_error(_map(d_left), ind_l).numpy(), expected, atol=1e-12)
    np.testing.assert_allclose(consistency_error(_map(d_right), ind_r).numpy(), expected, atol=1e-12)
    big = consistency_error(torch.zeros(1), torch.full((1,), 1e3)).item()
    assert 0.99 < big <= 1.0


def test_comparative_branch_output_is_a_map_in_unit_interval_and_scale_free() -> None:
    """The branch sees (D, D') / D_max: scaling D, D' and the range together leaves the map unchanged."""
    torch.manual_seed(4)
    d, ind = torch.rand(2, 1, H, W) * 30, torch.rand(2, 1, H, W) * 30
    branch = ComparativeBranch(32).requires_grad_(False)
    out = branch(d, ind)
    assert out.shape == (2, 1, H, W) and float(out.min()) > 0 and float(out.max()) < 1
    twice = ComparativeBranch(64)
    twice.load_state_dict(branch.state_dict())
    torch.testing.assert_close(twice(2 * d, 2 * ind), out)
    # direct evaluation: conv -> relu -> conv -> sigmoid on concat(D, D') / 32
    x = torch.cat([d, ind], 1) / 32
    ref = torch.sigmoid(branch.conv2(torch.relu(branch.conv1(x))))
    torch.testing.assert_close(out, ref)


def test_sample_rows_gradient_wrt_coordinate_is_the_row_slope() -> None:
    """The warp is differentiable in the disparity: d v(x) / dx = v(x1) - v(x0) inside a cell."""
    values = _map(np.arange(W, dtype=float)[None, :].repeat(H, 0) ** 2)
    coords = torch.full((1, 1, H, W), 6.25, dtype=torch.float64, requires_grad=True)
    sample_rows(values, coords).sum().backward()
    np.testing.assert_allclose(coords.grad.numpy(), 7.0 ** 2 - 6.0 ** 2)


def test_column_grid() -> None:
    assert column_grid(torch.zeros(1, 1, 2, 4)).flatten().tolist() == [0.0, 1.0, 2.0, 3.0]
