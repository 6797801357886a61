"""``benchmark``: latency and peak memory of each preset at several sizes, against StereoSGBM in the same run.

Every measurement (one preset at one size, or SGBM at one size and disparity range) runs in a fresh Python
process (:mod:`lrcr_ros.bench.worker`), so its peak memory is its own. Results go to ``DIR/benchmark.json`` and
``DIR/benchmark.md``; a scaling section shows how the cost grows with resolution, max_disparity and steps.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..model.precision import add_precision_argument
from .report import render_markdown

DEFAULT_SIZES = "320x240,640x480,1242x375"
SWEEP_RUN_FACTOR = 3.0  # the resolution sweep measures sizes the table skips, up to 3x --max-run-s a run
PAPER_PREFIX = "paper_"  # the paper's untrained, GPU-sized configurations: only when named, at small sizes


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--output", default="out/benchmark", help="folder for benchmark.json and benchmark.md")
    p.add_argument("--presets", help="comma-separated presets or .yaml/.pt files (default: every preset but the "
                                     "paper_* ones; 'all' includes those)")
    p.add_argument("--sizes", default=DEFAULT_SIZES, help=f"WxH list (default {DEFAULT_SIZES})")
    p.add_argument("--paper-sizes", default="96x64",
                   help="sizes for paper_* presets when asked for (minutes per run on a CPU; default 96x64)")
    p.add_argument("--runs", type=int, default=3, help="timed runs per measurement (median reported)")
    p.add_argument("--warmup", type=int, default=1, help="untimed runs before the timed ones")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="torch and OpenCV threads")
    p.add_argument("--budget-s", type=float, default=10.0,
                   help="stop the timed runs of a measurement once this many seconds are spent (at least 1 run)")
    p.add_argument("--max-run-s", type=float, default=15.0,
                   help="skip a size when one run, extrapolated linearly in pixels from the previous size, would "
                        "exceed this (0: never skip; the resolution sweep allows 3x this)")
    p.add_argument("--max-minutes", type=float, default=10.0,
                   help="start no new measurement after this many minutes (0: no limit); what is left is "
                        "reported as skipped")
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    add_precision_argument(p)
    p.add_argument("--quick", action="store_true",
                   help="fast run: 2 runs, short budgets, scaling sweeps at the smallest size")
    p.add_argument("--no-scaling", action="store_true", help="skip the resolution / max_disparity / steps section")
    p.add_argument("--scaling-preset", default="default", help="preset for the resolution sweep")
    p.add_argument("--disparity-preset", default="default", help="preset for the max_disparity sweep (one that takes "
                                                                  "any range: default, fast or a WTA preset)")
    p.add_argument("--disparities", default="64,128,256", help="max_disparity values of that sweep")
    p.add_argument("--steps-preset", help="LRCR preset for the steps sweep (default: a trained LRCR preset, "
                                          "else an untrained one, whose random weights time the same)")
    p.add_argument("--max-steps", type=int, default=5, help="steps 1..N in the steps sweep")
    p.add_argument("--cold-start", default="default,fast",
                   help="presets whose stereo_node cold start (process start to first disparity, over DDS) is "
                        "measured at --cold-start-size; 'none' skips it (default: default,fast)")
    p.add_argument("--cold-start-size", default="640x480", help="image size of the cold-start pairs")
    p.add_argument("--job-timeout", type=float, default=1800.0, help="seconds before one measurement is abandoned")
    # measurements in this process, without per-measurement memory isolation: for tests and debugging only
    p.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)


# -- argument parsing ------------------------------------------------------------------------------------------
def parse_sizes(text: str) -> list[tuple[int, int]]:
    """``"320x240,640x480"`` -> [(320, 240), (640, 480)], sorted by pixel count."""
    sizes = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        try:
            w, h = (int(v) for v in item.lower().split("x"))
        except ValueError:
            raise InputError(f"size {item!r} is not WIDTHxHEIGHT (e.g. 640x480)") from None
        if w < 16 or h < 16:
            raise InputError(f"size {item!r} is too small (at least 16x16)")
        sizes.append((w, h))
    if not sizes:
        raise InputError("no sizes given")
    return sorted(sizes, key=lambda s: s[0] * s[1])


def parse_ints(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{what} must be comma-separated integers, got {text!r}") from None
    if not values or min(values) < 2:
        raise InputError(f"{what} must be integers >= 2, got {text!r}")
    return values


def size_label(size: tuple[int, int]) -> str:
    return f"{size[0]}x{size[1]}"


def select_presets(text: str | None) -> list[str]:
    """Preset names (or files) to measure: the default set excludes the paper's configurations."""
    from ..presets import preset_names, resolve_model

    names = preset_names()
    if text is None:
        return [n for n in names if not n.startswith(PAPER_PREFIX)]
    if text.strip() == "all":
        return names
    chosen = [t.strip() for t in text.split(",") if t.strip()]
    for name in chosen:
        resolve_model(name)  # InputError naming the preset if it does not exist
    return chosen


def _is_paper(name: str) -> bool:
    return Path(name).stem.startswith(PAPER_PREFIX)


# -- running measurements --------------------------------------------------------------------------------------
class Runner:
    """Runs worker jobs in fresh processes, with the run's common settings, and logs progress to stderr."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.count = 0
        self.deadline = time.perf_counter() + args.max_minutes * 60.0 if args.max_minutes > 0 else math.inf

    def common(self) -> dict[str, Any]:
        a = self.args
        return {"runs": a.runs, "warmup": a.warmup, "budget_s": a.budget_s, "threads": a.threads,
                "device": a.device, "precision": a.precision}

    def run(self, job: dict[str, Any], label: str, exempt: bool = False) -> dict[str, Any]:
        """Run one job; past the time limit a job is skipped unless ``exempt`` (the seconds-long SGBM reference
        of a measurement that was already made)."""
        if time.perf_counter() > self.deadline and not exempt:
            return {"skipped": f"time limit (--max-minutes {self.args.max_minutes:g}) reached"}
        self.count += 1
        job = {**self.common(), **job}
        t0 = time.perf_counter()
        print(f"[{self.count}] {label} ...", file=sys.stderr, flush=True)
        result = self._in_process(job) if self.args.in_process else self._in_subprocess(job)
        wall = time.perf_counter() - t0
        note = result.get("error") or (f"median {result['median_ms']:.0f} ms over {result['runs']} runs"
                                       if "median_ms" in result else "done")
        print(f"[{self.count}] {label}: {note} ({wall:.0f} s)", file=sys.stderr, flush=True)
        return result

    @staticmethod
    def _in_process(job: dict[str, Any]) -> dict[str, Any]:
        from .worker import run_job

        try:
            return run_job(job)
        except Exception as exc:  # noqa: BLE001 - recorded in the report like a failed worker
            return {"error": f"{type(exc).__name__}: {exc}"}

    def _in_subprocess(self, job: dict[str, Any]) -> dict[str, Any]:
        try:
            proc = subprocess.run([sys.executable, "-m", "lrcr_ros.bench.worker"], input=json.dumps(job),
                                  capture_output=True, text=True, timeout=self.args.job_timeout)
        except subprocess.TimeoutExpired:
            return {"error": f"timed out after {self.args.job_timeout:.0f} s"}
        lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
        try:
            result = json.loads(lines[-1])
        except (IndexError, json.JSONDecodeError):
            tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            result = {"error": f"worker exited with code {proc.returncode}: {tail}"}
        return result


class SGBMCache:
    """StereoSGBM reference timings per (size, max_disparity), measured once per benchmark run."""

    def __init__(self, runner: Runner) -> None:
        self.runner = runner
        self.results: dict[tuple[str, int], dict[str, Any]] = {}

    def get(self, size: tuple[int, int], max_disparity: int) -> dict[str, Any]:
        key = (size_label(size), int(max_disparity))
        if key not in self.results:
            res = self.runner.run({"kind": "sgbm", "width": size[0], "height": size[1],
                                   "max_disparity": int(max_disparity)}, f"StereoSGBM {key[0]} D={key[1]}",
                                  exempt=True)
            self.results[key] = {"size": key[0], "width": size[0], "height": size[1], **res}
        return self.results[key]

    def rows(self) -> list[dict[str, Any]]:
        return list(self.results.values())


def with_reference(result: dict[str, Any], sgbm: dict[str, Any]) -> dict[str, Any]:
    """Attach the SGBM median and the latency ratio (preset / SGBM, both measured in this run)."""
    if "median_ms" in result and "median_ms" in sgbm and sgbm["median_ms"] > 0:
        result["sgbm_ms"] = sgbm["median_ms"]
        result["ratio_vs_sgbm"] = round(result["median_ms"] / sgbm["median_ms"], 2)
    return result


def preset_plan(presets: list[str], sizes: list[tuple[int, int]], paper_sizes: list[tuple[int, int]]
                ) -> list[tuple[str, tuple[int, int]]]:
    """(preset, size) pairs, size-major: every preset at the smallest size first, so that a run cut short by
    the time limit loses large sizes rather than whole presets. paper_* presets get ``paper_sizes``."""
    per_preset = {name: (paper_sizes if _is_paper(name) else sizes) for name in presets}
    order = sorted({s for v in per_preset.values() for s in v}, key=lambda s: s[0] * s[1])
    return [(name, size) for size in order for name in presets if size in per_preset[name]]


def measure_presets(runner: Runner, sgbm: SGBMCache, plan: list[tuple[str, tuple[int, int]]],
                    earlier: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Each (preset, size) of the plan; a size whose run time, extrapolated linearly in pixels from the preset's
    previous size (here or in ``earlier`` rows), exceeds ``--max-run-s`` is skipped, and so is everything once
    the time limit is reached."""
    rows: list[dict[str, Any]] = []
    max_run_ms = runner.args.max_run_s * 1000.0
    previous: dict[str, tuple[tuple[int, int], float]] = {
        r["model"]: ((r["width"], r["height"]), r["min_ms"]) for r in (earlier or []) if "min_ms" in r}
    for name, size in plan:
        # "model" is what was asked for (a name or a file); the worker adds "preset", the preset's own name
        base = {"model": name, "preset": Path(name).stem, "size": size_label(size), "width": size[0],
                "height": size[1]}
        if name in previous and max_run_ms > 0:
            (pw, ph), pms = previous[name]
            estimate = pms * (size[0] * size[1]) / (pw * ph)
            if estimate > max_run_ms:
                rows.append({**base, "skipped": f"one run would take about {estimate / 1000:.0f} s "
                                                f"(> --max-run-s {runner.args.max_run_s:g})"})
                continue
        job = {"kind": "pipeline", "model": name, "width": size[0], "height": size[1]}
        if _is_paper(name):
            job.update(runs=1, warmup=0)
        result = {**base, **runner.run(job, f"{name} {size_label(size)}")}
        if "median_ms" in result:
            previous[name] = (size, result["min_ms"])
            with_reference(result, sgbm.get(size, result["max_disparity"]))
        rows.append(result)
    return rows


# -- scaling ---------------------------------------------------------------------------------------------------
def power_law_exponent(xs: list[float], ys: list[float]) -> float | None:
    """Least-squares slope of log y against log x (cost ~ x^alpha); None with fewer than two points."""
    pts = [(math.log(x), math.log(y)) for x, y in zip(xs, ys) if x > 0 and y > 0]
    if len(pts) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return round(sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx, 3) if sxx > 0 else None


def linear_slope(xs: list[float], ys: list[float]) -> float | None:
    """Least-squares slope of y against x."""
    if len(xs) < 2:
        return None
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    return round(sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx, 2) if sxx > 0 else None


def resolution_scaling(runner: Runner, sgbm: SGBMCache, rows: list[dict[str, Any]], preset: str,
                       sizes: list[tuple[int, int]]) -> dict[str, Any]:
    """The preset at every size, reusing the main table's measurements; a size the table skipped (too slow by
    ``--max-run-s``) is measured here and its table row filled in. Fits use the fastest run (the least disturbed
    by other load on the machine)."""
    points: list[dict[str, Any]] = []
    limit_ms = SWEEP_RUN_FACTOR * runner.args.max_run_s * 1000.0
    for size in sizes:
        label = size_label(size)
        index = next((k for k, r in enumerate(rows) if r["model"] == preset and r["size"] == label), None)
        found = rows[index] if index is not None else {}
        if "median_ms" not in found and "error" not in found:  # not measured yet, or skipped as too slow
            if points and limit_ms > 0:
                last = points[-1]
                estimate = last["min_ms"] * size[0] * size[1] / (last["megapixels"] * 1e6)
                if estimate > limit_ms:
                    continue
            res = runner.run({"kind": "pipeline", "model": preset, "width": size[0], "height": size[1]},
                             f"scaling: {preset} {label}")
            found = {"model": preset, "preset": Path(preset).stem, "size": label, "width": size[0],
                     "height": size[1], **res}
            if "median_ms" in found:
                with_reference(found, sgbm.get(size, found["max_disparity"]))
                if index is not None:
                    rows[index] = found
        if "median_ms" in found:
            mpx = size[0] * size[1] / 1e6
            points.append({"size": label, "megapixels": round(mpx, 4), "median_ms": found["median_ms"],
                           "min_ms": found["min_ms"], "peak_mb": found.get("peak_mb"),
                           "ms_per_megapixel": round(found["min_ms"] / mpx, 1)})
    return {"preset": preset, "points": points,
            "exponent": power_law_exponent([p["megapixels"] for p in points], [p["min_ms"] for p in points])}


def disparity_scaling(runner: Runner, sgbm: SGBMCache, preset: str, size: tuple[int, int],
                      disparities: list[int]) -> dict[str, Any]:
    """A WTA preset with ``--max-disparity`` overridden, at one size, with SGBM at the same ranges."""
    points = []
    for d in disparities:
        res = runner.run({"kind": "pipeline", "model": preset, "width": size[0], "height": size[1],
                          "max_disparity": d}, f"scaling: {preset} {size_label(size)} max_disparity={d}")
        if "median_ms" not in res:
            points.append({"max_disparity": d, "error": _failure(res)})
            continue
        stages = res.get("stage_ms", {})
        point = {"max_disparity": d, "median_ms": res["median_ms"], "min_ms": res["min_ms"],
                 "peak_mb": res.get("peak_mb"),
                 "volume_ms": round(sum(v for k, v in stages.items() if k in ("cost_volume", "aggregation", "wta",
                                                                               "lrcr")), 2)}
        points.append(with_reference(point, sgbm.get(size, d)))
    ok = [p for p in points if "median_ms" in p]
    return {"preset": preset, "size": size_label(size), "points": points,
            "exponent": power_law_exponent([p["max_disparity"] for p in ok], [p["min_ms"] for p in ok])}


def _failure(result: dict[str, Any]) -> str:
    """Why a measurement has no numbers."""
    if "skipped" in result:
        return f"skipped: {result['skipped']}"
    return result.get("error", "failed")


def pick_steps_preset(explicit: str | None) -> tuple[str | None, str]:
    """The LRCR preset for the steps sweep: the one asked for, a trained one, else an untrained non-paper one."""
    from ..presets import preset_names, resolve_model

    if explicit:
        return explicit, "asked for"
    trained, untrained = [], []
    for name in preset_names():
        preset = resolve_model(name)
        if preset.method != "lrcr" or name.startswith(PAPER_PREFIX):
            continue
        (trained if preset.weights else untrained).append(name)
    if trained:
        return trained[0], "trained"
    if untrained:
        smallest = min(untrained, key=lambda n: resolve_model(n).num_disparities * resolve_model(n).scale ** 2)
        return smallest, "untrained (random weights; the same latency as trained ones)"
    return None, "no LRCR preset"


def steps_scaling(runner: Runner, preset: str | None, why: str, size: tuple[int, int],
                  max_steps: int) -> dict[str, Any]:
    if preset is None:
        return {"preset": None, "note": why, "points": []}
    res = runner.run({"kind": "steps", "model": preset, "width": size[0], "height": size[1],
                      "steps_list": list(range(1, max_steps + 1))}, f"scaling: {preset} {size_label(size)} steps")
    points = res.get("points", [])
    return {"preset": preset, "size": size_label(size), "note": why, "trained": res.get("trained"),
            "points": points, "error": _failure(res) if "points" not in res else None,
            "lrcr_ms_per_step": linear_slope([p["steps"] for p in points], [p["lrcr_min_ms"] for p in points]),
            "total_ms_per_step": linear_slope([p["steps"] for p in points], [p["min_ms"] for p in points])}


# -- machine and output ----------------------------------------------------------------------------------------
def machine_info(threads: int, precision: str = "auto", device: str = "cpu") -> dict[str, Any]:
    """What the numbers were measured on, and the features' number format that ``precision`` gives there."""
    import cv2
    import numpy as np
    import torch

    from ..model.precision import bfloat16_is_fast, dtype_name, resolve_precision
    from ..runtime import configure_allocator

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem_gb = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem_gb = round(int(line.split()[1]) / 2 ** 20, 1)
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "cores_usable": len(os.sched_getaffinity(0)),
            "memory_gb": mem_gb, "threads": threads, "torch": torch.__version__, "opencv": cv2.__version__,
            "numpy": np.__version__, "python": platform.python_version(), "platform": platform.platform(),
            "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
            "bfloat16_native": bfloat16_is_fast(device),
            "precision": f"{precision} -> {dtype_name(resolve_precision(precision, device))}",
            "allocator": configure_allocator(),
            "load_average_start": [round(v, 2) for v in os.getloadavg()]}


def command_line() -> str:
    """This invocation as ``python -m lrcr_ros benchmark ...`` (also when started as a console script)."""
    argv = sys.argv[2:] if sys.argv[1:2] == ["benchmark"] else sys.argv[1:]
    return " ".join(["python -m lrcr_ros benchmark", *(shlex.quote(a) for a in argv)])


def write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def apply_quick(args: argparse.Namespace) -> None:
    """``--quick``: at most 2 timed runs, 4 s of timed runs, 10 s per run before larger sizes are skipped and
    6 minutes in all."""
    args.runs = min(args.runs, 2)
    args.budget_s = min(args.budget_s, 4.0)
    args.max_run_s = min(args.max_run_s, 10.0) if args.max_run_s > 0 else 10.0
    args.max_minutes = min(args.max_minutes, 6.0) if args.max_minutes > 0 else 6.0


LATENCY_METHOD = ("wall time of StereoPipeline(left, right, right_view=False) per call (preprocessing to the "
                  "post-processed left disparity; model loading excluded); median of the timed runs after the "
                  "warm-up")
MEMORY_METHOD = ("each measurement in a fresh process; peak_mb = VmHWM at the end minus VmRSS after the imports and "
                 "input images (model + inference), with the high-water mark reset after the model is loaded "
                 "(/proc/self/clear_refs; where that is refused, hwm_reset is false and the peak includes loading); "
                 "model_mb = RSS growth from loading the model")
SGBM_METHOD = ("lrcr_ros.eval.sgbm.sgbm_disparity: StereoSGBM 3-way, block 5, numDisparities = max_disparity "
               "rounded up to 16, left border padded, holes filled; same threads")


def settings_record(args: argparse.Namespace, sizes: list[tuple[int, int]],
                    paper_sizes: list[tuple[int, int]]) -> dict[str, Any]:
    from .worker import INPUT_SOURCE

    return {"sizes": [size_label(s) for s in sizes], "paper_sizes": [size_label(s) for s in paper_sizes],
            "runs": args.runs, "warmup": args.warmup, "budget_s": args.budget_s, "max_run_s": args.max_run_s,
            "max_minutes": args.max_minutes, "threads": args.threads, "device": args.device,
            "precision": args.precision,
            "quick": bool(args.quick), "in_process": bool(args.in_process), "input": INPUT_SOURCE,
            "latency": LATENCY_METHOD, "memory": MEMORY_METHOD, "sgbm": SGBM_METHOD}


def measure_everything(args: argparse.Namespace, presets: list[str], sizes: list[tuple[int, int]],
                       paper_sizes: list[tuple[int, int]], disparities: list[int]) -> dict[str, Any]:
    """Each preset at its smallest size, then the scaling sweeps (the resolution sweep fills in the scaling
    preset's larger sizes), then the other larger sizes: a run cut short by the time limit still has every
    preset and the sweeps."""
    runner = Runner(args)
    sgbm = SGBMCache(runner)
    plan = preset_plan(presets, sizes, paper_sizes)
    first = [(n, s) for k, (n, s) in enumerate(plan) if n not in {m for m, _ in plan[:k]}]
    rows = measure_presets(runner, sgbm, first)
    # placeholders for the larger sizes, so the resolution sweep can fill in its preset's rows
    rows += [{"model": n, "preset": Path(n).stem, "size": size_label(s), "width": s[0], "height": s[1],
              "pending": True} for n, s in plan if (n, s) not in first]
    scaling: dict[str, Any] = {}
    if not args.no_scaling:
        steps_preset, why = pick_steps_preset(args.steps_preset)
        scaling["resolution"] = resolution_scaling(runner, sgbm, rows, args.scaling_preset, sizes)
        scaling["max_disparity"] = disparity_scaling(runner, sgbm, args.disparity_preset, sizes[0], disparities)
        scaling["steps"] = steps_scaling(runner, steps_preset, why, sizes[0], args.max_steps)
    pending = [k for k, r in enumerate(rows) if r.get("pending")]
    measured = measure_presets(runner, sgbm, [(rows[k]["model"], (rows[k]["width"], rows[k]["height"]))
                                              for k in pending], [r for r in rows if "min_ms" in r])
    for k, row in zip(pending, measured):
        rows[k] = row
    out: dict[str, Any] = {"results": sorted(rows, key=lambda r: (presets.index(r["model"]),
                                                                   r["width"] * r["height"]))}
    if scaling:
        out["scaling"] = scaling
    out["sgbm"] = sgbm.rows()
    cold = cold_starts(args)
    if cold:
        out["cold_start"] = cold
    return out


def cold_starts(args: argparse.Namespace) -> list[dict[str, Any]]:
    """:func:`lrcr_ros.bench.cold_start.measure_cold_start` for each ``--cold-start`` preset (after every other
    measurement: it starts a node process); a failure is recorded, not fatal."""
    names = [] if args.cold_start.strip().lower() == "none" else \
        [n.strip() for n in args.cold_start.split(",") if n.strip()]
    if not names:
        return []
    (width, height), = parse_sizes(args.cold_start_size)
    try:
        from .cold_start import measure_cold_start
        from .worker import benchmark_pair
    except ImportError as exc:  # no rclpy: a bare torch install
        return [{"model": n, "error": f"needs ROS 2 (rclpy): {exc}"} for n in names]
    left, right = benchmark_pair(width, height)
    rows = []
    for name in names:
        print(f"cold start of stereo_node with {name} ...", file=sys.stderr, flush=True)
        try:
            row = {"model": name, **measure_cold_start(name, left, right, args.threads)}
        except Exception as exc:  # noqa: BLE001 - recorded like a failed measurement
            row = {"model": name, "error": f"{type(exc).__name__}: {exc}"}
        rows.append({**row, "size": size_label((width, height))})
    return rows


def run(args: argparse.Namespace) -> int:
    if args.cold_start.strip().lower() != "none":
        parse_sizes(args.cold_start_size)  # a bad size is an error before anything runs
    if args.runs < 1 or args.warmup < 0 or args.threads < 1 or args.max_steps < 1:
        raise InputError("--runs and --threads must be >= 1, --warmup >= 0, --max-steps >= 1")
    if args.quick:
        apply_quick(args)
    sizes, paper_sizes = parse_sizes(args.sizes), parse_sizes(args.paper_sizes)
    disparities = parse_ints(args.disparities, "--disparities")
    presets = select_presets(args.presets)
    out_dir = Path(args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    report: dict[str, Any] = {"created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                              "command": command_line(),
                              "machine": machine_info(args.threads, args.precision, args.device),
                              "settings": settings_record(args, sizes, paper_sizes)}
    report.update(measure_everything(args, presets, sizes, paper_sizes, disparities))
    report["machine"]["load_average_end"] = [round(v, 2) for v in os.getloadavg()]
    report["elapsed_s"] = round(time.perf_counter() - t0, 1)
    markdown = render_markdown(report)
    write_atomically(out_dir / "benchmark.json", json.dumps(report, indent=2) + "\n")
    write_atomically(out_dir / "benchmark.md", markdown)
    print(markdown)
    print(f"wrote {out_dir / 'benchmark.json'} and {out_dir / 'benchmark.md'} in {report['elapsed_s']:.0f} s",
          file=sys.stderr)
    return 0
