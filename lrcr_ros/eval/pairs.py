"""``evaluate --dataset pairs --root DIR``: each domain's headline metric on a folder of real pairs, every pair
at its own disparity range, StereoSGBM at the same range in the same run.

Headline metrics (all pixels with ground truth, holes counted as errors): KITTI D1-all (error > 3 px and > 5 %
of the true disparity), Middlebury bad-2, ETH3D bad-1, Scene Flow bad-1 (and EPE beside it), unknown domains
bad-2. A domain's figure is the mean over its pairs; a model's summary is the geometric mean over domains, and
its ratio to SGBM's.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..data.pairs import PairFolder
from ..errors import InputError
from .metrics import bad_pixel_rate, d1_all, epe
from .sgbm import sgbm_disparity

HEADLINE = {"kitti": "D1-all", "middlebury": "bad-2", "eth3d": "bad-1", "sceneflow": "bad-1", "unknown": "bad-2"}
SGBM_ROW = "sgbm"


def headline_error(domain: str, pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> float:
    """The domain's headline error (percent) of one prediction over ``valid``."""
    metric = HEADLINE.get(domain, "bad-2")
    if metric == "D1-all":
        return d1_all(pred, gt, valid)
    return bad_pixel_rate(pred, gt, valid, 1.0 if metric == "bad-1" else 2.0)


def geometric_mean(values: list[float]) -> float:
    """Geometric mean of positive figures (a zero is floored at 0.01 so one perfect domain does not zero it)."""
    vals = [max(0.01, v) for v in values if math.isfinite(v)]
    return float(math.exp(sum(math.log(v) for v in vals) / len(vals))) if vals else float("nan")


@dataclass
class PairsRow:
    """One model (or SGBM) over the pairs: per-pair headline errors, EPEs and times."""

    name: str
    errors: dict[str, float] = field(default_factory=dict)
    epes: dict[str, float] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)

    def record(self, pair: str, domain: str, pred: np.ndarray, gt: np.ndarray, valid: np.ndarray,
               seconds: float) -> None:
        """Score one prediction of ``pair``: its domain's headline error, its EPE and its time."""
        self.errors[pair] = headline_error(domain, pred, gt, valid)
        self.epes[pair] = epe(pred, gt, valid)
        self.seconds[pair] = round(seconds, 3)

    def domain_errors(self, domains: dict[str, str]) -> dict[str, float]:
        """Each domain's headline error: the mean over its pairs (``domains``: pair -> domain), by domain name."""
        out: dict[str, list[float]] = {}
        for pair, err in self.errors.items():
            out.setdefault(domains[pair], []).append(err)
        return {d: float(np.mean(v)) for d, v in sorted(out.items())}

    def domain_geometric_mean(self, domains: dict[str, str]) -> float:
        """The row's summary figure: the geometric mean over domains of :meth:`domain_errors`."""
        return geometric_mean(list(self.domain_errors(domains).values()))

    def domain_epe(self, domains: dict[str, str], domain: str) -> float:
        vals = [e for p, e in self.epes.items() if domains[p] == domain]
        return float(np.mean(vals)) if vals else float("nan")


def model_rows(models: list[str], steps_zero: bool) -> list[tuple[str, str, int | None, bool]]:
    """(row name, model, steps, takes any range) for each model, and each learned one again at ``--steps 0``
    when asked. A model of a fixed range (the paper presets, full-resolution LRCRs) runs at its own range."""
    from ..presets import resolve_model

    rows: list[tuple[str, str, int | None, bool]] = []
    for m in models:
        preset = resolve_model(m)
        rows.append((m, m, None, preset.any_range))
        if steps_zero and preset.method == "lrcr":
            rows.append((f"{m} --steps 0", m, 0, preset.any_range))
    return rows


def evaluate_pairs(folder: PairFolder, models: list[str], steps_zero: bool = True, device: str = "cpu",
                   progress: bool = True, precision: str = "auto"
                   ) -> tuple[list[PairsRow], dict[str, str], dict[str, int]]:
    """Every row on every pair of ``folder``; returns the rows, each pair's domain and its range (models of a
    fixed range run at theirs, and a pair as wide as that range is an error). ``precision``: see
    :meth:`StereoPipeline.set_precision`."""
    from ..pipeline import StereoPipeline

    specs = model_rows(models, steps_zero)
    rows = [PairsRow(SGBM_ROW)] + [PairsRow(name) for name, *_ in specs]
    domains = folder.domains()
    ranges: dict[str, int] = {}
    for i in range(len(folder)):
        sample = folder[i]
        name, rng = sample.name, int(sample.max_disparity or 64)
        domain = domains[name]
        ranges[name] = rng
        gt, valid = sample.disparity, sample.valid
        t = time.perf_counter()
        pred = sgbm_disparity(sample.left, sample.right, rng)
        rows[0].record(name, domain, pred, gt, valid, time.perf_counter() - t)
        for row, (_, model, steps, any_range) in zip(rows[1:], specs):
            pipe = StereoPipeline.from_model(model, device=device, max_disparity=rng if any_range else None,
                                             steps=steps, precision=precision)
            result = pipe(sample.left, sample.right, right_view=False)
            row.record(name, domain, result.disparity, gt, valid, result.timings["total"] / 1000.0)
        if progress:
            print(f"{name} ({domain}, range {rng}): " + ", ".join(
                f"{r.name} {r.errors[name]:.2f}" for r in rows), flush=True)
    return rows, domains, ranges


def summary(rows: list[PairsRow], domains: dict[str, str]) -> dict:
    """Per row: each domain's headline error, Scene Flow EPE, the geometric mean and its ratio to SGBM's."""
    sgbm = rows[0].domain_errors(domains)
    sgbm_geo = rows[0].domain_geometric_mean(domains)
    out = {}
    for row in rows:
        per = row.domain_errors(domains)
        geo = row.domain_geometric_mean(domains)
        out[row.name] = {"domains": per, "geometric_mean": geo, "ratio_to_sgbm": geo / sgbm_geo,
                         "worse_than_sgbm": sorted(d for d in per if per[d] > sgbm[d]),
                         "sceneflow_epe": row.domain_epe(domains, "sceneflow"),
                         "mean_seconds": float(np.mean(list(row.seconds.values())))}
    return out


def markdown(rows: list[PairsRow], domains: dict[str, str], ranges: dict[str, int], root: str) -> str:
    """The per-domain table, then every pair."""
    summ = summary(rows, domains)
    doms = sorted(set(domains.values()))
    head = " | ".join(f"{d} {HEADLINE.get(d, 'bad-2')} (%)" for d in doms)
    lines = [f"# Real pairs: {root} ({len(domains)} pairs)", "",
             "Each pair at its own range; all pixels with ground truth, holes counted; a domain's figure is the "
             "mean over its pairs; geo: geometric mean over domains.", "",
             f"| model | {head} | Scene Flow EPE | geo | x SGBM | s / pair |",
             "|---|" + "---|" * (len(doms) + 4)]
    for row in rows:
        s = summ[row.name]
        cells = " | ".join(f"{s['domains'].get(d, float('nan')):.2f}" for d in doms)
        lines.append(f"| {row.name} | {cells} | {s['sceneflow_epe']:.2f} | {s['geometric_mean']:.2f} | "
                     f"{s['ratio_to_sgbm']:.3f} | {s['mean_seconds']:.2f} |")
    lines += ["", "| pair | domain | range | " + " | ".join(r.name for r in rows) + " |",
              "|---|---|---|" + "---|" * len(rows)]
    for pair in domains:
        lines.append(f"| {pair} | {domains[pair]} | {ranges[pair]} | "
                     + " | ".join(f"{r.errors[pair]:.2f}" for r in rows) + " |")
    return "\n".join(lines) + "\n"


def run_pairs(root: str | None, models: list[str], output: Path, steps_zero: bool = True, device: str = "cpu",
              names: list[str] | None = None, precision: str = "auto") -> dict:
    """Evaluate, write ``pairs.md`` and ``pairs.json`` into ``output``, print the table; return the JSON."""
    if not root:
        raise InputError("--dataset pairs needs --root DIR (a folder of NAME/left.png, right.png, disp_left.npy)")
    folder = PairFolder(root, names)
    rows, domains, ranges = evaluate_pairs(folder, models or ["default", "fast"], steps_zero, device,
                                           precision=precision)
    output.mkdir(parents=True, exist_ok=True)
    md = markdown(rows, domains, ranges, root)
    data = {"root": str(root), "precision": precision,
            "pairs": {p: {"domain": domains[p], "range": ranges[p]} for p in domains},
            "headline": HEADLINE, "summary": summary(rows, domains),
            "rows": {r.name: {"errors": r.errors, "epe": r.epes, "seconds": r.seconds} for r in rows}}
    (output / "pairs.md").write_text(md)
    (output / "pairs.json").write_text(json.dumps(data, indent=2))
    print(md)
    return data
