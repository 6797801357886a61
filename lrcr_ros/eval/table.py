"""Rows of the paper's Table 1 and their Markdown rendering."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class TableRow:
    """One method of the table: a label, the model (preset or checkpoint) and whether it has recurrent steps."""

    label: str
    model: str
    recurrent: bool = False


# The paper's rows (WTA, non-recurrent, w/o comp, w/o atten, LRCR) on our cost volumes, plus the WTA on the
# aggregated volume that the learned models start from. StereoSGBM is added by evaluate itself.
PAPER_ROWS: tuple[TableRow, ...] = (
    TableRow("WTA (MC-CNN fast, raw volume)", "mccnn_wta"),
    TableRow("WTA (MC-CNN fast + CBCA + SGM, the LRCR's input)", "mccnn_sgm"),
    TableRow("non-recurrent", "lrcr_nonrecurrent"),
    TableRow("w/o comp", "lrcr_wo_comp", recurrent=True),
    TableRow("w/o atten", "lrcr_wo_atten", recurrent=True),
    TableRow("LRCR", "lrcr_full", recurrent=True),
)


@dataclass
class ResultRow:
    label: str
    model: str
    step: int | None
    metrics: dict[str, float]
    ms: float | None = None
    extra: dict = field(default_factory=dict)


SPLIT_COLUMNS = (("inconsistent", "L-R inconsistent px %"), ("bad_inconsistent", ">2 px there %"),
                 ("bad_consistent", ">2 px elsewhere %"))


def markdown_table(rows: list[ResultRow], d1: bool, mask: str) -> str:
    """The Table 1 layout: one line per method and step; columns >1/2/3/5 px and EPE (and D1), and where the
    rows carry a consistency split (``extra``), the share of pixels failing the left-right check and the >2 px
    errors inside and outside them (percentages of all evaluated pixels)."""
    cols = ["bad1", "bad2", "bad3", "bad5", "epe"] + (["d1"] if d1 else [])
    heads = [">1 px %", ">2 px %", ">3 px %", ">5 px %", "EPE px"] + (["D1 %"] if d1 else [])
    split = any(r.extra for r in rows)
    if split:
        heads += [h for _, h in SPLIT_COLUMNS]
    lines = [f"Mask: {mask}.", "",
             "| method | step | " + " | ".join(heads) + " | time / frame |",
             "|---|---|" + "---|" * len(heads) + "---|"]
    for r in rows:
        vals = [f"{r.metrics[c]:.2f}" if c in r.metrics else "" for c in cols]
        if split:
            vals += [f"{r.extra[c]:.2f}" if c in r.extra else "" for c, _ in SPLIT_COLUMNS]
        step = "" if r.step is None else f"t={r.step}"
        ms = "" if r.ms is None else f"{r.ms / 1000:.2f} s"
        lines.append(f"| {r.label} | {step} | {' | '.join(vals)} | {ms} |")
    return "\n".join(lines) + "\n"
