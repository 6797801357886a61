"""Patch training of the matching-cost network (Zbontar & LeCun; Shaked & Wolf).

For a left patch at a pixel with known disparity d, the positive right patch is centred within 1 px of
``x - d`` and the negative 4-10 px away (either side). Fast heads: hinge loss ``max(0, m + s_neg - s_pos)`` on
cosine similarities (margin 0.2). Decision heads: binary cross-entropy on the decision network plus the hinge on
the fast similarities, weighted 0.8 / 0.2 (resmatch's hybrid loss).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from ..checkpoint import write_checkpoint
from ..data.sample import StereoSample
from ..model.cost_net import CostNetSpec, MatchingCostNet, load_pretrained_mccnn
from ..pipeline import standardise, to_gray
from ..presets import Preset, resolve_model
from .config import TrainConfig, synthetic_config
from .log import CSVLog, plot_curves

PATCH = 11
HALF = PATCH // 2


def sample_patch_triplets(sample: StereoSample, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """(n, 1, 11, 11) left, positive and negative patches from non-occluded labelled pixels of one pair."""
    gl = standardise(to_gray(sample.left))
    gr = standardise(to_gray(sample.right))
    h, w = gl.shape
    mask = sample.visible_labelled("left")
    assert sample.disparity is not None and mask is not None
    ys, xs = np.nonzero(mask[HALF:h - HALF, HALF:w - HALF])
    ys, xs = ys + HALF, xs + HALF
    d = sample.disparity[ys, xs]
    pos_x = np.round(xs - d + rng.uniform(-1, 1, d.shape)).astype(int)
    sign = np.where(rng.random(d.shape) < 0.5, -1, 1)
    neg_x = np.round(xs - d + sign * rng.uniform(4, 10, d.shape)).astype(int)
    ok = (pos_x >= HALF) & (pos_x < w - HALF) & (neg_x >= HALF) & (neg_x < w - HALF)
    idx = rng.choice(np.flatnonzero(ok), size=min(n, int(ok.sum())), replace=False)
    off = np.arange(-HALF, HALF + 1)

    def cut(img: np.ndarray, cy: np.ndarray, cx: np.ndarray) -> np.ndarray:
        return img[cy[:, None, None] + off[None, :, None], cx[:, None, None] + off[None, None, :]][:, None]

    return cut(gl, ys[idx], xs[idx]), cut(gr, ys[idx], pos_x[idx]), cut(gr, ys[idx], neg_x[idx])


def patch_losses(net: MatchingCostNet, left: Tensor, pos: Tensor, neg: Tensor, margin: float, bce_weight: float,
                 hinge_weight: float) -> Tensor:
    """The loss of one batch of triplets for the network's head."""
    fl, fp, fn = (net.patch_features(x) for x in (left, pos, neg))
    if net.decision is None:
        return F.relu(margin + (fl * fn).sum(1) - (fl * fp).sum(1)).mean()
    sp = net.decision(fl[:, :, None, None], fp[:, :, None, None]).flatten()
    sn = net.decision(fl[:, :, None, None], fn[:, :, None, None]).flatten()
    bce = F.binary_cross_entropy(sp.clamp(1e-6, 1 - 1e-6), torch.ones_like(sp)) + \
        F.binary_cross_entropy(sn.clamp(1e-6, 1 - 1e-6), torch.zeros_like(sn))
    if not net.normalises_features:
        return bce
    fln, fpn, fnn = (F.normalize(f, dim=1) for f in (fl, fp, fn))
    hinge = F.relu(margin + (fln * fnn).sum(1) - (fln * fpn).sum(1)).mean()
    return bce_weight * bce + hinge_weight * hinge


def train_cost_net(cfg: TrainConfig, progress: bool = True) -> Path:
    """Train the preset's cost network on patches of synthetic pairs; writes ``<output>/last.pt`` (a WTA model)."""
    from ..data.synthetic import generate_pair

    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    preset = resolve_model(str(cfg.preset)) if not isinstance(cfg.preset, dict) else \
        Preset.from_dict({"name": cfg.name, **cfg.preset})
    spec_d = dict(preset.cost_network)
    weights = spec_d.pop("weights", None)
    spec = CostNetSpec.from_dict(spec_d)
    net = load_pretrained_mccnn(spec.kind) if weights == "pretrained" else MatchingCostNet(spec)
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    out_dir = Path(cfg.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = CSVLog(out_dir / "log.csv", ["iteration", "epoch", "lr", "loss", "seconds"])
    syn = synthetic_config(cfg, preset.max_disparity)
    t0, iteration = time.perf_counter(), 0
    per_pair = max(1, cfg.patches_per_batch // cfg.batch_size)
    for epoch in range(cfg.epochs):
        for b in range(cfg.data.train_samples // cfg.batch_size):
            parts = [sample_patch_triplets(generate_pair(cfg.data.seed * 7919 + iteration * cfg.batch_size + k, syn),
                                           per_pair, rng) for k in range(cfg.batch_size)]
            left, pos, neg = (torch.from_numpy(np.concatenate([p[i] for p in parts])) for i in range(3))
            loss = patch_losses(net, left, pos, neg, cfg.hinge_margin, cfg.bce_weight, cfg.hinge_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            iteration += 1
            log.write({"iteration": iteration, "epoch": epoch + 1, "lr": cfg.lr, "loss": float(loss.detach()),
                       "seconds": time.perf_counter() - t0})
        if progress:
            print(f"{cfg.name} epoch {epoch + 1}/{cfg.epochs}: loss {float(loss.detach()):.4f}", flush=True)
    out_preset = {**preset.to_dict(), "name": cfg.name, "method": "wta", "weights": None,
                  "cost_network": {**spec_d}}
    write_checkpoint(out_dir / "last.pt", out_preset, net.state_dict(), None,
                     {"stage": "cost_net", "iterations": iteration, "train_config": cfg.to_dict()})
    plot_curves(out_dir / "log.csv", out_dir / "curves.png", cfg.name)
    return out_dir / "last.pt"
