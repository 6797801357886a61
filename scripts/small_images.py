"""What ``small_images`` buys on a pair that trained and chose nothing: Motorcycle at several sizes (docs/research.md).

The Middlebury 2014 Motorcycle pair (scikit-image, 741x500, never trained or chosen on) area-resized to each
size, its ground truth resized by nearest neighbour and scaled; ``default`` and ``fast`` as shipped (images with
fewer pixels than 640x480 at a larger working scale, up to full resolution) and held at their own scale
(``small_images: null``), StereoSGBM at the same range. One JSON line per size: each model's working scale,
bad-2 (all pixels with ground truth), EPE and median seconds per pair over ``--runs`` runs after one warm-up.

    .venv/bin/python scripts/small_images.py [--sizes 741x500,555x375,370x250] [--runs 3] [--threads 2]
"""
from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from lrcr_ros.data.datasets import Motorcycle
from lrcr_ros.data.pairs import pair_range
from lrcr_ros.data.resize import ground_truth_at
from lrcr_ros.eval.metrics import disparity_metrics
from lrcr_ros.eval.sgbm import sgbm_disparity
from lrcr_ros.pipeline import StereoPipeline


def motorcycle_at(width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Motorcycle pair at ``width`` x ``height`` and its ground truth (NaN unknown) in that size's pixels."""
    sample = Motorcycle()[0]
    factor = width / sample.left.shape[1]
    truth, valid = ground_truth_at(sample.disparity, sample.valid, (height, width), factor)
    resize = lambda im: cv2.resize(im, (width, height), interpolation=cv2.INTER_AREA)  # noqa: E731
    return resize(sample.left), resize(sample.right), np.where(valid, truth, np.nan)


def timed(pipe: StereoPipeline, left: np.ndarray, right: np.ndarray, runs: int) -> tuple[object, float]:
    pipe(left, right, right_view=False)  # warm-up: this size's compiled kernels and allocations
    seconds, result = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        result = pipe(left, right, right_view=False)
        seconds.append(time.perf_counter() - t0)
    return result, statistics.median(seconds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="741x500,555x375,370x250")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        models = {}
        for name in ("default", "fast"):
            held = Path(tmp) / f"{name}_held.yaml"
            held.write_text(f"extends: {name}\nname: {name}_held\nsmall_images: null\n")
            models[name], models[f"{name} held"] = name, str(held)
        for size in args.sizes.split(","):
            width, height = (int(v) for v in size.split("x"))
            left, right, gt = motorcycle_at(width, height)
            valid = np.isfinite(gt)
            reach = pair_range(float(np.nanmax(gt)), width)
            row = {"size": size, "max_disparity": reach}
            for label, model in models.items():
                pipe = StereoPipeline.from_model(model, max_disparity=reach)
                result, seconds = timed(pipe, left, right, args.runs)
                m = disparity_metrics(result.disparity, gt, valid)
                row[label] = {"working_scale": result.working_scale, "bad2": round(m["bad2"], 2),
                              "epe": round(m["epe"], 3), "seconds": round(seconds, 3)}
            m = disparity_metrics(sgbm_disparity(left, right, reach), gt, valid)
            row["sgbm"] = {"bad2": round(m["bad2"], 2), "epe": round(m["epe"], 3)}
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
