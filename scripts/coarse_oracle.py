"""How much any coarse refinement could buy through the shipped read-out (docs/research.md).

The shipped ``default`` on every pair of a pairs folder, each at its own range, with the LRCR's coarse left
disparity replaced by the ground truth (sampled to the LRCR's resolution and levels; the winner where the truth
is unknown) and the right view's left as its coarse winner: an oracle for what a perfect recurrent refinement of
the left view could give. Each variant's geometric mean over domains of the headline errors, against
``--steps 0`` (the coarse winners of both views), with the shipped fine read-out window (+-f levels) and narrower
ones, with and without the left-right check and fill.

    .venv/bin/python scripts/coarse_oracle.py [ROOT]      (default ROOT=../shared/realdev)
"""
from __future__ import annotations

import json
import sys

import cv2
import numpy as np
import torch
from torch import Tensor

from lrcr_ros.data.pairs import PairFolder
from lrcr_ros.eval.pairs import PairsRow
from lrcr_ros.model.comparative import consistency_maps
from lrcr_ros.model.disparity import winner_takes_all
from lrcr_ros.pipeline import StereoPipeline, unit_range

# (name, coarse left from the ground truth, fine read-out radius in levels (None: the shipped +-f), fill on)
VARIANTS = [("steps=0", False, None, True), ("oracle", True, None, True), ("oracle radius=1", True, 1, True),
            ("oracle radius=0", True, 0, True), ("steps=0 no fill", False, None, False),
            ("oracle no fill", True, None, False), ("oracle radius=0 no fill", True, 0, False)]


def coarse_truth(gt: np.ndarray, valid: np.ndarray, shape: tuple[int, int], scale: float, factor: int) -> Tensor:
    """Input-resolution ground truth -> the LRCR's (1, 1, h, w) disparity in pooled levels (NaN: unknown)."""
    truth = np.where(valid, gt, np.nan).astype(np.float32)
    sampled = cv2.resize(truth, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST) * scale
    return torch.from_numpy((sampled - (factor - 1) / 2.0) / factor)[None, None]



def run_pair(pipe: StereoPipeline, sample, rows: dict[str, PairsRow], domain: str) -> None:
    """Every variant on one pair, sharing its features and aggregated volumes."""
    pipe = pipe.at_size(*sample.left.shape[:2])  # the working scale the pipeline runs this pair's size at
    tl, tr, guides = pipe.prepare(sample.left, sample.right)
    size = tuple(guides[0].shape)
    model = pipe.model
    vol_l, vol_r = model.aggregate(*model.volumes_from_features(model.features(tl, tr)), tl, tr)
    c_l, c_r = model.lrcr_volumes(vol_l, vol_r)
    win_l, win_r = winner_takes_all(c_l), winner_takes_all(c_r)
    truth = coarse_truth(sample.disparity, sample.valid, tuple(c_l.shape[-2:]), pipe.working_scale,
                         model.pool_factor)
    oracle_l = torch.where(torch.isfinite(truth), truth, win_l)
    work_guides = (unit_range(tl[0, 0].numpy()), unit_range(tr[0, 0].numpy()))
    shipped_window = model.coarse.window
    for name, use_truth, radius, fill in VARIANTS:
        d_l = oracle_l if use_truth else win_l
        a_l, a_r = consistency_maps(d_l, win_r)
        model.coarse.window = shipped_window if radius is None else (lambda f, r=radius: r)
        pipe.set_postprocess(lr_check=fill)
        try:
            step = pipe._fine_read_out(vol_l, vol_r, d_l, win_r, a_l, a_r)
            step = pipe._lr_fill(*step, work_guides, right_view=False)
            disp = pipe._finish(step, size, guides, right_view=False)[0]
        finally:
            model.coarse.window = shipped_window
        rows[name].record(sample.name, domain, disp, sample.disparity, sample.valid, 0.0)
    pipe.set_postprocess(lr_check=True)


@torch.no_grad()
def main(root: str = "../shared/realdev") -> None:
    torch.set_num_threads(2)
    folder = PairFolder(root)
    domains = folder.domains()
    rows = {name: PairsRow(name) for name, *_ in VARIANTS}
    for i in range(len(folder)):
        sample = folder[i]
        pipe = StereoPipeline.from_model("default", max_disparity=int(sample.max_disparity), steps=0)
        run_pair(pipe, sample, rows, domains[sample.name])
    for name, row in rows.items():
        print(json.dumps({name: {"geometric_mean": round(row.domain_geometric_mean(domains), 3),
                                 "domains": {k: round(v, 2) for k, v in row.domain_errors(domains).items()}}}),
              flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:])
