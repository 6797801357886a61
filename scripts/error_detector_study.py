"""Would a learned error detector, used as a refill mask after default's LRCR, buy what a perfect one would?

Every pair of a pair folder (default ../shared/realdev) goes through ``default`` and its LRCR at the pair's own
range (working resolution). Three refill masks, each refilled by default's fill (background side, then the
image-guided weighted median), are scored per pair and as the geometric mean over domains of the headline
errors (working resolution, input pixels), on all pairs, the five validation pairs and the twelve training pairs:

* the oracle: the pixels whose error exceeds K working px (the ground truth says which): an upper bound;
* a detector trained here on the twelve training pairs (its config's ``data.real_pairs``): a small CNN of
  dilated convolutions (a reach of 31 px, in the manner of CCNN) over the refined disparity less its 9x9 mean,
  the left-right difference, the costs around the estimate, the image, the photometric error and the
  partner-inside mask, trained by binary cross-entropy against "off by more than 2 working px"; its mask is
  ``p > tau``; also a confidence-weighted median (sources weighted by ``(1 - p)^2``, flagged pixels not sources);
* the LRCR's own error map (``A > tau``).

Also each map's AUC as a detector of those errors (the mean over pairs).

    .venv/bin/python scripts/error_detector_study.py [--root DIR] [--iterations N] [--threads N]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import torch.nn.functional as F
import yaml
from torch import Tensor, nn

from lrcr_ros.eval.pairs import geometric_mean
from lrcr_ros.model.fine_lrcr import costs_at, difference_channels, induced_disparity, partner_columns
from lrcr_ros.model.postprocess import PostProcessConfig, refill
from lrcr_ros.model.weighted_median import spatial_penalty
from lrcr_ros.model.stereo_model import load_stereo_model
from lrcr_ros.model.warp import sample_rows
from lrcr_ros.presets import resolve_model
from lrcr_ros.train.fine_trainer import RefinementPair, capture_pairs, folder_samples
from lrcr_ros.train.lrcr_trainer import pair_folder

ERROR_PX = 2.0  # the detector's target: off by more than this many working px


def detector_inputs(p: RefinementPair, d_l: Tensor, d_r: Tensor) -> Tensor:
    """The left view's detector inputs at the working resolution (11 channels)."""
    rel = ((d_l - F.avg_pool2d(d_l, 9, 1, 4, count_include_pad=False)) / 4).clamp(-2, 2)
    cols = partner_columns(d_l, "left")
    photometric = 4 * (p.left.image - sample_rows(p.right.image, cols)).abs()
    inside = ((cols >= 0) & (cols <= d_l.shape[-1] - 1)).float()
    return torch.cat([rel, rel.abs(), difference_channels(d_l - induced_disparity(d_l, d_r, "left")),
                      costs_at(p.left.window, d_l - p.left.centre, 2) / 10, p.left.image, photometric, inside], 1)


def detector(channels_in: int, c: int = 16) -> nn.Module:
    """3x3 convolutions of dilation 1, 2, 4, 8 and a 1x1 logit."""
    layers: list[nn.Module] = []
    for k, dilation in enumerate((1, 2, 4, 8)):
        layers += [nn.Conv2d(channels_in if k == 0 else c, c, 3, padding=dilation, dilation=dilation), nn.ReLU()]
    return nn.Sequential(*layers, nn.Conv2d(c, 1, 1))


def train_detector(inputs: list[Tensor], targets: list[Tensor], valid: list[Tensor], iterations: int,
                   crop: int = 96, batch: int = 4) -> nn.Module:
    """Adam on random crops of the training pairs, binary cross-entropy over the labelled pixels."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = detector(inputs[0].shape[1])
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    t0 = time.time()
    for it in range(iterations):
        loss = torch.zeros(())
        for _ in range(batch):
            i = int(rng.integers(len(inputs)))
            h, w = inputs[i].shape[-2:]
            y0, x0 = int(rng.integers(0, h - crop)), int(rng.integers(0, w - crop))
            window = (..., slice(y0, y0 + crop), slice(x0, x0 + crop))
            m = valid[i][window]
            bce = F.binary_cross_entropy_with_logits(net(inputs[i][window]), targets[i][window], reduction="none")
            loss = loss + (bce * m).sum() / m.sum().clamp(min=1.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if it % 500 == 0:
            print(f"  detector iteration {it}: loss {float(loss.detach()) / batch:.3f} ({time.time() - t0:.0f} s)", flush=True)
    return net.eval()


def confidence_median(disp: np.ndarray, prob: np.ndarray, guide: np.ndarray, tau: float, cfg: PostProcessConfig,
                      chunk: int = 4096) -> np.ndarray:
    """Each pixel with ``prob > tau`` takes the weighted median of its window, weights those of the fill times
    ``(1 - prob)^2`` of each source (flagged pixels are no source); pixels without a source keep their value."""
    h, w = disp.shape
    out = disp.copy()
    ys, xs = np.nonzero(prob > tau)
    r = cfg.fill_radius
    dy, dx = (a.ravel() for a in np.mgrid[-r: r + 1, -r: r + 1])
    spatial = spatial_penalty(r, cfg.fill_sigma_space)
    conf = np.where(prob > tau, 0.0, (1 - prob) ** 2).astype(np.float32)
    for i in range(0, len(ys), chunk):
        y, x = ys[i: i + chunk, None], xs[i: i + chunk, None]
        yy, xx = np.clip(y + dy, 0, h - 1), np.clip(x + dx, 0, w - 1)
        weights = np.exp(-np.abs(guide[yy, xx] - guide[y, x]) / cfg.fill_sigma_intensity - spatial) * conf[yy, xx]
        values, order = torch.sort(torch.from_numpy(disp[yy, xx]), dim=1)
        cum = torch.cumsum(torch.gather(torch.from_numpy(weights.astype(np.float32)), 1, order), dim=1)
        pick = (cum < cum[:, -1:] / 2).sum(dim=1, keepdim=True).clamp(max=values.shape[1] - 1)
        has_source = (cum[:, -1] > 1e-6).numpy()
        picked = torch.gather(values, 1, pick)[:, 0].numpy()
        out[ys[i: i + chunk][has_source], xs[i: i + chunk][has_source]] = picked[has_source]
    return out


def auc(score: np.ndarray, label: np.ndarray) -> float:
    """Area under the ROC curve of ``score`` for the boolean ``label`` (rank statistic)."""
    order = np.argsort(score, kind="stable")
    ranks = np.empty(len(score))
    ranks[order] = np.arange(1, len(score) + 1)
    n1 = int(label.sum())
    return float((ranks[label].sum() - n1 * (n1 + 1) / 2) / (n1 * (len(label) - n1)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="../shared/realdev")
    ap.add_argument("--config", default="config/train/default_fine.yaml", help="names the training pairs")
    ap.add_argument("--iterations", type=int, default=1500)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    train_names = set(yaml.safe_load(open(args.config))["data"]["real_pairs"]["names"])
    preset = resolve_model("default")
    chain = load_stereo_model(preset)
    fill = PostProcessConfig.from_dict(preset.postprocess)
    pairs = capture_pairs(chain, folder_samples(pair_folder({"root": args.root})))
    with torch.no_grad():
        outs = [chain.fine.eval()(p.left, p.right)[-1] for p in pairs]
        inputs = [detector_inputs(p, o[0], o[1]) for p, o in zip(pairs, outs)]
    targets = [((o[0] - p.gt).abs() > ERROR_PX).float() for p, o in zip(pairs, outs)]
    train = [i for i, p in enumerate(pairs) if p.name in train_names]
    net = train_detector([inputs[i] for i in train], [targets[i] for i in train],
                         [pairs[i].valid.float() for i in train], args.iterations)
    rows: dict[str, tuple[str, dict[str, float]]] = {}
    for i, (p, o) in enumerate(zip(pairs, outs)):
        with torch.no_grad():
            prob = torch.sigmoid(net(inputs[i]))
        guide = p.left.image[0, 0].numpy()
        valid = p.valid[0, 0].numpy()
        err = (o[0] - p.gt).abs()
        wrong = targets[i][0, 0].numpy()[valid] > 0
        r = {"LRCR": p.headline(o[0]), "AUC": auc(prob[0, 0].numpy()[valid], wrong),
             "AUC of the LRCR's map": auc(o[2][0, 0].numpy()[valid], wrong)}
        for k in (1, 2, 4, 8):
            r[f"oracle > {k}"] = p.headline(refill(o[0], (err > k) & p.valid, "left", guide, fill))
        for tau in (0.5, 0.7, 0.9):
            r[f"detector > {tau}"] = p.headline(refill(o[0], prob > tau, "left", guide, fill))
        for tau in (0.5, 0.7):
            weighted = confidence_median(o[0][0, 0].numpy(), prob[0, 0].numpy(), guide, tau, fill)
            r[f"weighted, detector > {tau}"] = p.headline(torch.from_numpy(weighted)[None, None])
        for tau in (0.5, 0.7):
            r[f"LRCR map > {tau}"] = p.headline(refill(o[0], o[2] > tau, "left", guide, fill))
        rows[p.name] = (p.domain, r)
        print(f"  {p.name}: " + ", ".join(f"{k} {v:.3f}" for k, v in r.items()), flush=True)
    keys = list(next(iter(rows.values()))[1])
    print("\n| pairs | " + " | ".join(keys) + " |\n" + "|---" * (len(keys) + 1) + "|")
    for subset, names in (("all", set(rows)), ("validation (5)", set(rows) - train_names),
                          ("training (12)", train_names & set(rows))):
        cells = []
        for k in keys:
            if k.startswith("AUC"):
                cells.append(f"{np.mean([rows[n][1][k] for n in names]):.3f}")
                continue
            by_domain: dict[str, list[float]] = {}
            for n in names:
                by_domain.setdefault(rows[n][0], []).append(rows[n][1][k])
            cells.append(f"{geometric_mean([float(np.mean(v)) for v in by_domain.values()]):.3f}")
        print(f"| {subset} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
