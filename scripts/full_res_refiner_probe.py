"""Would a learned residual refinement at the input resolution, after `default`'s output, lower bad-1?

`default` works at 3/4 of the input and loses bad-1 (ETH3D's and Scene Flow's headline) to StereoSGBM on
Motorcycle. This probe trains, in the manner of StereoNet's refinement, a small CNN of dilated 3x3 convolutions
(dilations 1, 2, 4, 8, 1 with residual connections, ``--channels`` wide) that adds ``2 tanh(.)`` px to
`default`'s final left disparity, from: the standardised left image, the photometric error against the right
image warped by the disparity, the left-right difference, whether the partner lies inside the right image, the
disparity less its 9x9 mean, the 3x3 disparity range, and the ZNCC costs (7x7 windows) at -2..2 px around the
disparity (lrcr_ros/model/full_res_step.py). Its last convolution starts at zero, so iteration 0 is `default`.

Trained on 96x96 crops of the twelve pairs that train `default`'s LRCR (its config's ``data.real_pairs``),
batches of 8, Adam 1e-3, gradient clip 5; scored every 250 iterations on the five validation pairs (the
geometric mean over domains of the headline errors at full resolution) and on Motorcycle (held out: bad-2,
bad-1, EPE; it chooses nothing). Variants:

* ``plain``: crops drawn pair by pair, the loss ``min(|e|, 3)`` over the batch's labelled pixels;
* ``soft``: the same crops, the loss a soft bad-1 ``sigmoid((|e| - 1) / 0.25) + 0.1 min(|e|, 3)``;
* ``balanced``: ``soft`` with the domain drawn first and the loss averaged crop by crop;
* ``edges``: ``soft`` with the residual applied only where the 3x3 disparity range exceeds 1 px (the edge
  median's pixels).

    .venv/bin/python scripts/full_res_refiner_probe.py --variant soft [--iterations 1500] [--cache DIR]

(``--root``, ``--config``, ``--crop`` and ``--report-every`` are for other pair folders and the tests.)
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
import yaml
from torch import nn

from lrcr_ros.data.datasets import Motorcycle
from lrcr_ros.data.pairs import PairFolder
from lrcr_ros.eval.metrics import bad_pixel_rate, epe
from lrcr_ros.eval.pairs import PairsRow, headline_error
from lrcr_ros.model.full_res_step import sample_along_rows, zncc_costs
from lrcr_ros.pipeline import StereoPipeline, to_gray

VARIANTS = ("plain", "soft", "balanced", "edges")
EDGE_CHANNEL = 5  # the 3x3 disparity range / 4 among the inputs


def default_outputs(root: str, cache: Path) -> dict[str, dict]:
    """`default`'s final disparities (both views) on every pair of ``root`` and on Motorcycle, cached."""
    folder = PairFolder(root)
    domains = folder.domains()
    samples = [(folder[i], domains[folder[i].name]) for i in range(len(folder))] + [(Motorcycle()[0], "motorcycle")]
    out = {}
    for sample, domain in samples:
        path = cache / f"{sample.name}.npz"
        if not path.exists():
            rng = None if domain == "motorcycle" else int(sample.max_disparity or 64)
            result = StereoPipeline.from_model("default", max_disparity=rng)(sample.left, sample.right)
            np.savez_compressed(path, d=result.disparity, dr=result.disparity_right, gl=to_gray(sample.left),
                                gr=to_gray(sample.right), gt=np.nan_to_num(sample.disparity), v=sample.valid,
                                domain=domain)
        z = np.load(path)
        out[sample.name] = {k: z[k] for k in z.files}
    return out


def refiner_inputs(z: dict) -> tuple[np.ndarray, np.ndarray]:
    """(11, H, W) inputs and the (H, W) disparity they refine (holes as 0)."""
    d = np.nan_to_num(z["d"]).astype(np.float32)
    dr = np.nan_to_num(z["dr"]).astype(np.float32)
    gl, gr = z["gl"].astype(np.float32), z["gr"].astype(np.float32)
    mean, std = gl.mean(), max(float(gl.std()), 1e-3)
    il, ir = (gl - mean) / std, (gr - mean) / std
    xs = np.arange(d.shape[1], dtype=np.float32)[None] - d  # where each left pixel's match lies in the right view
    warped, partner = sample_along_rows(ir, -d), sample_along_rows(dr, -d)
    spread = cv2.dilate(d, np.ones((3, 3))) - cv2.erode(d, np.ones((3, 3)))
    maps = [il, np.clip(np.abs(il - warped), 0, 3), np.clip(partner - d, -8, 8) / 4, (xs >= 0).astype(np.float32),
            np.clip(d - cv2.blur(d, (9, 9)), -8, 8) / 4, np.clip(spread / 4, 0, 2)]
    costs = np.nan_to_num(zncc_costs(gl, gr, d, np.arange(-2, 3, dtype=np.float32), 3, "left"), nan=2.0)
    return np.concatenate([np.stack(maps), costs]).astype(np.float32), d


class Refiner(nn.Module):
    """Dilated residual 3x3 convolutions -> a residual of at most 2 px (zero at initialisation)."""

    def __init__(self, channels: int, edges_only: bool) -> None:
        super().__init__()
        self.inp = nn.Conv2d(11, channels, 3, padding=1)
        self.body = nn.ModuleList([nn.Conv2d(channels, channels, 3, padding=r, dilation=r) for r in (1, 2, 4, 8, 1)])
        self.out = nn.Conv2d(channels, 1, 3, padding=1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)
        self.edges_only = edges_only

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        x = F.leaky_relu(self.inp(f), 0.1)
        for conv in self.body:
            x = x + F.leaky_relu(conv(x), 0.1)
        r = 2.0 * torch.tanh(self.out(x))[:, 0]
        return r * (f[:, EDGE_CHANNEL] > 0.25).float() if self.edges_only else r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default="../shared/realdev")
    ap.add_argument("--config", default="config/train/default_fine.yaml", help="names the training pairs")
    ap.add_argument("--variant", choices=VARIANTS, default="soft")
    ap.add_argument("--channels", type=int, default=16)
    ap.add_argument("--iterations", type=int, default=1500)
    ap.add_argument("--crop", type=int, default=96, help="training crops, pixels a side")
    ap.add_argument("--report-every", type=int, default=250, help="iterations between scores")
    ap.add_argument("--cache", default="/tmp/full_res_refiner",
                    help="default's outputs, one file per pair name (use one folder per --root)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    cfg = yaml.safe_load(open(args.config))
    train, val = cfg["data"]["real_pairs"]["names"], cfg["validation_pairs"]["names"]
    data = {}
    for name, z in default_outputs(args.root, cache).items():
        f, d = refiner_inputs(z)
        data[name] = {"f": torch.from_numpy(f), "d": torch.from_numpy(d), "domain": str(z["domain"]),
                      "gt": torch.from_numpy(z["gt"].astype(np.float32)), "v": torch.from_numpy(z["v"])}
    net = Refiner(args.channels, args.variant == "edges")
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    crop, batch_size = args.crop, 8

    def batch() -> tuple[torch.Tensor, ...]:
        parts = []
        for _ in range(batch_size):
            names = train
            if args.variant == "balanced":
                domain = ["kitti", "middlebury", "sceneflow"][rng.integers(3)]
                names = [n for n in train if data[n]["domain"] == domain]
            t = data[names[rng.integers(len(names))]]
            h, w = t["d"].shape
            y, x = rng.integers(0, h - crop + 1), rng.integers(0, w - crop + 1)
            parts.append([t["f"][:, y:y + crop, x:x + crop]] + [t[k][y:y + crop, x:x + crop] for k in ("d", "gt", "v")])
        return tuple(torch.stack(p) for p in zip(*parts))

    @torch.no_grad()
    def score(names: list[str]) -> dict[str, object]:
        out: dict[str, object] = {}
        for n in names:
            t = data[n]
            pred = (t["d"] + net(t["f"][None])[0]).numpy()
            gt, v = t["gt"].numpy(), t["v"].numpy()
            out[n] = ((bad_pixel_rate(pred, gt, v, 2.0), bad_pixel_rate(pred, gt, v, 1.0), epe(pred, gt, v))
                      if t["domain"] == "motorcycle" else headline_error(t["domain"], pred, gt, v))
        return out

    domains = {n: t["domain"] for n, t in data.items()}

    def geo(errors: dict[str, object]) -> float:
        return PairsRow("refined", errors=errors).domain_geometric_mean(domains)  # type: ignore[arg-type]

    def report(it: int, seconds: float) -> None:
        ev, (b2, b1, ep) = score(val), score(["motorcycle"])["motorcycle"]  # type: ignore[misc]
        rows = ", ".join(f"{k} {v:.2f}" for k, v in ev.items())
        print(f"iteration {it} ({seconds:.0f} s): validation {geo(ev):.3f} ({rows}); "
              f"Motorcycle bad-2 {b2:.2f} bad-1 {b1:.2f} EPE {ep:.3f}", flush=True)

    report(0, 0.0)
    t0 = time.time()
    for it in range(1, args.iterations + 1):
        f, d, gt, v = batch()
        e = (d + net(f) - gt).abs()
        per_pixel = torch.clamp(e, max=3.0)
        if args.variant != "plain":
            per_pixel = torch.sigmoid((e - 1.0) / 0.25) + 0.1 * per_pixel
        per_pixel = torch.where(v, per_pixel, torch.zeros_like(per_pixel))
        if args.variant == "balanced":
            loss = (per_pixel.sum((1, 2)) / v.sum((1, 2)).clamp(min=1)).mean()
        else:
            loss = per_pixel.sum() / v.sum().clamp(min=1)
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), 5.0)
        opt.step()
        if it % args.report_every == 0:
            report(it, time.time() - t0)
    train_after = score(train)
    net.out.weight.data.zero_()
    net.out.bias.data.zero_()
    print(f"training pairs: {geo(score(train)):.3f} before, {geo(train_after):.3f} after")


if __name__ == "__main__":
    main()
