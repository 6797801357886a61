"""What ranges over 256 px buy and cost (docs/research.md, "2026-12-22 (6)").

Each ``NAME:FACTOR`` is a pair of a pairs folder (default ``../shared/realdev``) enlarged by FACTOR (bicubic; its
ground truth by nearest neighbour, times FACTOR): a camera of FACTOR times the resolution, with the same
scene. Each is run at its own range (largest true disparity + 8, rounded up to 16: over 256) and, as before
ranges over 256 were taken, capped at 256, by ``default`` and ``fast`` and by StereoSGBM. One JSON line per
pair: the share of pixels with ground truth beyond 256, each model's working scale, headline error (the
domain's: Middlebury bad-2, Scene Flow bad-1, in the enlarged pair's pixels) and seconds.

``--motorcycle-ranges 80,256,512`` then runs the Motorcycle pair (741x500, disparities up to about 70, never
trained or chosen on) at each of those ranges: what a generous range costs where the scene does not need it.
``--pairs ""`` runs the Motorcycle ranges alone.

    .venv/bin/python scripts/wide_ranges.py [--pairs sceneflow_ft3d_TRAIN_A_0000_0006:2,...] [--root DIR]
        [--motorcycle-ranges 80,128,256,320,400,512]
"""
from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np
import torch

from lrcr_ros.data.datasets import Motorcycle
from lrcr_ros.data.pairs import PairFolder, pair_range
from lrcr_ros.data.resize import ground_truth_at
from lrcr_ros.eval.pairs import headline_error
from lrcr_ros.eval.sgbm import sgbm_disparity
from lrcr_ros.pipeline import StereoPipeline

PAIRS = "sceneflow_ft3d_TRAIN_A_0000_0006:2,sceneflow_ft3d_A0032_0006:2,sceneflow_ft3d_dmbdemo_4:2.5"


def enlarged(sample, factor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A pair and its ground truth enlarged by ``factor``: (left, right, truth in the new pixels, valid)."""
    h, w = sample.left.shape[:2]
    size = (int(round(w * factor)), int(round(h * factor)))
    left, right = (cv2.resize(im, size, interpolation=cv2.INTER_CUBIC) for im in (sample.left, sample.right))
    truth, valid = ground_truth_at(sample.disparity, sample.valid, size[::-1], factor)
    return left, right, truth, valid


def run_model(model: str, max_disparity: int, left: np.ndarray, right: np.ndarray, domain: str,
              truth: np.ndarray, valid: np.ndarray) -> dict:
    """One model at one range: its working scale, the domain's headline error and the seconds of one call."""
    pipe = StereoPipeline.from_model(model, max_disparity=max_disparity)
    t0 = time.perf_counter()
    result = pipe(left, right, right_view=False)
    return {"working_scale": result.working_scale,
            "error": round(headline_error(domain, result.disparity, truth, valid), 2),
            "seconds": round(time.perf_counter() - t0, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", default=PAIRS)
    ap.add_argument("--root", default="../shared/realdev")
    ap.add_argument("--models", default="default,fast")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--motorcycle-ranges", default="", help="comma-separated ranges for the Motorcycle pair")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    wanted = [(item.split(":")[0], float(item.split(":")[1])) for item in args.pairs.split(",") if item]
    folder = PairFolder(args.root, [name for name, _ in wanted]) if wanted else None
    index = {folder.entries[i].name: i for i in range(len(folder))} if folder is not None else {}
    for name, factor in wanted:
        i = index[name]
        domain = folder.domain(i)
        left, right, truth, valid = enlarged(folder[i], factor)
        reach = pair_range(float(truth[valid].max()), left.shape[1])
        row = {"pair": name, "factor": factor, "size": f"{left.shape[1]}x{left.shape[0]}", "domain": domain,
               "range": reach, "beyond_256_pct": round(100.0 * float((truth[valid] > 256).mean()), 2)}
        for d in (256, reach):
            row[f"sgbm@{d}"] = round(headline_error(domain, sgbm_disparity(left, right, d), truth, valid), 2)
        for model in args.models.split(","):
            for d in (256, reach):
                row[f"{model}@{d}"] = run_model(model, d, left, right, domain, truth, valid)
        print(json.dumps(row), flush=True)
    if args.motorcycle_ranges:
        sample = Motorcycle()[0]
        left, right, truth, valid = sample.left, sample.right, sample.disparity, sample.valid
        for d in (int(v) for v in args.motorcycle_ranges.split(",")):
            row = {"pair": "motorcycle", "range": d,
                   "sgbm": round(headline_error("middlebury", sgbm_disparity(left, right, d), truth, valid), 2)}
            for model in args.models.split(","):
                run_model(model, d, left, right, "middlebury", truth, valid)  # warm-up: this range's allocations
                row[model] = run_model(model, d, left, right, "middlebury", truth, valid)
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
