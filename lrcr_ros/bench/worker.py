"""One benchmark measurement in a fresh process: latency and peak memory of a preset or of StereoSGBM.

``python -m lrcr_ros.bench.worker`` reads a job (JSON) on stdin and prints one JSON line with the result. The
benchmark runs every job in its own process so each peak-memory figure belongs to that job alone.

Memory: ``VmRSS`` / ``VmHWM`` from ``/proc/self/status``. ``baseline`` is the resident set after the imports and
the input images, before the model is built; the peak high-water mark is reset (``/proc/self/clear_refs`` = 5)
after loading, so ``inference_peak_mb`` is the peak increase during the warm-up and timed runs over the loaded
model, and ``peak_mb`` = model + inference peak over the baseline.
"""
from __future__ import annotations

import json
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..runtime import configure_allocator

INPUT_SOURCE = "Middlebury 2014 Motorcycle pair (skimage.data.stereo_motorcycle), resized with INTER_AREA"


@dataclass
class MemoryProbe:
    """Resident-set readings of this process, in MiB."""

    baseline_mb: float = 0.0
    loaded_mb: float = 0.0
    hwm_reset: bool = False

    @staticmethod
    def status_mb(field: str) -> float:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0
        raise RuntimeError(f"/proc/self/status has no {field}")

    def start(self) -> None:
        self.baseline_mb = self.status_mb("VmRSS")

    def loaded(self) -> None:
        """Record the model's resident size and restart the peak from here."""
        self.loaded_mb = self.status_mb("VmRSS")
        try:
            Path("/proc/self/clear_refs").write_text("5")
            self.hwm_reset = True
        except OSError:
            self.hwm_reset = False

    def report(self) -> dict[str, Any]:
        hwm = self.status_mb("VmHWM")
        return {"baseline_rss_mb": round(self.baseline_mb, 1), "model_mb": round(self.loaded_mb - self.baseline_mb, 1),
                "inference_peak_mb": round(hwm - self.loaded_mb, 1), "peak_mb": round(hwm - self.baseline_mb, 1),
                "hwm_reset": self.hwm_reset}


def benchmark_pair(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The Motorcycle pair resized to ``width`` x ``height`` (uint8 RGB)."""
    from skimage.data import stereo_motorcycle

    left, right, _ = stereo_motorcycle()
    return (cv2.resize(left, (width, height), interpolation=cv2.INTER_AREA),
            cv2.resize(right, (width, height), interpolation=cv2.INTER_AREA))


def time_runs(call: Callable[[], Any], runs: int, warmup: int, budget_s: float) -> tuple[list[float], list[Any]]:
    """``warmup`` untimed calls, then up to ``runs`` timed ones (at least one; stop once ``budget_s`` is spent)."""
    for _ in range(warmup):
        call()
    times: list[float] = []
    outputs: list[Any] = []
    spent = 0.0
    while len(times) < max(1, runs) and (not times or spent < budget_s):
        t0 = time.perf_counter()
        outputs.append(call())
        dt = time.perf_counter() - t0
        times.append(dt * 1000.0)
        spent += dt
    return times, outputs


def _summary(times_ms: list[float]) -> dict[str, Any]:
    return {"runs": len(times_ms), "median_ms": round(statistics.median(times_ms), 2),
            "min_ms": round(min(times_ms), 2), "max_ms": round(max(times_ms), 2),
            "times_ms": [round(t, 2) for t in times_ms]}


def is_trained(preset: Any) -> bool:
    """Weights that were learned: a pretrained or checkpointed cost network and, for an LRCR, a checkpoint."""
    cost_trained = preset.cost_network.get("weights") == "pretrained" or bool(preset.weights)
    return cost_trained and (preset.method == "wta" or bool(preset.weights))


def measure_pipeline(job: dict[str, Any]) -> dict[str, Any]:
    """Latency of ``StereoPipeline`` (left view, as ``predict`` computes it) for one preset and size."""
    import torch

    from ..pipeline import StereoPipeline

    threads = int(job["threads"])
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    left, right = benchmark_pair(job["width"], job["height"])
    probe = MemoryProbe()
    probe.start()
    pipe = StereoPipeline.from_model(job["model"], device=job.get("device", "cpu"),
                                     max_disparity=job.get("max_disparity"), steps=job.get("steps"),
                                     threads=threads, precision=job.get("precision", "auto"))
    if job.get("no_early_exit"):
        pipe.early_exit = None
    probe.loaded()
    times, results = time_runs(lambda: pipe(left, right, right_view=False), job["runs"], job["warmup"],
                               job["budget_s"])
    stages = sorted({k for r in results for k in r.timings if k != "total"})
    stage_ms = {k: round(statistics.median(r.timings.get(k, 0.0) for r in results), 2) for k in stages}
    out = {**_summary(times), **probe.report(), "stage_ms": stage_ms, "steps_run": results[-1].steps_run,
           "preset": pipe.name, "description": pipe.describe(), "method": pipe.preset.method,
           "learned": pipe.is_learned, "max_disparity": pipe.max_disparity, "scale": results[-1].working_scale,
           "trained": is_trained(pipe.preset), "precision": pipe.precision,
           "torch_threads": torch.get_num_threads()}
    if str(job.get("device", "cpu")).startswith("cuda"):
        out["cuda_peak_mb"] = round(torch.cuda.max_memory_allocated() / 2 ** 20, 1)
    return out


def recurrent_ms(timings: dict[str, float]) -> float:
    """The milliseconds of a result's recurrent refinement: the working-resolution LRCR's where the preset has
    one (its ``lrcr`` stage is then the coarse winners' read-out), else the LRCR's."""
    return timings["fine_lrcr"] if "fine_lrcr" in timings else timings.get("lrcr", 0.0)


def measure_steps(job: dict[str, Any]) -> dict[str, Any]:
    """Latency against the number of recurrent steps, one loaded model, early exit off."""
    import torch

    from ..pipeline import StereoPipeline

    threads = int(job["threads"])
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    left, right = benchmark_pair(job["width"], job["height"])
    pipe = StereoPipeline.from_model(job["model"], device=job.get("device", "cpu"), threads=threads,
                                     precision=job.get("precision", "auto"))
    if not pipe.is_learned:
        raise ValueError(f"model {pipe.name!r} has no recurrent steps (method {pipe.preset.method})")
    pipe.early_exit = None
    points = []
    for k, steps in enumerate(job["steps_list"]):  # one warm-up for the sweep: the shapes do not change
        times, results = time_runs(lambda: pipe(left, right, right_view=False, steps=steps), job["runs"],
                                   job["warmup"] if k == 0 else 0, job["budget_s"])
        recurrent = [recurrent_ms(r.timings) for r in results]
        points.append({"steps": steps, **_summary(times), "steps_run": results[-1].steps_run,
                       "lrcr_ms": round(statistics.median(recurrent), 2), "lrcr_min_ms": round(min(recurrent), 2)})
    return {"preset": pipe.name, "description": pipe.describe(), "trained": is_trained(pipe.preset),
            "points": points}


def measure_sgbm(job: dict[str, Any]) -> dict[str, Any]:
    """Latency of the StereoSGBM reference (3-way, block 5, same disparity range, holes filled)."""
    from ..eval.sgbm import sgbm_disparity, sgbm_num_disparities

    cv2.setNumThreads(int(job["threads"]))
    left, right = benchmark_pair(job["width"], job["height"])
    probe = MemoryProbe()
    probe.start()
    probe.loaded()
    times, _ = time_runs(lambda: sgbm_disparity(left, right, job["max_disparity"], block_size=5),
                         job["runs"], job["warmup"], job["budget_s"])
    return {**_summary(times), **probe.report(), "max_disparity": job["max_disparity"],
            "num_disparities": sgbm_num_disparities(job["max_disparity"]), "opencv_threads": cv2.getNumThreads()}


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    if job["kind"] == "pipeline":
        return measure_pipeline(job)
    if job["kind"] == "sgbm":
        return measure_sgbm(job)
    if job["kind"] == "steps":
        return measure_steps(job)
    raise ValueError(f"unknown benchmark job kind {job['kind']!r}")


def main() -> int:
    """Job on stdin, one JSON line on stdout: the result, or ``{"error": ...}`` with exit code 1."""
    try:
        configure_allocator()  # as the CLI and the node do (lrcr_ros/runtime.py)
        job = json.loads(sys.stdin.read())
        print(json.dumps(run_job(job)))
        return 0
    except Exception as exc:  # noqa: BLE001 - reported to the parent as one line, whatever failed
        print(json.dumps({"error": f"{type(exc).__name__}: {exc}"}))
        return 1


if __name__ == "__main__":
    sys.exit(main())
