"""``predict``: dense float32 disparity of the left view of one pair, written as PFM, NPY or KITTI PNG (a raw
pair is rectified first with ``--left-calibration`` / ``--right-calibration``)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..data.formats import DISPARITY_SUFFIXES, read_image, write_disparity
from ..errors import InputError
from ..model.precision import add_precision_argument


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--left", required=True, help="left rectified image (raw with --left-calibration)")
    p.add_argument("--right", required=True, help="right rectified image (raw with --right-calibration)")
    p.add_argument("--left-calibration", help="camera_calibration YAML of the left camera: the images are raw and "
                                              "are rectified with both calibrations first (needs --right-calibration)")
    p.add_argument("--right-calibration", help="camera_calibration YAML of the right camera")
    p.add_argument("--output", required=True, help="left disparity: .pfm, .npy or .png (KITTI uint16 x 256)")
    p.add_argument("--attention", help="left attention map (last step), same formats")
    p.add_argument("--right-output", help="right-view disparity, same formats")
    p.add_argument("--model", default="default", help="preset name, preset .yaml or .pt checkpoint")
    p.add_argument("--max-disparity", type=int, help="disparity range in input pixels, 16..512 (default, fast and "
                                                     "the WTA presets; the paper presets keep theirs)")
    p.add_argument("--steps", type=int, help="recurrent steps T (LRCR presets); 0 skips the refinement (the LRCR's "
                                             "input volume read out, same post-processing)")
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--threads", type=int, help="CPU threads for torch")
    add_precision_argument(p)


def _check_output(path: str | None, what: str) -> None:
    if path is None:
        return
    p = Path(path)
    if p.suffix.lower() not in DISPARITY_SUFFIXES:
        raise InputError(f"{what} {path}: unsupported format; use one of {', '.join(DISPARITY_SUFFIXES)}")
    if not p.parent.resolve().is_dir():
        raise InputError(f"{what} {path}: folder {p.parent} does not exist")


def run(args: argparse.Namespace) -> int:
    from ..pipeline import StereoPipeline

    for path, what in ((args.output, "--output"), (args.attention, "--attention"),
                       (args.right_output, "--right-output")):
        _check_output(path, what)
    left, right = read_image(args.left), read_image(args.right)
    if bool(args.left_calibration) != bool(args.right_calibration):
        raise InputError("--left-calibration and --right-calibration go together: rectifying needs both cameras")
    if args.left_calibration:
        from ..ros.rectify import Rectifier, read_calibration_yaml

        rectify = Rectifier()
        left = rectify("left", left, read_calibration_yaml(args.left_calibration))
        right = rectify("right", right, read_calibration_yaml(args.right_calibration))
    pipe = StereoPipeline.from_model(args.model, device=args.device, max_disparity=args.max_disparity,
                                     steps=args.steps, threads=args.threads, precision=args.precision)
    result = pipe(left, right, right_view=args.right_output is not None)
    write_disparity(args.output, result.disparity)
    if args.attention:
        write_disparity(args.attention, result.attention)
    if args.right_output:
        write_disparity(args.right_output, result.disparity_right)
    h, w = result.disparity.shape
    record = {"model": pipe.name, "description": pipe.describe(), "height": h, "width": w,
              "steps": result.steps_run, "max_disparity": pipe.max_disparity, "precision": pipe.precision,
              "working_scale": result.working_scale, "total_ms": result.timings["total"],
              **{f"{k}_ms": v for k, v in result.timings.items() if k != "total"}}
    print(json.dumps(record))
    return 0
