"""Evaluation figures: error against recurrent step per variant, and the paper's Figure 4 for one frame."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.formats import colorize_disparity


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_error_vs_step(series: dict[str, list[tuple[int, float, float]]], flat: dict[str, tuple[float, float]],
                       path: str | Path, title: str = "") -> None:
    """``series``: label -> [(step, bad2, epe)]; ``flat``: label -> (bad2, epe) drawn as horizontal lines."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for k, (ax, name) in enumerate(zip(axes, ("bad-2 (%)", "EPE (px)"))):
        for label, pts in series.items():
            steps = [p[0] for p in pts]
            ax.plot(steps, [p[1 + k] for p in pts], "-o", ms=4, label=label)
        for i, (label, vals) in enumerate(flat.items()):
            ax.axhline(vals[k], ls="--", lw=1, color=f"C{len(series) + i}", label=label)
        ax.set_xlabel("recurrent step t")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_steps_figure(left: np.ndarray, disparities: list[np.ndarray], attentions: list[np.ndarray],
                      gt: np.ndarray, valid: np.ndarray, max_disparity: float, path: str | Path,
                      title: str = "") -> None:
    """Figure 4 of the paper: left image; per step the disparity, the attention map and the true error map."""
    plt = _plt()
    n = len(disparities)
    fig, axes = plt.subplots(n + 1, 3, figsize=(11, 2.6 * (n + 1)))
    axes = np.atleast_2d(axes)
    axes[0, 0].imshow(left if left.ndim == 3 else left, cmap=None if left.ndim == 3 else "gray")
    axes[0, 0].set_title("left image")
    axes[0, 1].imshow(colorize_disparity(np.where(valid, gt, np.nan), max_disparity))
    axes[0, 1].set_title("ground truth")
    axes[0, 2].axis("off")
    for t, (d, a) in enumerate(zip(disparities, attentions), start=1):
        err = np.where(valid, np.abs(d - np.where(valid, gt, 0)), 0)
        bad2 = 100.0 * float((err[valid] > 2).mean()) if valid.any() else float("nan")
        axes[t, 0].imshow(colorize_disparity(d, max_disparity))
        axes[t, 0].set_title(f"t={t}: disparity (bad-2 {bad2:.1f} %)")
        axes[t, 1].imshow(a, cmap="magma", vmin=0, vmax=1)
        axes[t, 1].set_title(f"t={t}: attention (error map)")
        axes[t, 2].imshow(np.clip(err, 0, 5), cmap="inferno", vmin=0, vmax=5)
        axes[t, 2].set_title(f"t={t}: true |error| (0-5 px)")
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_accuracy_latency(points: list[tuple[str, float, float]], path: str | Path, title: str = "") -> None:
    """Each preset as a point: latency (s) against bad-2 (%)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, latency, bad2 in points:
        ax.scatter([latency], [bad2])
        ax.annotate(name, (latency, bad2), fontsize=8, xytext=(4, 4), textcoords="offset points")
    ax.set_xlabel("latency per 640x480 pair (s, this CPU)")
    ax.set_ylabel("Motorcycle bad-2 (%)")
    ax.grid(alpha=0.3)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
