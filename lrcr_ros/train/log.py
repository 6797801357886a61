"""A CSV log of training rows that survives resumes, and a plot of its curves."""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any


class CSVLog:
    """Append rows (dicts) to a CSV file; columns are fixed by the first row written to a new file."""

    def __init__(self, path: str | Path, columns: list[str]) -> None:
        self.path = Path(path)
        self.columns = columns
        if not self.path.exists():
            with self.path.open("w", newline="") as f:
                csv.writer(f).writerow(columns)

    def write(self, row: dict[str, Any]) -> None:
        with self.path.open("a", newline="") as f:
            csv.writer(f).writerow([_fmt(row.get(c, "")) for c in self.columns])

    def drop_after(self, iteration: int) -> None:
        """Remove the rows of iterations after ``iteration``: a run resumed from that state redoes them."""
        with self.path.open(newline="") as f:
            rows = list(csv.reader(f))
        k = self.columns.index("iteration")
        kept = rows[:1] + [r for r in rows[1:] if int(r[k]) <= iteration]
        if len(kept) != len(rows):
            with self.path.open("w", newline="") as f:
                csv.writer(f).writerows(kept)


def _fmt(v: Any) -> Any:
    return f"{v:.6g}" if isinstance(v, float) else v


def read_log(path: str | Path) -> list[dict[str, str]]:
    with Path(path).open() as f:
        return list(csv.DictReader(f))


def plot_curves(csv_path: str | Path, png_path: str | Path, title: str = "") -> None:
    """Training loss (per iteration) and validation figures (per evaluation: EPE, bad-2, real pairs' headline
    errors; a distilled tower's similarity error and winner agreement) against the iteration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_log(csv_path)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for key, ax, label in (("loss", axes[0], "train loss"),):
        pts = [(int(r["iteration"]), float(r[key])) for r in rows if r.get(key) not in ("", None)]
        if pts:
            ax.plot(*zip(*pts), lw=0.8, label=label)
        ax.set_xlabel("iteration")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for key, style in (("val_epe", "-o"), ("val_bad2", "-s"), ("real_bad2", "-^"), ("real_epe", "-v"),
                       ("pairs_geo", "-D"), ("val_geo", "-o"), ("val_geo_steps0", "--"),
                       ("val_similarity_mse", "-o"), ("val_winner_agreement", "-s")):
        pts = [(int(r["iteration"]), float(r[key])) for r in rows
               if r.get(key) not in ("", None) and not math.isnan(float(r[key]))]
        if pts:
            axes[1].plot(*zip(*pts), style, ms=3, label=key)
    axes[1].set_xlabel("iteration")
    axes[1].set_ylabel("validation (EPE px / error % / ...)")
    axes[1].grid(alpha=0.3)
    if axes[1].get_legend_handles_labels()[0]:
        axes[1].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
