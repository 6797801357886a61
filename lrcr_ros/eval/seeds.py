"""How firm is the Table 1 ordering? Group the rows of evaluate's ``table1.json`` files by variant, step and
training seed, and tabulate each variant's spread over seeds (``scripts/seed_study.sh``).

    python -m lrcr_ros.eval.seeds out/seeds/motorcycle/table1.json [more table1.json ...] > seeds.md
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path

from ..checkpoint import read_checkpoint
from ..errors import InputError
from .evaluate import SGBM_MODEL, synthetic_split_changes
from ..presets import resolve_model

# the paper's order, with its names for the variants
VARIANT_LABELS = {"nonrecurrent": "non-recurrent", "wo_comp": "w/o comp", "wo_atten": "w/o atten", "full": "LRCR"}


@dataclass(frozen=True)
class RunInfo:
    """What a trained model is: its LRCR variant and the seed it was trained with."""

    variant: str
    seed: int


def run_info(model: str) -> RunInfo | None:
    """Variant and training seed of a preset or checkpoint (None for a model without trained LRCR weights)."""
    preset = resolve_model(model)
    if preset.method != "lrcr" or not preset.weights:
        return None
    meta = read_checkpoint(preset.weights_path()).get("meta", {})
    if "seed" not in meta:
        return None
    return RunInfo(str(preset.lrcr.get("variant", "full")), int(meta["seed"]))


def group_by_seed(rows: list[dict], infos: dict[str, RunInfo | None], metric: str
                  ) -> dict[tuple[str, int], dict[int, float]]:
    """``{(variant, step): {seed: value}}`` from table rows (a row without steps counts as step 1); rows of
    models that are not trained LRCRs (WTA, SGBM) are left out. Two rows of one variant, step and seed are an
    error: the study would average a run with itself."""
    groups: dict[tuple[str, int], dict[int, float]] = {}
    for row in rows:
        info = infos.get(row["model"])
        if info is None:
            continue
        key = (info.variant, 1 if row["step"] is None else int(row["step"]))
        if info.seed in groups.setdefault(key, {}):
            raise InputError(f"two rows for {VARIANT_LABELS.get(info.variant, info.variant)} step {key[1]} with "
                             f"seed {info.seed} (model {row['model']})")
        groups[key][info.seed] = float(row[metric])
    return groups


def _variant_order(variant: str) -> int:
    order = list(VARIANT_LABELS)
    return order.index(variant) if variant in order else len(order)


def seed_table(groups: dict[tuple[str, int], dict[int, float]], metric_name: str) -> str:
    """Markdown: one line per variant and step, the value of each seed, their mean and range."""
    seeds = sorted({s for per_seed in groups.values() for s in per_seed})
    lines = ["| method | step | " + " | ".join(f"seed {s}" for s in seeds) + f" | mean {metric_name} | range |",
             "|---|---|" + "---|" * len(seeds) + "---|---|"]
    for (variant, step) in sorted(groups, key=lambda k: (_variant_order(k[0]), k[1])):
        per_seed = groups[(variant, step)]
        values = list(per_seed.values())
        cells = [f"{per_seed[s]:.3f}" if s in per_seed else "" for s in seeds]
        lines.append(f"| {VARIANT_LABELS.get(variant, variant)} | t={step} | " + " | ".join(cells)
                     + f" | {statistics.fmean(values):.3f} | {max(values) - min(values):.3f} |")
    return "\n".join(lines)


def ordering_summary(groups: dict[tuple[str, int], dict[int, float]]) -> list[str]:
    """The paper's claims, seed by seed (lower is better): the full LRCR's last step against its first, and
    against each ablation's last step trained with the same seed."""
    last = {v: max(step for (other, step) in groups if other == v) for v, _ in groups}  # last step per variant
    if "full" not in last:
        return []
    full_last, full_first = groups[("full", last["full"])], groups.get(("full", 1), {})
    out = []
    paired = sorted(set(full_last) & set(full_first))
    wins = [s for s in paired if full_last[s] < full_first[s]]
    out.append(f"LRCR t={last['full']} below its t=1: {len(wins)} of {len(paired)} seeds "
               f"(mean change {statistics.fmean(full_last[s] - full_first[s] for s in paired):+.3f})"
               if paired else "LRCR: no seed with both steps")
    for variant in sorted((v for v in last if v != "full"), key=_variant_order):
        other = groups[(variant, last[variant])]
        paired = sorted(set(full_last) & set(other))
        if not paired:
            continue
        wins = [s for s in paired if full_last[s] < other[s]]
        diff = statistics.fmean(full_last[s] - other[s] for s in paired)
        out.append(f"LRCR t={last['full']} below {VARIANT_LABELS.get(variant, variant)} t={last[variant]}: "
                   f"{len(wins)} of {len(paired)} seeds (mean difference {diff:+.3f})")
    return out


def report(tables: list[Path], metric: str = "bad2") -> str:
    """The seed study's Markdown for ``table1.json`` files: one section per dataset, frame count and
    post-processing, the rows of every table of that kind merged (e.g. seeds evaluated in separate runs)."""
    names = {"bad2": ">2 px %", "epe": "EPE px"}
    infos: dict[str, RunInfo | None] = {}
    merged: dict[str, list[dict]] = {}
    for path in tables:
        if not path.is_file():
            raise InputError(f"no such table: {path} (written by python -m lrcr_ros evaluate --output)")
        data = json.loads(path.read_text())
        for row in data["rows"]:
            if row["model"] not in infos and row["model"] != SGBM_MODEL:
                infos[row["model"]] = run_info(row["model"])
        title = f"{data['dataset']} ({data['frames']} frame(s)), post-processing: {data['postprocess']}"
        extra = synthetic_split_changes(data.get("synthetic", {}))
        if extra:  # another synthetic split (evaluate --synthetic-set): a section of its own
            title += ", generator: " + ", ".join(f"{k}={v}" for k, v in extra.items())
        merged.setdefault(title, []).extend(data["rows"])
    sections = []
    for title, rows in merged.items():
        groups = group_by_seed(rows, infos, metric)
        sections.append("\n".join([f"#### {title}", "", seed_table(groups, names.get(metric, metric)), "",
                                   *[f"- {line}" for line in ordering_summary(groups)]]))
    return "\n\n".join(sections) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lrcr_ros.eval.seeds", description=__doc__.splitlines()[0])
    parser.add_argument("tables", nargs="+", type=Path, help="table1.json files written by evaluate")
    parser.add_argument("--metric", default="bad2", help="metric key of the rows (bad2, epe, bad1, ...)")
    args = parser.parse_args(argv)
    try:
        sys.stdout.write(report(args.tables, args.metric))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
