"""The weighted median at depth edges swept over its settings (docs/research.md, "2026-12-22 (9)").

Each pair of a pairs folder (default ``../shared/realdev``) runs once through a preset at its own range with
``postprocess.weighted_median`` off; each ``RADIUS:EDGE:SIGMA_I`` setting then filters that output as the
pipeline does with the filter on (``postprocess.filter_disparity``: the pixels whose 3x3 disparity range
exceeds EDGE px take the image-guided weighted median of their (2 RADIUS + 1)^2 window, sigma_s = RADIUS).
Prints a markdown table: each setting's headline geometric mean over domains and per domain, and, with
``--motorcycle``, bad-1 / bad-2 on the Motorcycle pair (range 80, never trained or chosen on) and the filter's
milliseconds on Motorcycle resized to 640x480.

    .venv/bin/python scripts/edge_median_sweep.py [--root DIR] [--model default]
        [--settings 3:1:0.05,5:1:0.05,7:1:0.05] [--motorcycle]
"""
from __future__ import annotations

import argparse
import time

import cv2
import numpy as np
import torch

from lrcr_ros.data.datasets import Motorcycle
from lrcr_ros.data.pairs import PairFolder
from lrcr_ros.eval.metrics import bad_pixel_rate
from lrcr_ros.eval.pairs import geometric_mean, headline_error
from lrcr_ros.model.postprocess import PostProcessConfig, filter_disparity
from lrcr_ros.pipeline import StereoPipeline, to_gray, unit_range

SETTINGS = "3:1:0.05,5:1:0.05,7:1:0.05,9:1:0.05"


def parse_settings(text: str) -> list[tuple[int, float, float]]:
    """``"7:1:0.05,5:0.5:0.1"`` -> [(7, 1.0, 0.05), (5, 0.5, 0.1)] (radius, edge threshold, sigma_i)."""
    out = []
    for item in text.split(","):
        radius, edge, sigma = item.split(":")
        out.append((int(radius), float(edge), float(sigma)))
    return out


def edge_median(disp: np.ndarray, guide: np.ndarray, setting: tuple[int, float, float]) -> np.ndarray:
    """``disp`` (the pipeline's output with the filter off) through the filter with ``setting``."""
    radius, edge, sigma = setting
    cfg = PostProcessConfig(median=False, bilateral=False, weighted_median=True, weighted_median_edge=edge,
                            weighted_median_radius=radius, weighted_median_sigma_intensity=sigma,
                            weighted_median_sigma_space=float(radius))
    return filter_disparity(disp, guide, cfg)


def unfiltered(model: str, left: np.ndarray, right: np.ndarray, max_disparity: int) -> tuple[np.ndarray, np.ndarray]:
    """The preset's left disparity with the weighted median off, and the guide the pipeline gives it."""
    pipe = StereoPipeline.from_model(model, max_disparity=max_disparity)
    pipe.set_postprocess(weighted_median=False)
    return pipe(left, right, right_view=False).disparity, unit_range(to_gray(left))


def sweep_pairs(root: str, model: str, settings: list) -> dict:
    """{setting or None: {domain: mean headline error}} over the folder's pairs."""
    folder = PairFolder(root)
    domains = folder.domains()
    errors: dict = {}
    for i in range(len(folder)):
        sample = folder[i]
        domain = domains[sample.name]
        disp, guide = unfiltered(model, sample.left, sample.right, int(sample.max_disparity or 64))
        for setting in [None, *settings]:
            out = disp if setting is None else edge_median(disp, guide, setting)
            errors.setdefault(setting, {}).setdefault(domain, []).append(
                headline_error(domain, out, sample.disparity, sample.valid))
    return {k: {d: float(np.mean(v)) for d, v in per.items()} for k, per in errors.items()}


def sweep_motorcycle(model: str, settings: list) -> dict:
    """{setting or None: (bad-1, bad-2, ms at 640x480)} on the Motorcycle pair."""
    sample = Motorcycle()[0]
    left, right, gt, valid = sample.left, sample.right, sample.disparity, sample.valid
    disp, guide = unfiltered(model, left, right, 80)
    small = [cv2.resize(im, (640, 480), interpolation=cv2.INTER_AREA) for im in (left, right)]
    disp_small, guide_small = unfiltered(model, *small, 128)
    out = {}
    for setting in [None, *settings]:
        filtered = disp if setting is None else edge_median(disp, guide, setting)
        ms = None
        if setting is not None:
            edge_median(disp_small, guide_small, setting)  # compiled and warm
            t0 = time.perf_counter()
            edge_median(disp_small, guide_small, setting)
            ms = 1000 * (time.perf_counter() - t0)
        out[setting] = (bad_pixel_rate(filtered, gt, valid, 1.0), bad_pixel_rate(filtered, gt, valid, 2.0), ms)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/realdev")
    ap.add_argument("--model", default="default")
    ap.add_argument("--settings", default=SETTINGS, help="RADIUS:EDGE:SIGMA_I,... (sigma_s = RADIUS)")
    ap.add_argument("--motorcycle", action="store_true")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    settings = parse_settings(args.settings)
    pairs = sweep_pairs(args.root, args.model, settings)
    moto = sweep_motorcycle(args.model, settings) if args.motorcycle else {}
    names = sorted(next(iter(pairs.values())))
    head = "| radius, edge px, sigma_i | geo | " + " / ".join(names) + (
        " | Motorcycle bad-1 / bad-2 | ms at 640x480" if moto else "") + " |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for setting, per in pairs.items():
        label = "none" if setting is None else ", ".join(f"{v:g}" for v in setting)
        row = f"| {label} | {geometric_mean(list(per.values())):.3f} | " + " / ".join(
            f"{per[d]:.2f}" for d in names)
        if moto:
            bad1, bad2, ms = moto[setting]
            row += f" | {bad1:.2f} / {bad2:.2f} | " + ("" if ms is None else f"{ms:.0f}")
        print(row + " |", flush=True)


if __name__ == "__main__":
    main()
