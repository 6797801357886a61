"""The ``make_bag`` command: a rosbag2 of rectified stereo frames with camera_info and ground truth.

Topics (under ``--prefix``): ``left/image_rect``, ``right/image_rect`` (rgb8, mono8 or mono16 as the data is),
``left/camera_info``, ``right/camera_info`` (plumb_bob, zero distortion, R = I, P_right[3] = -fx * baseline) and,
where the source has ground truth, ``gt/disparity`` (DisparityImage, unknown pixels at -1 below
``min_disparity = 0``). All messages of a frame share one stamp; stamps advance at ``--rate`` from
``--start-time``; the bag's log times equal the stamps.
"""
from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import messages as M
from .bag_writer import STORAGES, BagWriter
from .frame_sources import (SourceFrame, dataset_frames, pair_frames, sample_frames, scale_frame,
                            synthetic_frames)
from .staged_output import StagedOutput

SOURCES = ("pairs", "sample", "synthetic", "kitti2015", "sceneflow", "middlebury2014")
DEFAULT_START_TIME = 1_700_000_000.0  # a fixed epoch second, so the same command writes the same bag
IMAGE_FORMATS = ("raw", "png", "jpeg")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--source", required=True, choices=SOURCES, help="where the frames come from")
    p.add_argument("--output", required=True, help="bag folder to create (BAG/BAG.mcap or .db3 + metadata.yaml)")
    p.add_argument("--storage", default="mcap", choices=STORAGES, help="rosbag2 storage plugin (default mcap)")
    p.add_argument("--prefix", default="", help="topic namespace, e.g. /robot/stereo (default: none)")
    p.add_argument("--rate", type=float, default=1.0, help="frames per second of the stamps (default 1)")
    p.add_argument("--start-time", type=float, default=DEFAULT_START_TIME,
                   help=f"stamp of the first frame, seconds since the epoch (default {DEFAULT_START_TIME:.0f})")
    p.add_argument("--frames", type=int, help="at most this many frames (synthetic: this many, default 10)")
    p.add_argument("--resize", type=float, default=1.0,
                   help="scale images, ground truth and calibration by this factor (e.g. 0.25 for full-size "
                   "Middlebury, as scikit-image's Motorcycle); default 1")
    p.add_argument("--overwrite", action="store_true", help="replace --output if it exists")
    p.add_argument("--image-format", default="raw", choices=IMAGE_FORMATS,
                   help="raw: sensor_msgs/Image on left/image_rect; png or jpeg: sensor_msgs/CompressedImage on "
                        "left/image_rect/compressed, as image_transport's compressed plugin records them")
    g = p.add_argument_group("pairs (--source pairs)")
    g.add_argument("--left-glob", help="left images, e.g. 'DIR/*_left.png' (matched to the right in sorted order)")
    g.add_argument("--right-glob", help="right images")
    g.add_argument("--gt-glob", help="optional left ground-truth disparities (PFM, NPY or KITTI PNG)")
    g = p.add_argument_group("calibration (required for pairs; overrides a dataset's own)")
    g.add_argument("--fx", type=float, help="focal length in pixels")
    g.add_argument("--baseline", type=float, help="baseline in metres")
    g.add_argument("--cx", type=float, help="principal point x (default: image centre)")
    g.add_argument("--cy", type=float, help="principal point y (default: image centre)")
    g.add_argument("--doffs", type=float, default=0.0,
                   help="x difference of the principal points, cx_right - cx (Middlebury's doffs; default 0)")
    g = p.add_argument_group("datasets and generator")
    g.add_argument("--root", help="dataset folder (kitti2015, sceneflow, middlebury2014)")
    g.add_argument("--split", help="dataset split, where the reader has one")
    g.add_argument("--seed", type=int, default=0, help="generator seed (synthetic, sample)")
    g.add_argument("--height", type=int, default=240, help="synthetic image height")
    g.add_argument("--width", type=int, default=320, help="synthetic image width")
    g.add_argument("--max-disparity", type=int, default=48, help="synthetic disparity range")


@dataclass
class BagSummary:
    path: Path
    frames: int
    with_gt: int
    topics: dict[str, str]
    storage: str


def topic_names(prefix: str, image_format: str = "raw") -> dict[str, str]:
    """Absolute topic names under a namespace prefix; compressed images on ``<image topic>/compressed``."""
    ns = M.namespace(prefix)
    suffix = "" if image_format == "raw" else "/compressed"
    return {role: f"{ns}/{name}" + (suffix if role in ("left", "right") else "")
            for role, name in M.STREAM_TOPICS.items()}


def frame_messages(frame: SourceFrame, stamp: int, names: dict[str, str], image_format: str = "raw"
                   ) -> Iterator[tuple[str, object]]:
    """(topic, message) of one frame: both camera_infos, both images (Image, or CompressedImage for
    ``image_format`` png / jpeg), and ground truth if there is some."""
    left, right = M.as_publishable(frame.left), M.as_publishable(frame.right)
    if left.shape != right.shape or left.dtype != right.dtype:
        raise InputError(f"frame {frame.name or stamp}: left {left.shape} {left.dtype} and right {right.shape} "
                         f"{right.dtype} differ")
    h, w = left.shape[:2]
    camera = frame.camera.centred(h, w)
    yield names["left_info"], M.camera_info_message(camera, "left", h, w, stamp, M.LEFT_FRAME)
    yield names["right_info"], M.camera_info_message(camera, "right", h, w, stamp, M.RIGHT_FRAME)
    for role, pixels, frame_id in (("left", left, M.LEFT_FRAME), ("right", right, M.RIGHT_FRAME)):
        yield names[role], (M.image_message(pixels, stamp, frame_id) if image_format == "raw"
                            else M.compressed_image_message(pixels, stamp, frame_id, image_format))
    if frame.disparity is not None and frame.valid is not None:
        gt = np.asarray(frame.disparity, np.float32)
        if gt.shape != (h, w):
            raise InputError(f"frame {frame.name or stamp}: ground truth is {gt.shape[1]}x{gt.shape[0]} but the "
                             f"images are {w}x{h}")
        valid = np.asarray(frame.valid, bool)
        top = frame.max_disparity or (float(np.ceil(gt[valid].max())) if valid.any() else 0.0)
        yield names["gt"], M.gt_disparity_message(gt, valid, stamp, M.LEFT_FRAME, camera.stereo(), top)


def write_bag(frames: Iterable[SourceFrame], output: str | Path, storage: str = "mcap", prefix: str = "",
              rate: float = 1.0, start_time: float = DEFAULT_START_TIME, max_frames: int | None = None,
              overwrite: bool = False, progress: bool = False, image_format: str = "raw") -> BagSummary:
    """Write frames into a new bag (built aside and moved into place whole)."""
    if image_format not in IMAGE_FORMATS:
        raise InputError(f"--image-format must be one of {', '.join(IMAGE_FORMATS)}, got {image_format!r}")
    if not rate > 0 or not math.isfinite(rate):
        raise InputError(f"--rate must be a positive number of frames per second, got {rate}")
    if max_frames is not None and max_frames < 1:
        raise InputError(f"--frames must be at least 1, got {max_frames}")
    names = topic_names(prefix, image_format)
    start_ns = int(round(start_time * 1e9))
    period_ns = 1e9 / rate
    staged = StagedOutput(output, overwrite, "--output")
    n = n_gt = 0
    written: dict[str, str] = {}
    with staged:
        with BagWriter(staged.work, storage) as bag:
            for frame in frames:
                if max_frames is not None and n >= max_frames:
                    break
                stamp = start_ns + int(round(n * period_ns))
                for topic, msg in frame_messages(frame, stamp, names, image_format):
                    bag.write(topic, msg, stamp)
                    written[topic] = msg.__msgtype__  # type: ignore[attr-defined]
                n += 1
                n_gt += frame.disparity is not None
                if progress:
                    print(f"\rmake_bag: {n} frames", end="", file=sys.stderr, flush=True)
            if n == 0:
                raise InputError("the source gave no frames")
        if progress:
            print(file=sys.stderr)
        final = staged.commit()
    return BagSummary(final, n, n_gt, written, storage)


def _camera(args: argparse.Namespace) -> M.CameraModel | None:
    """The calibration given on the command line (principal point NaN = image centre), or None."""
    if args.fx is None and args.baseline is None:
        return None
    if args.fx is None or args.baseline is None or not args.fx > 0 or not args.baseline > 0:
        raise InputError("give both --fx (pixels) and --baseline (metres), both positive")
    nan = float("nan")
    return M.CameraModel(args.fx, nan if args.cx is None else args.cx, nan if args.cy is None else args.cy,
                         args.baseline, args.doffs)


def frames_for(args: argparse.Namespace) -> Iterable[SourceFrame]:
    camera = _camera(args)
    if args.source == "pairs":
        if not args.left_glob or not args.right_glob:
            raise InputError("--source pairs needs --left-glob and --right-glob")
        if camera is None:
            raise InputError("--source pairs needs the calibration: --fx F --baseline B [--cx CX --cy CY]")
        return pair_frames(args.left_glob, args.right_glob, camera, args.gt_glob)
    if args.source == "sample":
        return sample_frames(args.seed)
    if args.source == "synthetic":
        return synthetic_frames(args.frames or 10, args.seed, args.height, args.width, args.max_disparity, camera)
    return dataset_frames(args.source, args.root, camera, args.split)


def run(args: argparse.Namespace) -> int:
    if not 0.05 <= args.resize <= 1.0:
        raise InputError(f"--resize must be in [0.05, 1], got {args.resize}")
    frames = frames_for(args)
    if args.resize != 1.0:
        frames = (scale_frame(f, args.resize) for f in frames)
    summary = write_bag(frames, args.output, args.storage, args.prefix, args.rate, args.start_time,
                        args.frames, args.overwrite, progress=sys.stderr.isatty(), image_format=args.image_format)
    print(f"make_bag: wrote {summary.frames} frames ({summary.with_gt} with ground truth) to {summary.path} "
          f"[{summary.storage}]")
    for topic, msgtype in summary.topics.items():
        print(f"  {topic}  {msgtype}")
    return 0
