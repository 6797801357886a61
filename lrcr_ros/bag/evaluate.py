"""``bag_eval``: a bag through :class:`StereoPipeline` offline (no DDS) -- output bag, report, figures.

DIR/bag holds what the node would publish for each frame (``disparity``, ``attention``, ``right/disparity``,
``right/attention``, and ``depth`` when calibrated, in the input's namespace, same types, stamps and frame ids);
DIR/report.json and DIR/report.md hold metrics per frame, overall and per recurrent step, StereoSGBM on the same
frames, frame counts and timings; DIR/*.png the figures. DIR is written aside and moved into place at the end.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..ros.outputs import FrameIds, PipelineFacts, disparity_fields
from .figures import pick_frames
from .node_outputs import evaluated_disparity, node_messages
from .output import STORAGES, BagWriter, StagedOutput
from .reader import FramePlan, Topics, iter_frames, plan_frames, resolve_topics
from .recorder import RunRecorder
from .report import headline, write_reports
from .source import BagSource, open_bag


def add_topic_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--left-topic", help="left image topic (default: the bag's .../left/image_rect)")
    p.add_argument("--right-topic", help="right image topic (default: the left one's right/image_rect sibling)")
    p.add_argument("--gt-topic", help="ground truth DisparityImage (default: .../gt/disparity if present)")
    p.add_argument("--left-info-topic", help="left camera_info (default: .../left/camera_info if present)")
    p.add_argument("--right-info-topic", help="right camera_info (default: .../right/camera_info if present)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bag", required=True, help="rosbag2 folder (mcap or sqlite3), or a single .mcap / .db3 file")
    p.add_argument("--output", required=True, help="folder for bag/, report.json, report.md and figures")
    add_topic_arguments(p)
    p.add_argument("--model", default="default", help="preset name, preset .yaml or .pt checkpoint")
    p.add_argument("--steps", type=int, help="recurrent steps T (LRCR presets; 0: the refinement skipped)")
    p.add_argument("--max-disparity", type=int, help="disparity range in input pixels, 16..256 (default, fast, WTA "
                                                     "presets)")
    p.add_argument("--frames", type=int, help="evaluate only the first N frames")
    p.add_argument("--figure-frames", help="comma-separated frame indices for the montage (default: first, "
                   "middle, last)")
    p.add_argument("--no-sgbm", action="store_true", help="skip the StereoSGBM reference")
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--threads", type=int, help="CPU threads for torch")
    p.add_argument("--storage", default="mcap", choices=STORAGES, help="storage of the output bag")
    p.add_argument("--overwrite", action="store_true", help="replace --output if it exists")


def open_stream(bag_path: str | Path, frames: int | None, **topic_args: str | None
                ) -> tuple[BagSource, Topics, FramePlan]:
    """Open a bag, choose its topics and plan its frames; :class:`InputError` when there is nothing to run."""
    if frames is not None and frames < 1:
        raise InputError(f"--frames must be at least 1, got {frames}")
    bag = open_bag(bag_path)
    try:
        topics = resolve_topics(bag, **topic_args)
        plan = plan_frames(bag, topics, frames)
    except BaseException:
        bag.close()
        raise
    if not plan.stamps:
        bag.close()
        raise InputError(f"bag {bag.path} has no left/right pair with equal header stamps on {topics.left} "
                         f"({plan.left_count} images) and {topics.right} ({plan.right_count} images)")
    return bag, topics, plan


def model_info(pipe: Any, fields: Any) -> dict[str, Any]:
    return {"name": pipe.name, "description": pipe.describe(), "learned": bool(pipe.is_learned),
            "max_disparity": pipe.max_disparity, "steps": pipe.steps if pipe.is_learned else 1,
            "delta_d": fields.delta_d, "min_disparity": fields.min_disparity,
            "message_max_disparity": fields.max_disparity}


def _progress(total: int, enabled: bool, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc=desc, disable=not enabled, file=sys.stderr, dynamic_ncols=True)


def evaluate_bag(bag_path: str | Path, output: str | Path, *, model: str = "default", steps: int | None = None,
                 max_disparity: int | None = None, frames: int | None = None, figure_frames: str | None = None, sgbm: bool = True,
                 device: str = "cpu", threads: int | None = None, storage: str = "mcap", overwrite: bool = False,
                 progress: bool = True, **topic_args: str | None) -> dict[str, Any]:
    """Run bag_eval; returns the report (also written to ``output``)."""
    from ..pipeline import StereoPipeline

    staged = StagedOutput(output, overwrite, "--output")
    with staged:
        bag, topics, plan = open_stream(bag_path, frames, **topic_args)
        with bag:
            pipe = StereoPipeline.from_model(model, device=device, max_disparity=max_disparity, steps=steps,
                                             threads=threads)
            fields = disparity_fields(PipelineFacts.of(pipe))
            recorder = RunRecorder(fields.max_disparity, pick_frames(figure_frames, len(plan.stamps)), sgbm)
            staged.work.mkdir(parents=True)
            start = time.perf_counter()
            with BagWriter(staged.work / "bag", storage) as out, \
                    _progress(len(plan.stamps), progress, "bag_eval") as bar:
                for frame in iter_frames(bag, plan):
                    _evaluate_frame(pipe, fields, frame, topics, recorder, out)
                    bar.update(1)
            wall = time.perf_counter() - start
            if not recorder.frames:
                raise InputError(f"no frame of {bag.path} could be evaluated: "
                                 + "; ".join(r["reason"] for r in recorder.rejected[:3]))
            figures = recorder.write_figures(staged.work)
            report = recorder.report("bag_eval", bag, plan, model_info(pipe, fields), wall)
        final = staged.final
        report["output_bag"] = str(final / "bag")
        report["figures"] = [str(final / p.name) for p in figures]
        write_reports(report, staged.work)
        staged.commit()
    return report


def _evaluate_frame(pipe: Any, fields: Any, frame: Any, topics: Topics, recorder: RunRecorder, out: BagWriter
                    ) -> None:
    """One frame: the pipeline, the node's messages into the output bag, the scores."""
    t0 = time.perf_counter()
    if frame.error:
        recorder.reject(frame, frame.error)
        return
    try:
        result = pipe(frame.left, frame.right, channel_order=frame.channel_order, keep_steps=True, right_view=True)
    except InputError as exc:
        recorder.reject(frame, str(exc))
        return
    for topic, msg in node_messages(result, PipelineFacts.of(pipe), frame.calibration, frame.stamp,
                                    FrameIds(frame.left_frame_id, frame.right_frame_id), topics.namespace):
        out.write(topic, msg, frame.stamp)
    step_maps = [evaluated_disparity(s.disparity, fields) for s in result.steps]
    score = recorder.add(frame, evaluated_disparity(result.disparity, fields), result.attention, step_maps,
                         result.timings, result.steps_run)
    score.timings["frame_wall"] = round((time.perf_counter() - t0) * 1000.0, 2)


def print_summary(report: dict[str, Any], output: Path) -> None:
    f = report["frames"]
    print(f"{report['tool']}: {f['evaluated']} frames ({f['with_gt']} with ground truth) of {report['bag']}")
    for note in report.get("notes", []):
        print(f"  note: {note}")
    if f["left_without_partner"] or f["right_without_partner"]:
        print(f"  skipped: {f['left_without_partner']} left and {f['right_without_partner']} right images without "
              "a partner of equal stamp")
    if f["rejected"]:
        print(f"  rejected: {len(f['rejected'])} frames (first: {f['rejected'][0]['reason']})")
    print(headline(report))
    print(f"  output bag: {report['output_bag']}")
    print(f"  report:     {output / 'report.md'} (and report.json)")
    if report.get("figures"):
        print(f"  figures:    {', '.join(Path(p).name for p in report['figures'])} in {output}")


def topic_args(args: argparse.Namespace) -> dict[str, str | None]:
    return {"left": args.left_topic, "right": args.right_topic, "gt": args.gt_topic,
            "left_info": args.left_info_topic, "right_info": args.right_info_topic}


def run(args: argparse.Namespace) -> int:
    report = evaluate_bag(args.bag, args.output, model=args.model, steps=args.steps,
                          max_disparity=args.max_disparity, frames=args.frames,
                          figure_frames=args.figure_frames, sgbm=not args.no_sgbm, device=args.device,
                          threads=args.threads, storage=args.storage, overwrite=args.overwrite,
                          progress=True, **topic_args(args))
    print_summary(report, Path(args.output))
    return 0
