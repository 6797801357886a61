"""Where the LRCR's input volume is wrong on synthetic training pairs: per scene kind, the share of pixels
without a match in the other view (occluded or beyond the left border) and the >2 px rate of the input's
winner (``mccnn_sgm`` read out without post-processing) on visible and on occluded pixels.

    .venv/bin/python scripts/synthetic_input_errors.py --size 96x192
    .venv/bin/python scripts/synthetic_input_errors.py --size 128x256 --set photo_texture_fraction=1.0

Seeds 500_000_000 + i: held out from training, like the settings search of the aggregation.
"""
from __future__ import annotations

import argparse

import numpy as np
import yaml


def main() -> None:
    from lrcr_ros.data.synthetic import SyntheticConfig, generate_pair
    from lrcr_ros.eval.evaluate import POSTPROCESS_OFF
    from lrcr_ros.pipeline import StereoPipeline

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="128x256", help="HxW of the pairs")
    ap.add_argument("--pairs", type=int, default=12)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a SyntheticConfig field")
    args = ap.parse_args()
    h, w = (int(v) for v in args.size.lower().split("x"))
    extra = {k: yaml.safe_load(v) for k, v in (s.split("=", 1) for s in args.set)}
    cfg = SyntheticConfig.from_dict({"height": h, "width": w, "max_disparity": 64, **extra})
    pipe = StereoPipeline.from_model("mccnn_sgm")
    pipe.set_postprocess(**POSTPROCESS_OFF)
    counts: dict[str, np.ndarray] = {}
    for i in range(args.pairs):
        s = generate_pair(500_000_000 + i, cfg)
        bad = ~(np.abs(pipe(s.left, s.right, right_view=False).disparity - s.disparity) <= 2.0)
        visible, occluded = s.valid & s.valid_noc, s.valid & ~s.valid_noc
        kind = "photo_regions" if "photo_regions" in s.name else "shapes"
        counts.setdefault(kind, np.zeros(4))
        counts[kind] += [visible.sum(), (bad & visible).sum(), occluded.sum(), (bad & occluded).sum()]
    print(f"{args.size}, {args.pairs} pairs, {extra or 'default settings'}:")
    for kind, (vis, vis_bad, occ, occ_bad) in sorted(counts.items()):
        print(f"  {kind:13s}  without a match {100 * occ / (vis + occ):5.1f} % of pixels   >2 px: visible "
              f"{100 * vis_bad / vis:5.1f} %, without a match {100 * occ_bad / max(occ, 1):5.1f} %, all "
              f"{100 * (vis_bad + occ_bad) / (vis + occ):5.1f} %")


if __name__ == "__main__":
    main()
