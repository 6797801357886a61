"""Where the errors left after default's left-right fill are, and which of them its working-resolution LRCR fixes.

Every pair of a pair folder (default ../shared/realdev) goes through ``default`` up to the LRCR's inputs, at its
own range; then, per pair and per domain, the share of labelled pixels in each error bin (input pixels) before
the LRCR (t = 0) and after it (t = T), and for the gross errors (> 8 px at t = 0) the share that the two views
agree on (left-right difference at most 1 working px) and the share whose true match lies outside the right
image (x - D_true < 0).

    .venv/bin/python scripts/residual_errors.py [--root DIR] [--model PRESET] [--threads N]
"""
from __future__ import annotations

import argparse

import numpy as np
import torch

from lrcr_ros.model.fine_lrcr import induced_disparity
from lrcr_ros.model.stereo_model import load_stereo_model
from lrcr_ros.presets import resolve_model
from lrcr_ros.train.fine_trainer import capture_pairs, folder_samples
from lrcr_ros.train.lrcr_trainer import pair_folder

EDGES = [0, 1, 2, 4, 8, 16, np.inf]
HEADS = ["0-1", "1-2", "2-4", "4-8", "8-16", ">16"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/realdev")
    ap.add_argument("--model", default="default")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    chain = load_stereo_model(resolve_model(args.model))
    if chain.fine is None:
        raise SystemExit(f"{args.model} has no working-resolution LRCR (fine_lrcr)")
    fine = chain.fine.eval()
    pairs = capture_pairs(chain, folder_samples(pair_folder({"root": args.root})))
    print("\n| pair | domain | " + " | ".join(f"{h} px t0 / tT" for h in HEADS)
          + " | gross (> 8 px) | of which the views agree | of which the match is outside |")
    print("|---" * (len(HEADS) + 5) + "|")
    by_domain: dict[str, list[np.ndarray]] = {}
    for p in pairs:
        with torch.no_grad():
            refined = fine(p.left, p.right)[-1][0]
        valid = p.valid[0, 0].numpy()
        gt = p.gt[0, 0].numpy()
        start = p.left.disparity[0, 0].numpy()
        err0 = np.abs(start - gt)[valid] / p.scale
        err_t = np.abs(refined[0, 0].numpy() - gt)[valid] / p.scale
        hist = np.stack([np.histogram(e, EDGES)[0] / valid.sum() * 100 for e in (err0, err_t)])
        agree = (np.abs(start - induced_disparity(p.left.disparity, p.right.disparity, "left")[0, 0].numpy())
                 <= 1.0)[valid]
        outside = ((np.arange(gt.shape[1])[None, :] - gt) < 0)[valid]
        gross = err0 > 8
        n = max(int(gross.sum()), 1)
        by_domain.setdefault(p.domain, []).append(hist)
        print(f"| {p.name} | {p.domain} | " + " | ".join(f"{a:.1f} / {b:.1f}" for a, b in hist.T)
              + f" | {100 * gross.mean():.1f} % | {100 * (gross & agree).sum() / n:.0f} % |"
              f" {100 * (gross & outside).sum() / n:.0f} % |")
    print("\n| domain (mean over pairs) | " + " | ".join(f"{h} px t0 / tT" for h in HEADS) + " |")
    print("|---" * (len(HEADS) + 1) + "|")
    for domain, hists in by_domain.items():
        mean = np.mean(hists, axis=0)
        print(f"| {domain} | " + " | ".join(f"{a:.1f} / {b:.1f}" for a, b in mean.T) + " |")


if __name__ == "__main__":
    main()
