"""What the recurrent refinement and the hand-made left-right fill each buy on real pairs (docs/research.md).

The shipped ``default`` on every pair of a pairs folder, each at its own range, with the left-right check and
fill on and off, at ``--steps 0`` and 5: each pair's headline error and each variant's geometric mean over
domains (what ``evaluate --dataset pairs`` reports).

    .venv/bin/python scripts/refinement_vs_lr_fill.py [ROOT]      (default ROOT=../shared/realdev)
"""
from __future__ import annotations

import json
import sys

import torch

from lrcr_ros.data.pairs import PairFolder
from lrcr_ros.eval.pairs import PairsRow
from lrcr_ros.pipeline import StereoPipeline


def main(root: str = "../shared/realdev") -> None:
    torch.set_num_threads(1)
    folder = PairFolder(root)
    domains = folder.domains()
    out = {}
    for lr_check in (True, False):
        for steps in (0, 5):
            row = PairsRow(f"lr_check={lr_check} steps={steps}")
            for i in range(len(folder)):
                sample = folder[i]
                pipe = StereoPipeline.from_model("default", max_disparity=int(sample.max_disparity), steps=steps)
                pipe.set_postprocess(lr_check=lr_check)
                pred = pipe(sample.left, sample.right, right_view=False).disparity
                row.record(sample.name, domains[sample.name], pred, sample.disparity, sample.valid, 0.0)
            out[row.name] = {"geometric_mean": round(row.domain_geometric_mean(domains), 3),
                             "domains": {k: round(v, 2) for k, v in row.domain_errors(domains).items()},
                             "pairs": {k: round(v, 2) for k, v in row.errors.items()}}
            print(json.dumps({row.name: out[row.name]}), flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:])
