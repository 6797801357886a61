"""What bag_eval and bag_replay share: scoring each frame (model, steps, StereoSGBM), keeping what the figures
need, and assembling the report."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..data.formats import colorize_disparity, write_rgb_png
from ..eval.sgbm import sgbm_disparity
from . import figures as F
from .reader import Frame, FramePlan
from .scoring import MASK, FrameScore, Pool, frame_metrics, stage_means, time_summary


def _rgb(img: np.ndarray, channel_order: str) -> np.ndarray:
    return img[:, :, 2::-1] if img.ndim == 3 and channel_order == "bgr" else img


class RunRecorder:
    """Scores frames as they come and writes figures and the report at the end."""

    def __init__(self, max_disparity: float, figure_indices: list[int], sgbm: bool = True) -> None:
        self.max_disparity = float(max_disparity)
        self.figure_indices = set(figure_indices)
        self.sgbm = sgbm
        self.pool = Pool()
        self.frames: list[FrameScore] = []
        self.rejected: list[dict[str, Any]] = []
        self.figure_frames: list[F.FigureFrame] = []
        self.max_steps = 0
        self.calibration_problems: dict[str, int] = {}  # problem -> frames with it

    def reject(self, frame: Frame, reason: str) -> None:
        self.rejected.append({"index": frame.index, "stamp": f"{frame.stamp // 10**9}.{frame.stamp % 10**9:09d}",
                              "reason": reason})

    def add(self, frame: Frame, disparity: np.ndarray, attention: np.ndarray | None,
            steps: list[np.ndarray] | None = None, timings: dict[str, float] | None = None, steps_run: int = 1,
            latency_ms: float | None = None) -> FrameScore:
        """Score one frame; ``disparity`` as a receiver decodes it (NaN holes), ``steps`` per recurrent step."""
        h, w = disparity.shape
        if frame.calibration_problem:
            self.calibration_problems[frame.calibration_problem] = \
                self.calibration_problems.get(frame.calibration_problem, 0) + 1
        score = FrameScore(frame.index, frame.stamp, h, w, steps_run=steps_run, timings=dict(timings or {}),
                           latency_ms=latency_ms)
        sgbm = None
        if self.sgbm:
            t0 = time.perf_counter()
            sgbm = sgbm_disparity(_rgb(frame.left, frame.channel_order), _rgb(frame.right, frame.channel_order),
                                  int(np.ceil(self.max_disparity)), fill=True)
            score.sgbm_ms = round((time.perf_counter() - t0) * 1000.0, 2)
        if frame.has_gt:
            gt, valid = frame.gt, frame.gt_valid
            assert gt is not None and valid is not None
            score.model = frame_metrics(disparity, gt, valid)
            self.pool.add("model", disparity, gt, valid)
            if sgbm is not None:
                score.sgbm = frame_metrics(sgbm, gt, valid)
                self.pool.add("sgbm", sgbm, gt, valid)
            for k, step in enumerate(steps or []):
                score.steps.append(frame_metrics(step, gt, valid))
                self.pool.add(f"step{k + 1}", step, gt, valid)
            self.max_steps = max(self.max_steps, len(steps or []))
        if frame.index in self.figure_indices:
            self.figure_frames.append(F.FigureFrame(frame.index, frame.left, frame.channel_order, disparity,
                                                    attention, frame.gt, frame.gt_valid, f"frame {frame.index}"))
        self.frames.append(score)
        return score

    # -- outputs ------------------------------------------------------------------------------------------------
    def write_figures(self, folder: Path) -> list[Path]:
        """montage.png, error_per_frame.png (with ground truth) or time_per_frame.png, and a colour-mapped
        disparity_NNNN.png per figure frame."""
        out: list[Path] = []
        figs = sorted(self.figure_frames, key=lambda f: f.index)
        for f in figs:
            path = folder / f"disparity_{f.index:04d}.png"
            write_rgb_png(path, colorize_disparity(f.disparity, self.max_disparity))
            out.append(path)
        if figs:
            out.insert(0, F.montage(figs, folder / "montage.png", self.max_disparity))
        frames = sorted(self.frames, key=lambda s: s.index)
        scored = [s for s in frames if s.model is not None]
        if scored:
            series = {"model": [s.model["bad2"] for s in scored]}  # type: ignore[index]
            if any(s.sgbm for s in scored):
                series["StereoSGBM"] = [s.sgbm["bad2"] if s.sgbm else float("nan") for s in scored]
            out.insert(1 if figs else 0, F.error_per_frame([s.index for s in scored], series, "bad2",
                                                          folder / "error_per_frame.png"))
        elif frames:
            series = {"model total ms": [s.timings.get("total", float("nan")) for s in frames]}
            if any(s.latency_ms is not None for s in frames):
                series["latency ms"] = [s.latency_ms if s.latency_ms is not None else float("nan") for s in frames]
            out.append(F.error_per_frame([s.index for s in frames], series, "milliseconds",
                                         folder / "time_per_frame.png"))
        return out

    def report(self, tool: str, bag: Any, plan: FramePlan, model: dict[str, Any], wall_s: float,
               extra_frames: dict[str, Any] | None = None, notes: list[str] | None = None) -> dict[str, Any]:
        frames = sorted(self.frames, key=lambda s: s.index)
        per_step = []
        for k in range(1, self.max_steps + 1):
            key = f"step{k}"
            per_step.append({"step": k, "frames": self.pool.frames(key), "metrics": self.pool.metrics(key)})
        summary = plan.summary()
        summary.update(evaluated=len(frames), with_gt=sum(s.model is not None for s in frames),
                       rejected=self.rejected, **(extra_frames or {}))
        frame_wall = [s.timings.get("frame_wall") for s in frames]
        timings = {"model_total_ms": time_summary([s.timings.get("total") for s in frames]),
                   "stages_ms": stage_means([_stages(s) for s in frames]),
                   "sgbm_ms": time_summary([s.sgbm_ms for s in frames]),
                   "latency_ms": time_summary([s.latency_ms for s in frames]),
                   "frame_wall_ms": time_summary([x for x in frame_wall if x is not None]),
                   "wall_s": round(wall_s, 3),
                   "frames_per_second": round(len(frames) / wall_s, 3) if wall_s > 0 and frames else None}
        calibration_notes = [f"{problem} ({n} frame{'s' if n != 1 else ''}): f = t = 0 and no depth / points2 for "
                             "them" for problem, n in self.calibration_problems.items()]
        return {"tool": tool, "bag": str(bag.path), "storage": bag.storage,
                "notes": list(bag.notes) + (notes or []) + calibration_notes,
                "topics": plan.topics.as_dict(), "model": model, "mask": MASK,
                "overall": {"model": self.pool.metrics("model"), "sgbm": self.pool.metrics("sgbm")},
                "per_step": per_step,
                "frames": summary, "timings": timings, "per_frame": [s.to_dict() for s in frames]}


def _stages(score: FrameScore) -> FrameScore:
    stages = {k: v for k, v in score.timings.items() if k not in ("total", "frame_wall")}
    return FrameScore(score.index, score.stamp, score.height, score.width, timings=stages)
