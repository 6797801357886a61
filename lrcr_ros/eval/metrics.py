"""Disparity metrics (docs/interfaces.md, "Metrics"). Every function takes an explicit valid mask: state it with every number.

Predictions that are not finite (holes) count as errors of infinite size, so they are bad at every threshold
and excluded from nothing: score a hole-filled variant separately if one is wanted.
"""
from __future__ import annotations

import numpy as np

THRESHOLDS = (1, 2, 3, 5)


def _errors(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pred = np.asarray(pred, np.float64)
    gt = np.asarray(gt, np.float64)
    if pred.shape != gt.shape or valid.shape != gt.shape:
        raise ValueError(f"shapes differ: prediction {pred.shape}, ground truth {gt.shape}, mask {valid.shape}")
    mask = valid & np.isfinite(gt)
    err = np.abs(pred[mask] - gt[mask])
    err[~np.isfinite(err)] = np.inf
    return err, gt[mask]


def _mean_finite(err: np.ndarray) -> float:
    finite = np.isfinite(err)
    return float(err[finite].mean()) if finite.any() else float("nan")


def _percent(mask: np.ndarray) -> float:
    return float(mask.mean() * 100.0) if mask.size else float("nan")


def _d1_outlier(err: np.ndarray, gt: np.ndarray) -> np.ndarray:
    return (err > 3.0) & (err > 0.05 * np.abs(gt))


def epe(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> float:
    """Mean absolute error over valid pixels; holes (non-finite predictions) are left out of the mean."""
    return _mean_finite(_errors(pred, gt, valid)[0])


def bad_pixel_rate(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray, threshold: float) -> float:
    """Percentage of valid pixels with error > threshold (holes count as bad)."""
    return _percent(_errors(pred, gt, valid)[0] > threshold)


def d1_outliers(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> tuple[int, int]:
    """KITTI D1 counts: (outliers, valid pixels); outlier if error > 3 px and > 5 % of the true disparity."""
    err, g = _errors(pred, gt, valid)
    return int(_d1_outlier(err, g).sum()), int(err.size)


def d1_all(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> float:
    """KITTI D1 percentage for one frame (pool :func:`d1_outliers` counts for a pixel-weighted set figure)."""
    err, g = _errors(pred, gt, valid)
    return _percent(_d1_outlier(err, g))


def disparity_metrics(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray, d1: bool = False) -> dict[str, float]:
    """``{"epe", "bad1", "bad2", "bad3", "bad5", "holes", "pixels"[, "d1"]}`` over the mask."""
    return pooled_metrics([(pred, gt, valid)], d1)


def pooled_metrics(per_frame: list[tuple[np.ndarray, np.ndarray, np.ndarray]], d1: bool = False) -> dict[str, float]:
    """Pixel-weighted metrics over a set of (pred, gt, valid) frames (KITTI's way of averaging): the per-frame
    metrics above over all frames' valid pixels at once."""
    pairs = [_errors(pred, gt, valid) for pred, gt, valid in per_frame]
    err = np.concatenate([e for e, _ in pairs]) if pairs else np.zeros(0)
    g = np.concatenate([t for _, t in pairs]) if pairs else np.zeros(0)
    out = {"epe": _mean_finite(err)}
    for t in THRESHOLDS:
        out[f"bad{t}"] = _percent(err > t)
    out["holes"] = _percent(~np.isfinite(err))
    out["pixels"] = int(err.size)
    if d1:
        out["d1"] = _percent(_d1_outlier(err, g))
    return out


def left_right_consistent(disp_left: np.ndarray, disp_right: np.ndarray, threshold: float = 1.0) -> np.ndarray:
    """Pixels of the left view whose disparity agrees with the right view's, seen from the left:
    ``|D_L(x) - D_R(x - D_L(x))| <= threshold`` (linear along the row, clamped at the border).
    Holes (non-finite values) in either map are inconsistent."""
    import torch

    from ..model.comparative import induced_disparities

    if disp_left.shape != disp_right.shape:
        raise ValueError(f"left and right disparities differ in shape: {disp_left.shape} vs {disp_right.shape}")
    left = np.asarray(disp_left, np.float32)
    right = np.asarray(disp_right, np.float32)
    d_l = torch.from_numpy(np.nan_to_num(left, nan=0.0, posinf=0.0, neginf=0.0))[None, None]
    d_r = torch.from_numpy(np.nan_to_num(right, nan=np.inf, posinf=np.inf, neginf=np.inf))[None, None]
    induced = induced_disparities(d_l, d_r)[0][0, 0].numpy()
    return np.isfinite(left) & (np.abs(left - induced) <= threshold)


def consistency_split(per_frame: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
                      threshold: float = 2.0, consistency: float = 1.0) -> dict[str, float]:
    """Where the errors are, pooled over (pred_left, pred_right, gt, valid) frames, as percentages of all valid
    pixels: ``inconsistent`` (pixels failing the left-right check at ``consistency`` px, what a left-right
    check would refill), ``bad_inconsistent`` and ``bad_consistent`` (pixels with error > ``threshold`` among
    them; the two add up to the bad-``threshold`` rate)."""
    n = inconsistent = bad_in = bad_con = 0
    for pred_l, pred_r, gt, valid in per_frame:
        mask = valid & np.isfinite(gt)
        cons = left_right_consistent(pred_l, pred_r, consistency)
        err = np.abs(np.asarray(pred_l, np.float64) - gt)
        bad = ~(err <= threshold)  # holes (NaN) are bad
        n += int(mask.sum())
        inconsistent += int((mask & ~cons).sum())
        bad_in += int((mask & ~cons & bad).sum())
        bad_con += int((mask & cons & bad).sum())
    if n == 0:
        return {"inconsistent": float("nan"), "bad_inconsistent": float("nan"), "bad_consistent": float("nan")}
    return {"inconsistent": 100.0 * inconsistent / n, "bad_inconsistent": 100.0 * bad_in / n,
            "bad_consistent": 100.0 * bad_con / n}
