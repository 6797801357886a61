"""``evaluate``: the paper's Table 1 (WTA, non-recurrent, w/o comp, w/o atten, LRCR at t = 1..5, and
StereoSGBM) on a dataset, with Markdown / JSON output and figures."""
from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..data.sample import StereoSample
from ..errors import InputError
from ..model.precision import add_precision_argument
from ..settings import apply_settings
from .metrics import consistency_split, pooled_metrics
from .sgbm import sgbm_disparity
from .table import PAPER_ROWS, ResultRow, TableRow, markdown_table

SYNTHETIC_TEST_SEED = 1_000_000_000  # the synthetic test split: never among the training seeds
DATASETS = ("motorcycle", "synthetic", "kitti2015", "middlebury2014", "sceneflow", "pairs")
POSTPROCESS_MODES = ("preset", "none")
SGBM_MODEL = "sgbm"  # the model name of the StereoSGBM reference row in table1.json
FALLBACK_MAX_DISPARITY = 64  # the range of frames that have none of their own (SGBM, figures)
# switched off by --postprocess none (the parabola sub-pixel read-out stays: it is part of the read-out)
POSTPROCESS_OFF = {"lr_check": False, "median": False, "bilateral": False, "weighted_median": False}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", default="motorcycle", choices=DATASETS,
                   help="evaluation set (motorcycle: the Middlebury pair in scikit-image)")
    p.add_argument("--root", help="dataset folder (kitti2015, middlebury2014, sceneflow, pairs: NAME/left.png, "
                                  "right.png, disp_left.npy or .pfm, index.json for the domains)")
    p.add_argument("--pairs", nargs="+", metavar="NAME", help="--dataset pairs: evaluate these pairs only")
    p.add_argument("--no-steps-zero", dest="steps_zero", action="store_false",
                   help="--dataset pairs: leave out the --steps 0 row of each learned model")
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    add_precision_argument(p)
    p.add_argument("--frames", type=int, help="evaluate the first N frames only")
    p.add_argument("--synthetic-size", default="240x320", help="HxW of synthetic test pairs")
    p.add_argument("--synthetic-set", dest="synthetic_settings", action="append", default=[], metavar="KEY=VALUE",
                   help="a generator setting of the synthetic test pairs (lrcr_ros/data/synthetic.py, e.g. "
                        "photo_texture_fraction=1.0: photographs as the only textures, as the shipped stage 2 "
                        "trains on); repeatable; the seeds stay the held-out test seeds")
    p.add_argument("--rows", nargs="*", help="subset of the paper's rows by model name (default: all of them; "
                                             "--rows with no names: none, e.g. to evaluate only --model rows)")
    p.add_argument("--model", dest="models", action="append", default=[], metavar="MODEL",
                   help="also evaluate this preset or checkpoint (a preset name, preset YAML or .pt, e.g. a "
                        "training run's last.pt) as a row of its own, at every step if it has steps; repeatable")
    p.add_argument("--steps", type=int, default=5, help="recurrent steps for the recurrent rows (each also gets "
                                                         "a t=0 row: the refinement skipped; 0: that row only)")
    p.add_argument("--mask", choices=("all", "noc"), default="all",
                   help="all: every pixel with ground truth; noc: non-occluded ones (where the set has them)")
    p.add_argument("--postprocess", choices=POSTPROCESS_MODES, default="preset",
                   help="preset: every row with its preset's post-processing (left-right check and fill, filters); "
                        "none: the read-out alone (winner + parabola sub-pixel), as in the paper, plus where the "
                        "errors are (pixels that fail the left-right check or not)")
    p.add_argument("--benchmark", help="benchmark.json to join latencies with accuracies (accuracy-latency plot)")
    p.add_argument("--figure-frame", type=int, default=0, help="frame shown in the per-step figure")
    p.add_argument("--output", default="out/evaluate", help="folder for table1.md/.json and figures")
    p.add_argument("--threads", type=int, help="torch CPU threads")


def synthetic_test_settings(synthetic_size: str, settings: Sequence[str] = ()) -> dict:
    """The generator settings of the synthetic test split: ``HxW``, maximum disparity 64, then ``KEY=VALUE``s."""
    try:
        h, w = (int(v) for v in synthetic_size.lower().split("x"))
    except ValueError:
        raise InputError(f"--synthetic-size must look like 240x320, not {synthetic_size!r}") from None
    return apply_settings({"height": h, "width": w, "max_disparity": 64}, list(settings), "--synthetic-set")


def synthetic_split_changes(generator: dict) -> dict:
    """The settings of a synthetic split beyond those every split states (its size and maximum disparity, see
    :func:`synthetic_test_settings`): what ``--synthetic-set`` changed, i.e. what makes it another split."""
    return {k: v for k, v in generator.items() if k not in ("height", "width", "max_disparity")}


def load_frames(dataset: str, root: str | None, frames: int | None, synthetic_size: str,
                synthetic_settings: Sequence[str] = ()) -> list:
    """The evaluation samples (StereoSample) of a set; synthetic uses the held-out test seeds."""
    n = frames
    if dataset == "synthetic":
        from ..data.synthetic import SyntheticConfig, generate_pair

        cfg = SyntheticConfig.from_dict(synthetic_test_settings(synthetic_size, synthetic_settings))
        return [generate_pair(SYNTHETIC_TEST_SEED + i, cfg) for i in range(20 if n is None else n)]
    from ..data.datasets import open_dataset

    ds = open_dataset(dataset, root)
    count = len(ds) if n is None else min(n, len(ds))
    return [ds[i] for i in range(count)]


def _mask(sample, which: str) -> np.ndarray:
    if which == "noc" and sample.valid_noc is not None:
        return sample.valid_noc
    if sample.valid is None:
        raise InputError(f"frame {sample.name!r} has no ground truth to evaluate against")
    return sample.valid


def model_row(name_or_path: str) -> TableRow:
    """A table row for any preset or checkpoint, labelled as given; recurrent when it is an LRCR with steps."""
    from ..presets import resolve_model

    preset = resolve_model(name_or_path)
    recurrent = preset.method == "lrcr" and preset.lrcr.get("variant", "full") != "nonrecurrent"
    return TableRow(name_or_path, name_or_path, recurrent=recurrent)


def evaluate_row(row: TableRow, frames: list, steps: int, mask: str, d1: bool, postprocess: str = "preset",
                 device: str = "cpu", precision: str = "auto") -> tuple[list[ResultRow], dict]:
    """Pooled metrics of one method (per step when recurrent) and what the figures need of the first frame.

    ``postprocess="none"`` reads every step out without post-processing and adds, per step, where its >2 px
    errors are (:func:`consistency_split`: pixels failing the left-right check, or not) in ``ResultRow.extra``.
    """
    from ..pipeline import StereoPipeline

    pipe = StereoPipeline.from_model(row.model, device=device, precision=precision)
    raw = postprocess == "none"
    if raw:
        pipe.set_postprocess(**POSTPROCESS_OFF)
    per_step: dict[int, list] = {}
    splits: dict[int, list] = {}
    times, keep = [], {}
    for i, s in enumerate(frames):
        gt, valid = s.disparity, _mask(s, mask)
        views = []
        if row.recurrent:  # t = 0: the refinement skipped (the LRCR's input volume, same read-out and filling)
            res0 = pipe(s.left, s.right, right_view=raw, steps=0)
            views.append((0, res0.disparity, res0.disparity_right))
        t0 = time.perf_counter()
        if not row.recurrent or steps > 0:
            res = pipe(s.left, s.right, keep_steps=row.recurrent, right_view=raw,
                       steps=steps if row.recurrent else None)
            views += [(k, st.disparity, st.disparity_right) for k, st in enumerate(res.steps, start=1)] \
                if row.recurrent else [(1, res.disparity, res.disparity_right)]
        else:
            res = res0
        times.append((time.perf_counter() - t0) * 1000.0)
        for k, pred, pred_r in views:
            per_step.setdefault(k, []).append((pred, gt, valid))
            if raw:
                splits.setdefault(k, []).append((pred, pred_r, gt, valid))
        if i == 0:
            keep = {"disparities": [v[1] for v in views if v[0] > 0 or len(views) == 1],
                    "attentions": [st.attention for st in res.steps] or [res.attention]}
    ms = float(np.mean(times))
    out = [ResultRow(row.label, row.model, k if row.recurrent else None, pooled_metrics(v, d1), ms,
                     consistency_split(splits[k]) if raw else {})
           for k, v in sorted(per_step.items())]
    return out, keep


def preset_summary(benchmark_json: Path, results: list[ResultRow], frames: list, mask: str, d1: bool,
                   out_dir: Path, size: str = "640x480", postprocess: str = "preset") -> str:
    """Every benchmarked preset's accuracy (on these frames) beside its latency and memory at ``size``:
    ``presets.md`` and ``accuracy_latency.png``. Presets not among the table's rows are evaluated here."""
    from .figures import plot_accuracy_latency

    if not benchmark_json.is_file():
        raise InputError(f"no such benchmark file: {benchmark_json}")
    bench = json.loads(benchmark_json.read_text())
    entries = {e["preset"]: e for e in bench.get("results", []) if e.get("size") == size and "median_ms" in e}
    final = {}
    for r in results:  # the last step of a recurrent row wins
        final[r.model] = r.metrics
    rows = []
    for name, e in entries.items():
        if name not in final:
            final[name] = evaluate_row(TableRow(name, name), frames, 1, mask, d1, postprocess)[0][-1].metrics
        rows.append((name, e.get("description", ""), final[name], e["median_ms"], e.get("peak_mb")))
    sgbm_ms = [e["sgbm_ms"] for e in entries.values() if e.get("sgbm_ms")]
    lines = [f"## Presets: accuracy against latency ({size}, {bench.get('machine', {}).get('cpu', '?')}, "
             f"{bench.get('machine', {}).get('threads', '?')} threads)", "",
             "| preset | what | bad-2 % | EPE px | latency | peak memory |", "|---|---|---|---|---|---|"]
    for name, desc, m, ms, mb in sorted(rows, key=lambda r: r[3]):
        lines.append(f"| `{name}` | {desc} | {m['bad2']:.2f} | {m['epe']:.2f} | {ms / 1000:.2f} s | "
                     f"{'' if mb is None else f'{mb:.0f} MB'} |")
    if sgbm_ms and "sgbm" in final:
        lines.append(f"| StereoSGBM | OpenCV, 3-way, block 5 | {final['sgbm']['bad2']:.2f} | "
                     f"{final['sgbm']['epe']:.2f} | {min(sgbm_ms) / 1000:.3f} s | |")
    text = "\n".join(lines) + "\n"
    (out_dir / "presets.md").write_text(text)
    pts = [(name, ms / 1000.0, m["bad2"]) for name, _, m, ms, _ in rows]
    if sgbm_ms and "sgbm" in final:
        pts.append(("StereoSGBM", min(sgbm_ms) / 1000.0, final["sgbm"]["bad2"]))
    plot_accuracy_latency(pts, out_dir / "accuracy_latency.png", f"accuracy against latency, {size}")
    return text


def table_rows(args: argparse.Namespace) -> list[TableRow]:
    """The paper's rows asked for (``--rows``; all of them without it) and a row per ``--model``."""
    unknown = sorted(set(args.rows or ()) - {r.model for r in PAPER_ROWS})
    if unknown:
        raise InputError(f"--rows: no paper row {', '.join(unknown)}; they are "
                         f"{', '.join(r.model for r in PAPER_ROWS)} (other models: --model)")
    rows = [r for r in PAPER_ROWS if args.rows is None or r.model in args.rows]
    return rows + [model_row(m) for m in args.models]


def evaluation_frames(args: argparse.Namespace) -> tuple[list, dict | None]:
    """The frames of ``--dataset`` and, for the synthetic split, its generator settings."""
    synthetic = args.dataset == "synthetic"
    if args.synthetic_settings and not synthetic:
        raise InputError(f"--synthetic-set applies to --dataset synthetic, not {args.dataset}")
    if args.frames is not None and args.frames < 1:
        raise InputError(f"--frames must be at least 1, got {args.frames}")
    frames = load_frames(args.dataset, args.root, args.frames, args.synthetic_size, args.synthetic_settings)
    generator = synthetic_test_settings(args.synthetic_size, args.synthetic_settings) if synthetic else None
    if not frames:
        raise InputError(f"dataset {args.dataset} has no frames")
    return frames, generator


def row_summary(row: TableRow, results: list[ResultRow]) -> str:
    """One line of a row's results: bad-2 at every step, or bad-2 and EPE."""
    return f"{row.label}: " + ", ".join(f"t={r.step} bad2 {r.metrics['bad2']:.2f}" if r.step else
                                        f"bad2 {r.metrics['bad2']:.2f} EPE {r.metrics['epe']:.2f}"
                                        for r in results)


def evaluate_rows(rows: list[TableRow], frames: list, args: argparse.Namespace, d1: bool
                  ) -> tuple[list[ResultRow], list[str], dict[str, dict]]:
    """Every row's results, each said as it finishes; the rows that could not run (skipped, with why); what
    the figures need of each model's first frame."""
    results: list[ResultRow] = []
    skipped: list[str] = []
    first_frame: dict[str, dict] = {}
    for row in rows:
        try:
            res, keep = evaluate_row(row, frames, args.steps, args.mask, d1, args.postprocess, args.device,
                                     args.precision)
        except InputError as exc:
            skipped.append(f"{row.label} ({row.model}): {exc}")
            continue
        results += res
        first_frame[row.model] = keep
        print(row_summary(row, res), flush=True)
    return results, skipped, first_frame


def sgbm_row(frames: list, mask: str, d1: bool) -> ResultRow:
    """The StereoSGBM reference row (each frame at its own range, else the fallback one)."""
    preds, ms = [], []
    for s in frames:
        t0 = time.perf_counter()
        preds.append((sgbm_disparity(s.left, s.right, s.max_disparity or FALLBACK_MAX_DISPARITY), s.disparity,
                      _mask(s, mask)))
        ms.append((time.perf_counter() - t0) * 1000.0)
    return ResultRow("OpenCV StereoSGBM (3-way, block 5, holes filled from the left)", SGBM_MODEL, None,
                     pooled_metrics(preds, d1), float(np.mean(ms)))


def mask_description(args: argparse.Namespace, n_frames: int, generator: dict | None) -> str:
    """What the table's figures count: the mask, the dataset and its frames, the generator, the post-processing."""
    return ("all pixels with finite ground truth" if args.mask == "all" else "non-occluded pixels") + \
        f", {args.dataset} ({n_frames} frame{'s' if n_frames != 1 else ''}" + \
        (f"; generator: {', '.join(f'{k}={v}' for k, v in generator.items())}" if generator else "") + \
        "), at the input resolution; " \
        "predictions are dense (no holes)" + \
        ("; no post-processing (read-out with parabola sub-pixel only); L-R inconsistent: pixels with "
         "|D_L(x) - D_R(x - D_L(x))| > 1 px, the error columns in % of all evaluated pixels"
         if args.postprocess == "none" else "")


def write_table(args: argparse.Namespace, n_frames: int, generator: dict | None, results: list[ResultRow],
                skipped: list[str], d1: bool, out_dir: Path) -> str:
    """``table1.md`` and ``table1.json`` in ``out_dir``; returns the Markdown."""
    mask_text = mask_description(args, n_frames, generator)
    md = f"# Table 1 on {args.dataset}\n\n" + markdown_table(results, d1, mask_text)
    if skipped:
        md += "\nSkipped rows: " + "; ".join(skipped) + "\n"
    (out_dir / "table1.md").write_text(md)
    (out_dir / "table1.json").write_text(json.dumps({
        "dataset": args.dataset, "frames": n_frames, "mask": mask_text, "postprocess": args.postprocess,
        **({"synthetic": generator} if generator else {}),
        "skipped": skipped,
        "rows": [{"label": r.label, "model": r.model, "step": r.step, "ms": r.ms, **r.metrics,
                  **({"errors_by_consistency": r.extra} if r.extra else {})} for r in results]},
        indent=2))
    return md


def plot_step_curves(rows: list[TableRow], results: list[ResultRow], out_dir: Path, dataset: str) -> None:
    """``error_vs_step.png``: bad-2 and EPE of each recurrent row against its step, the other rows flat."""
    from .figures import plot_error_vs_step

    series: dict[str, list] = {r.label: [] for r in rows if r.recurrent}
    flat = {}
    for r in results:
        if r.step is not None and r.label in series:
            series[r.label].append((r.step, r.metrics["bad2"], r.metrics["epe"]))
        elif r.step is None:
            flat[r.label] = (r.metrics["bad2"], r.metrics["epe"])
    plot_error_vs_step({k: v for k, v in series.items() if v}, flat, out_dir / "error_vs_step.png",
                       f"{dataset}: error against recurrent step")


def frame_steps(model: str, sample: StereoSample, args: argparse.Namespace) -> dict:
    """Every step's disparity and attention of ``model`` on ``sample`` (the post-processing as asked)."""
    from ..pipeline import StereoPipeline

    pipe = StereoPipeline.from_model(model, device=args.device, precision=args.precision)
    if args.postprocess == "none":
        pipe.set_postprocess(**POSTPROCESS_OFF)
    res = pipe(sample.left, sample.right, keep_steps=True, right_view=False, steps=args.steps)
    return {"disparities": [st.disparity for st in res.steps], "attentions": [st.attention for st in res.steps]}


def plot_frame_figure(args: argparse.Namespace, frames: list, first_frame: dict[str, dict], out_dir: Path
                      ) -> None:
    """``figure4_steps.png``: the disparities and attentions of each step on ``--figure-frame``, of the full
    LRCR, else ``default``, else the first row that ran (none: no figure)."""
    from .figures import plot_steps_figure

    model = next((m for m in ("lrcr_full", "default") if m in first_frame), next(iter(first_frame), None))
    if model is None:
        return
    idx = min(args.figure_frame, len(frames) - 1)
    s = frames[idx]
    keep = first_frame[model] if idx == 0 else frame_steps(model, s, args)  # recomputed for another frame
    plot_steps_figure(s.left, keep["disparities"], keep["attentions"], s.disparity, _mask(s, args.mask),
                      s.max_disparity or FALLBACK_MAX_DISPARITY, out_dir / "figure4_steps.png",
                      f"{model} on {s.name or args.dataset}")


def run(args: argparse.Namespace) -> int:
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    out_dir = Path(args.output)
    if args.dataset == "pairs":  # a table of its own: per-domain headline metrics, each pair at its own range
        from .pairs import run_pairs

        run_pairs(args.root, args.models, out_dir, args.steps_zero, args.device, args.pairs, args.precision)
        return 0
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = table_rows(args)
    frames, generator = evaluation_frames(args)
    d1 = args.dataset == "kitti2015"
    results, skipped, first_frame = evaluate_rows(rows, frames, args, d1)
    results.append(sgbm_row(frames, args.mask, d1))
    md = write_table(args, len(frames), generator, results, skipped, d1, out_dir)
    plot_step_curves(rows, results, out_dir, args.dataset)
    plot_frame_figure(args, frames, first_frame, out_dir)
    if args.benchmark:
        md += "\n" + preset_summary(Path(args.benchmark), results, frames, args.mask, d1, out_dir,
                                    postprocess=args.postprocess)
    print(md)
    print(f"wrote {out_dir / 'table1.md'}, {out_dir / 'table1.json'} and figures in {out_dir}")
    return 0
