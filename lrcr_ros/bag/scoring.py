"""Per-frame and overall scores of a bag run (model, per recurrent step, StereoSGBM), and timing summaries.

All metrics come from :mod:`lrcr_ros.eval.metrics` over one mask, stated in every report: the pixels where the
ground truth is known (finite and not below the ground-truth message's ``min_disparity``). Holes in a prediction
(pixels the message marks invalid) count as errors at every threshold and are left out of the EPE mean.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..eval.metrics import disparity_metrics, pooled_metrics

MASK = ("pixels with known ground truth (gt/disparity finite and >= its min_disparity); holes (invalid output "
        "pixels) count as errors and are left out of the EPE mean; overall = pixel-weighted over all frames")
METRIC_KEYS = ("epe", "bad1", "bad2", "bad3", "bad5", "d1", "holes", "pixels")


@dataclass
class FrameScore:
    """One frame's record: stamp, size, timings (ms), and metrics where ground truth exists."""

    index: int
    stamp: int
    height: int
    width: int
    model: dict[str, float] | None = None
    sgbm: dict[str, float] | None = None
    steps: list[dict[str, float]] = field(default_factory=list)
    steps_run: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    sgbm_ms: float | None = None
    latency_ms: float | None = None
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "stamp": _stamp(self.stamp), "stamp_ns": self.stamp, "height": self.height,
                "width": self.width, "model": self.model, "sgbm": self.sgbm, "steps": self.steps,
                "steps_run": self.steps_run, "timings_ms": self.timings, "sgbm_ms": self.sgbm_ms,
                "latency_ms": self.latency_ms, "note": self.note}


def _stamp(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def frame_metrics(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> dict[str, float]:
    """EPE, bad-1/2/3/5, KITTI D1, holes and pixel count of one frame over the mask."""
    return disparity_metrics(pred, gt, valid, d1=True)


class Pool:
    """Collects (prediction, gt, valid) per method and step for pixel-weighted overall numbers.

    Keeps only the per-pixel errors that matter (masked values), not whole frames.
    """

    def __init__(self) -> None:
        self._items: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}

    def add(self, key: str, pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> None:
        mask = valid & np.isfinite(gt)
        p, g = np.asarray(pred, np.float32)[mask], np.asarray(gt, np.float32)[mask]
        self._items.setdefault(key, []).append((p, g, np.ones(p.shape, bool)))

    def frames(self, key: str) -> int:
        return len(self._items.get(key, []))

    def metrics(self, key: str) -> dict[str, float] | None:
        items = self._items.get(key)
        return pooled_metrics(items, d1=True) if items else None

    def keys(self) -> list[str]:
        return list(self._items)


def time_summary(values: list[float]) -> dict[str, float] | None:
    """mean / median / p90 / min / max of milliseconds (None when there are none)."""
    v = np.asarray([x for x in values if x is not None], np.float64)
    if v.size == 0:
        return None
    return {"mean": round(float(v.mean()), 2), "median": round(float(np.median(v)), 2),
            "p90": round(float(np.percentile(v, 90)), 2), "min": round(float(v.min()), 2),
            "max": round(float(v.max()), 2), "count": int(v.size)}


def stage_means(frames: list[FrameScore]) -> dict[str, float]:
    """Mean milliseconds of each pipeline stage over the frames."""
    stages: dict[str, list[float]] = {}
    for f in frames:
        for k, v in f.timings.items():
            stages.setdefault(k, []).append(float(v))
    return {k: round(float(np.mean(v)), 2) for k, v in stages.items()}
