"""The ``bag_eval`` command: a bag through :class:`StereoPipeline` offline (no DDS) -- output bag, report, figures.

DIR/bag holds what the node would publish for each frame (``disparity``, ``attention``, ``right/disparity``,
``right/attention``, and ``depth`` when calibrated, in the input's namespace, same types, stamps and frame ids);
DIR/report.json and DIR/report.md hold metrics per frame, overall and per recurrent step, StereoSGBM on the same
frames, frame counts and timings; DIR/*.png the figures. DIR is written aside and moved into place at the end.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..ros.outputs import FrameIds, PipelineFacts, disparity_fields
from .bag_writer import STORAGES, BagWriter
from .figures import pick_frames, write_figures
from .node_outputs import evaluated_disparity, node_messages
from .report import build_report, finish_run, print_summary, progress_bar
from .scoring import RunScores
from .staged_output import StagedOutput
from .stereo_frames import Frame, Topics, add_topic_arguments, iter_frames, open_stream, topic_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bag", required=True, help="rosbag2 folder (mcap or sqlite3), or a single .mcap / .db3 file")
    p.add_argument("--output", required=True, help="folder for bag/, report.json, report.md and figures")
    add_topic_arguments(p)
    p.add_argument("--model", default="default", help="preset name, preset .yaml or .pt checkpoint")
    p.add_argument("--steps", type=int, help="recurrent steps T (LRCR presets; 0: the refinement skipped)")
    p.add_argument("--max-disparity", type=int, help="disparity range in input pixels, 16..512 (default, fast, WTA "
                                                     "presets)")
    p.add_argument("--frames", type=int, help="evaluate only the first N frames")
    p.add_argument("--figure-frames", help="comma-separated frame indices for the montage (default: first, "
                   "middle, last)")
    p.add_argument("--no-sgbm", action="store_true", help="skip the StereoSGBM reference")
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--threads", type=int, help="CPU threads for torch")
    p.add_argument("--storage", default="mcap", choices=STORAGES, help="storage of the output bag")
    p.add_argument("--overwrite", action="store_true", help="replace --output if it exists")


def model_info(pipe: Any, fields: Any) -> dict[str, Any]:
    """The report's ``model``: the pipeline's name and range and its messages' disparity fields."""
    return {"name": pipe.name, "description": pipe.describe(), "learned": bool(pipe.is_learned),
            "max_disparity": pipe.max_disparity, "steps": pipe.steps if pipe.is_learned else 1,
            "delta_d": fields.delta_d, "min_disparity": fields.min_disparity,
            "message_max_disparity": fields.max_disparity}


def evaluate_bag(bag_path: str | Path, output: str | Path, *, model: str = "default", steps: int | None = None,
                 max_disparity: int | None = None, frames: int | None = None, figure_frames: str | None = None,
                 sgbm: bool = True, device: str = "cpu", threads: int | None = None, storage: str = "mcap",
                 overwrite: bool = False, progress: bool = True, rectify: bool = False,
                 **topics_given: str | None) -> dict[str, Any]:
    """Run bag_eval; returns the report (also written to ``output``). ``rectify``: the images are raw and are
    rectified by their camera_info first."""
    from ..pipeline import StereoPipeline

    staged = StagedOutput(output, overwrite, "--output")
    with staged:
        bag, topics, plan = open_stream(bag_path, frames, rectify, **topics_given)
        with bag:
            pipe = StereoPipeline.from_model(model, device=device, max_disparity=max_disparity, steps=steps,
                                             threads=threads)
            fields = disparity_fields(PipelineFacts.of(pipe, *plan.sizes[plan.stamps[0]]))  # the report's
            scores = RunScores(fields.max_disparity, pick_frames(figure_frames, len(plan.stamps)), sgbm)
            staged.work.mkdir(parents=True)
            start = time.perf_counter()
            with BagWriter(staged.work / "bag", storage) as out, \
                    progress_bar(len(plan.stamps), progress, "bag_eval") as bar:
                for frame in iter_frames(bag, plan):
                    _evaluate_frame(pipe, frame, topics, scores, out)
                    bar.update(1)
            wall = time.perf_counter() - start
            if not scores.frames:
                raise InputError(f"no frame of {bag.path} could be evaluated: "
                                 + "; ".join(r["reason"] for r in scores.rejected[:3]))
            figures = write_figures(staged.work, scores.figure_frames, scores.frames, scores.max_disparity)
            report = build_report("bag_eval", bag, plan, scores, model_info(pipe, fields), wall)
        return finish_run(report, staged, figures)


def _evaluate_frame(pipe: Any, frame: Frame, topics: Topics, scores: RunScores, out: BagWriter) -> None:
    """One frame: the pipeline, the node's messages into the output bag, the scores (with the disparity fields
    of the frame's size, as the node's)."""
    t0 = time.perf_counter()
    if frame.error:
        scores.reject(frame, frame.error)
        return
    try:
        result = pipe(frame.left, frame.right, channel_order=frame.channel_order, keep_steps=True, right_view=True)
    except InputError as exc:
        scores.reject(frame, str(exc))
        return
    facts = PipelineFacts.of(pipe, *result.disparity.shape[:2])
    fields = disparity_fields(facts)
    for topic, msg in node_messages(result, facts, frame.calibration, frame.stamp,
                                    FrameIds(frame.left_frame_id, frame.right_frame_id), topics.namespace):
        out.write(topic, msg, frame.stamp)
    step_maps = [evaluated_disparity(s.disparity, fields) for s in result.steps]
    score = scores.add(frame, evaluated_disparity(result.disparity, fields), result.attention, step_maps,
                       result.timings, result.steps_run)
    score.timings["frame_wall"] = round((time.perf_counter() - t0) * 1000.0, 2)


def run(args: argparse.Namespace) -> int:
    report = evaluate_bag(args.bag, args.output, model=args.model, steps=args.steps,
                          max_disparity=args.max_disparity, frames=args.frames,
                          figure_frames=args.figure_frames, sgbm=not args.no_sgbm, device=args.device,
                          threads=args.threads, storage=args.storage, overwrite=args.overwrite,
                          progress=True, **topic_args(args))
    print_summary(report, Path(args.output))
    return 0
