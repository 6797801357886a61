"""Where ``make_bag`` gets its frames: image pairs on disk, the built-in sample, the generator, the datasets.

Every source yields :class:`SourceFrame` objects (images as the data has them, ground truth with its own valid
mask, a calibration); :mod:`.make_bag` turns them into messages.
"""
from __future__ import annotations

import glob
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.resize import ground_truth_at
from ..errors import InputError
from .messages import UNCALIBRATED, CameraModel

# Middlebury 2014 "Motorcycle" as scikit-image ships it (741x500, a quarter of the full 2964x1988): the
# calibration its docstring gives for the down-sampled images (calib.txt / 4): fx 994.978 px, cx 311.193,
# cy 254.877, doffs 31.086 (so the right principal point is at 342.279), baseline 193.001 mm.
MOTORCYCLE_CAMERA = CameraModel(fx=994.978, cx=311.193, cy=254.877, baseline=0.193001, doffs=31.086)

SAMPLE_MOTORCYCLE_FRAMES = 2
SAMPLE_SYNTHETIC_FRAMES = 6
SAMPLE_SYNTHETIC_SIZE = (240, 320)
SAMPLE_SYNTHETIC_MAX_DISPARITY = 48


@dataclass
class SourceFrame:
    """One pair to write: images, optional ground truth (0 and ``valid`` False where unknown), calibration."""

    left: np.ndarray
    right: np.ndarray
    camera: CameraModel
    disparity: np.ndarray | None = None
    valid: np.ndarray | None = None
    name: str = ""
    max_disparity: float | None = None


def camera_from_calibration(calibration: dict | None, override: CameraModel | None = None) -> CameraModel:
    """A :class:`CameraModel` from a StereoSample's ``calibration`` dict (fx, cx, cy, baseline and optionally
    cx_right or doffs); ``override`` (from the command line) wins."""
    if override is not None:
        return override
    if not calibration:
        return UNCALIBRATED
    nan = float("nan")
    cx, cy = float(calibration.get("cx", nan)), float(calibration.get("cy", nan))
    doffs = calibration.get("doffs")
    if doffs is None and calibration.get("cx_right") is not None:
        doffs = float(calibration["cx_right"]) - cx
    return CameraModel(float(calibration["fx"]), cx, cy, float(calibration["baseline"]), float(doffs or 0.0))


def frame_from_sample(sample, override: CameraModel | None = None) -> SourceFrame:  # noqa: ANN001 - StereoSample
    gt = sample.disparity if getattr(sample, "has_ground_truth", sample.disparity is not None) else None
    return SourceFrame(sample.left, sample.right, camera_from_calibration(sample.calibration, override),
                       gt, sample.valid if gt is not None else None, sample.name, sample.max_disparity)


def scale_frame(frame: SourceFrame, factor: float) -> SourceFrame:
    """The frame resized by ``factor`` (images by area averaging, ground truth by nearest neighbour with its
    values times ``factor``), its calibration scaled to match (fx, doffs times ``factor``; principal point
    ``(c + 0.5) * factor - 0.5``, pixel centres kept)."""
    import cv2

    if factor == 1.0:
        return frame
    h, w = frame.left.shape[:2]
    size = (max(12, round(w * factor)), max(12, round(h * factor)))
    left = cv2.resize(frame.left, size, interpolation=cv2.INTER_AREA)
    right = cv2.resize(frame.right, size, interpolation=cv2.INTER_AREA)
    disp = valid = None
    if frame.disparity is not None and frame.valid is not None:
        disp, valid = ground_truth_at(np.asarray(frame.disparity, np.float32), frame.valid, size[::-1], factor)
        disp = np.where(valid, disp, 0).astype(np.float32)
    cam = frame.camera
    if cam.calibrated:
        cam = CameraModel(cam.fx * factor, (cam.cx + 0.5) * factor - 0.5, (cam.cy + 0.5) * factor - 0.5,
                          cam.baseline, cam.doffs * factor)
    top = None if frame.max_disparity is None else frame.max_disparity * factor
    return SourceFrame(left, right, cam, disp, valid, frame.name, top)


# -- image pairs --------------------------------------------------------------------------------------------
def match_pairs(left_glob: str, right_glob: str) -> list[tuple[Path, Path]]:
    """Files of the two globs, each sorted, matched one to one; :class:`InputError` when the counts differ."""
    lefts, rights = sorted(glob.glob(left_glob)), sorted(glob.glob(right_glob))
    if not lefts:
        raise InputError(f"--left-glob {left_glob!r} matches no file")
    if not rights:
        raise InputError(f"--right-glob {right_glob!r} matches no file")
    if len(lefts) != len(rights):
        raise InputError(f"--left-glob matches {len(lefts)} files but --right-glob matches {len(rights)}; "
                         "pairs are matched in sorted order, so both must match the same number")
    overlap = set(lefts) & set(rights)
    if overlap:
        raise InputError(f"--left-glob and --right-glob both match {sorted(overlap)[0]}")
    return [(Path(a), Path(b)) for a, b in zip(lefts, rights)]


def pair_frames(left_glob: str, right_glob: str, camera: CameraModel, gt_glob: str | None = None
                ) -> Iterator[SourceFrame]:
    """Frames from image files, with optional ground truth files (PFM, NPY or KITTI PNG, matched in sorted
    order; 0 or non-finite = unknown)."""
    from ..data.formats import read_disparity, read_image

    pairs = match_pairs(left_glob, right_glob)
    gts = sorted(glob.glob(gt_glob)) if gt_glob else []
    if gt_glob and len(gts) != len(pairs):
        raise InputError(f"--gt-glob matches {len(gts)} files but there are {len(pairs)} pairs")
    for i, (lp, rp) in enumerate(pairs):
        left, right = read_image(lp), read_image(rp)
        if left.shape[:2] != right.shape[:2]:
            raise InputError(f"{lp.name} is {left.shape[1]}x{left.shape[0]} but {rp.name} is "
                             f"{right.shape[1]}x{right.shape[0]}")
        h, w = left.shape[:2]
        disp = valid = None
        if gts:
            disp = np.asarray(read_disparity(gts[i]), np.float32)
            if disp.shape != (h, w):
                raise InputError(f"ground truth {gts[i]} is {disp.shape[1]}x{disp.shape[0]} but {lp.name} is "
                                 f"{w}x{h}")
            valid = np.isfinite(disp) & (disp > 0)
            disp = np.where(valid, disp, 0).astype(np.float32)
        yield SourceFrame(left, right, camera, disp, valid, lp.stem)


# -- generated and built-in ---------------------------------------------------------------------------------
def synthetic_frames(n_frames: int, seed: int, height: int, width: int, max_disparity: int,
                     camera: CameraModel | None = None) -> Iterator[SourceFrame]:
    """A moving synthetic sequence (exact ground truth) from :mod:`lrcr_ros.data.synthetic`."""
    from ..data.synthetic import SyntheticConfig, generate_sequence

    cfg = SyntheticConfig(height=height, width=width, max_disparity=max_disparity)
    for sample in generate_sequence(seed, n_frames, cfg):
        frame = frame_from_sample(sample, camera)
        if frame.max_disparity is None:
            frame.max_disparity = float(max_disparity)
        yield frame


def motorcycle_frames(n_frames: int) -> Iterator[SourceFrame]:
    """The Motorcycle pair, ``n_frames`` times, with the calibration above (and the reader's, if it has one)."""
    from ..data.datasets import Motorcycle

    sample = Motorcycle()[0]
    frame = frame_from_sample(sample)
    if not frame.camera.calibrated:
        frame.camera = MOTORCYCLE_CAMERA
    for i in range(n_frames):
        yield SourceFrame(frame.left, frame.right, frame.camera, frame.disparity, frame.valid,
                          f"motorcycle_{i}", frame.max_disparity)


def sample_frames(seed: int = 0) -> Iterator[SourceFrame]:
    """The built-in sample: the Motorcycle pair a few times, then a short synthetic moving sequence."""
    yield from motorcycle_frames(SAMPLE_MOTORCYCLE_FRAMES)
    h, w = SAMPLE_SYNTHETIC_SIZE
    yield from synthetic_frames(SAMPLE_SYNTHETIC_FRAMES, seed, h, w, SAMPLE_SYNTHETIC_MAX_DISPARITY)


def dataset_frames(kind: str, root: str | None, camera: CameraModel | None, split: str | None = None
                   ) -> Iterator[SourceFrame]:
    """Frames of a dataset reader (``kitti2015``, ``sceneflow``, ``middlebury2014``) in index order."""
    from ..data import datasets

    if root is None:
        raise InputError(f"--source {kind} needs --root (the dataset folder)")
    if not Path(root).is_dir():
        raise InputError(f"--root {root} is not a folder")
    options: dict[str, str] = {}
    if split:
        if kind not in ("kitti2015", "sceneflow"):
            raise InputError(f"--split applies to kitti2015 (training/testing) and sceneflow (its subset), not {kind}")
        options = {"split": split} if kind == "kitti2015" else {"subset": split}
    dataset = datasets.open_dataset(kind, root, **options)
    if len(dataset) == 0:
        raise InputError(f"no {kind} frames found under {root}")
    for i in range(len(dataset)):
        yield frame_from_sample(dataset[i], camera)
