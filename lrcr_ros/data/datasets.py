"""Readers for real stereo datasets in their published on-disk layouts, plus the Motorcycle evaluation pair.

Each reader is a torchvision-style dataset: ``len(ds)`` and ``ds[i] -> StereoSample``. Nothing is downloaded and
no dataset root is built in: pass the folder you unpacked the set into. Anything missing is an
:class:`~lrcr_ros.errors.InputError` that names the file or folder that is not there.
"""
from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from .formats import read_image, read_kitti_disparity, read_pfm
from .sample import StereoSample

IMAGE_SUFFIXES = (".png", ".webp", ".jpg", ".jpeg", ".ppm")


def _require_dir(path: Path, what: str) -> Path:
    if not path.is_dir():
        raise InputError(f"{what} not found: {path} is not a folder")
    return path


def _require_file(path: Path, what: str) -> Path:
    if not path.is_file():
        raise InputError(f"{what} not found: {path}")
    return path


def _known(disparity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(disparity with unknown values set to 0, valid mask): unknown = non-finite (PFM inf/nan) or negative."""
    valid = np.isfinite(disparity) & (disparity >= 0)
    return np.where(valid, disparity, 0).astype(np.float32), valid


def _check_index(index: int, n: int, name: str) -> int:
    if not -n <= index < n:
        raise IndexError(f"{name}: index {index} out of range for {n} samples")
    return index % n


# ----------------------------------------------------------------------------------------------------- KITTI 2015
def read_kitti_calibration(path: Path) -> dict | None:
    """fx, cx, cy and baseline (m) from a KITTI ``calib_cam_to_cam`` file (P_rect_02 / P_rect_03); None if absent."""
    if not path.is_file():
        return None
    rows = {}
    for line in path.read_text().splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("P_rect_02", "P_rect_03"):
            rows[key.strip()] = np.array([float(v) for v in value.split()]).reshape(3, 4)
    if len(rows) != 2:
        raise InputError(f"{path}: expected P_rect_02 and P_rect_03 lines of a KITTI calib_cam_to_cam file")
    p2, p3 = rows["P_rect_02"], rows["P_rect_03"]
    fx = float(p2[0, 0])
    return {"fx": fx, "cx": float(p2[0, 2]), "cy": float(p2[1, 2]), "baseline": float(p2[0, 3] - p3[0, 3]) / fx}


class KITTI2015:
    """KITTI 2015 stereo: ``<root>/<split>/image_2/NNNNNN_10.png`` (left), ``image_3`` (right),
    ``disp_occ_0`` (all labelled pixels, the ALL mask) and ``disp_noc_0`` (non-occluded, the NOC mask), uint16 PNG
    disparity / 256 with 0 = unknown. The ``testing`` split has no ground truth. ``calib_cam_to_cam/NNNNNN.txt``
    (from the calibration download), when present, gives the calibration.
    ``root`` may also be the split folder itself.
    """

    def __init__(self, root: str | os.PathLike, split: str = "training"):
        if split not in ("training", "testing"):
            raise InputError(f"KITTI 2015 split must be 'training' or 'testing', not {split!r}")
        root = Path(root)
        _require_dir(root, "KITTI 2015 root")
        base = root if (root / "image_2").is_dir() else root / split
        self.root, self.split, self.base = root, split, base
        left_dir = _require_dir(base / "image_2", f"KITTI 2015 {split} left images (image_2)")
        _require_dir(base / "image_3", f"KITTI 2015 {split} right images (image_3)")
        self.frames = sorted(p.name for p in left_dir.glob("*_10.png"))
        if not self.frames:
            raise InputError(f"no KITTI 2015 frames (*_10.png) in {left_dir}")
        self.has_ground_truth = split == "training" or (base / "disp_occ_0").is_dir()
        if self.has_ground_truth:
            _require_dir(base / "disp_occ_0", "KITTI 2015 ground truth (disp_occ_0)")

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> StereoSample:
        frame = self.frames[_check_index(index, len(self), "KITTI2015")]
        base = self.base
        left = read_image(base / "image_2" / frame)
        right = read_image(_require_file(base / "image_3" / frame, "KITTI 2015 right image"))
        sample = StereoSample(left=left, right=right, name=f"kitti2015/{self.split}/{frame[:-4]}",
                              calibration=read_kitti_calibration(base / "calib_cam_to_cam" / f"{frame[:6]}.txt"))
        if self.has_ground_truth:
            disparity, valid = read_kitti_disparity(base / "disp_occ_0" / frame)
            sample.disparity, sample.valid = disparity, valid
            noc_path = base / "disp_noc_0" / frame
            if noc_path.is_file():
                sample.valid_noc = read_kitti_disparity(noc_path)[1] & valid
        return sample

    def __repr__(self) -> str:
        return f"KITTI2015({str(self.root)!r}, split={self.split!r}) with {len(self)} pairs"


# ------------------------------------------------------------------------------------------------------ Scene Flow
SCENE_FLOW_SETS = ("FlyingThings3D", "Monkaa", "Driving")


class SceneFlow:
    """Scene Flow (FlyingThings3D, Monkaa, Driving): ``<set>/<pass_name>/<...>/left/NNNN.png`` with ``right/``
    beside it, and ``<set>/disparity/<...>/{left,right}/NNNN.pfm`` with the same nesting (FlyingThings3D:
    ``TRAIN/A/0000``; Monkaa: ``<scene>``; Driving: ``15mm_focallength/scene_forwards/fast``). The nesting is
    walked, not assumed.

    ``root`` is one set's folder (holding ``pass_name`` and ``disparity``) or a folder holding several of
    ``FlyingThings3D``, ``Monkaa``, ``Driving``. ``subset`` narrows the walk: a path inside the pass folder
    (``"TRAIN"``, ``"TEST/A"``, ``"15mm_focallength"``), optionally starting with a set name
    (``"FlyingThings3D/TRAIN"``).
    """

    def __init__(self, root: str | os.PathLike, pass_name: str = "frames_cleanpass", subset: str | None = None):
        root = Path(root)
        _require_dir(root, "Scene Flow root")
        self.root, self.pass_name, self.subset = root, pass_name, subset
        parts = [p for p in Path(subset).parts] if subset else []
        if (root / pass_name).is_dir():
            sets = [root]
        else:
            names = [n for n in SCENE_FLOW_SETS if (root / n / pass_name).is_dir()]
            if parts and parts[0] in SCENE_FLOW_SETS:
                names = [n for n in names if n == parts[0]]
                parts = parts[1:]
            sets = [root / n for n in names]
        if not sets:
            raise InputError(f"no Scene Flow images under {root}: expected {root / pass_name} or "
                             f"{root}/<{'|'.join(SCENE_FLOW_SETS)}>/{pass_name}" + (f" for subset {subset!r}" if subset else ""))
        self.frames: list[tuple[Path, Path]] = []  # (set folder, left image path relative to its pass folder)
        for set_root in sets:
            _require_dir(set_root / "disparity", "Scene Flow disparity folder")
            start = set_root / pass_name / Path(*parts) if parts else set_root / pass_name
            _require_dir(start, f"Scene Flow {pass_name} subset")
            for folder, dirs, files in os.walk(start):
                dirs.sort()
                if Path(folder).name != "left":
                    continue
                rel_dir = Path(folder).relative_to(set_root / pass_name)
                for f in sorted(files):
                    if Path(f).suffix.lower() in IMAGE_SUFFIXES:
                        self.frames.append((set_root, rel_dir / f))
        if not self.frames:
            raise InputError(f"no left/ image folders under {', '.join(str(s / pass_name) for s in sets)}")

    @staticmethod
    def _other_view(rel: Path) -> Path:
        return rel.parent.parent / "right" / rel.name

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> StereoSample:
        set_root, rel = self.frames[_check_index(index, len(self), "SceneFlow")]
        images = set_root / self.pass_name
        left = read_image(images / rel)
        right = read_image(_require_file(images / self._other_view(rel), "Scene Flow right image"))
        disp_rel = rel.with_suffix(".pfm")
        disparity, valid = _known(read_pfm(set_root / "disparity" / disp_rel))
        sample = StereoSample(left=left, right=right, disparity=disparity, valid=valid,
                              name=f"sceneflow/{set_root.name}/{rel.with_suffix('').as_posix()}")
        right_path = set_root / "disparity" / self._other_view(disp_rel)
        if right_path.is_file():
            sample.disparity_right, sample.valid_right = _known(read_pfm(right_path))
        return sample

    def __repr__(self) -> str:
        return (f"SceneFlow({str(self.root)!r}, pass_name={self.pass_name!r}, subset={self.subset!r}) "
                f"with {len(self)} pairs")


# -------------------------------------------------------------------------------------------------- Middlebury 2014
_MATRIX = re.compile(r"^\s*\[(.*)\]\s*$")


def read_middlebury_calib(path: str | os.PathLike) -> tuple[dict, int | None]:
    """Parse a Middlebury 2014 ``calib.txt``: (calibration {fx, cx, cy, baseline (m), doffs}, ndisp or None)."""
    path = Path(path)
    _require_file(path, "Middlebury calib.txt")
    values: dict[str, str] = {}
    for line in path.read_text().splitlines():
        key, sep, value = line.partition("=")
        if sep:
            values[key.strip()] = value.strip()
    try:
        cam0 = np.array([[float(v) for v in row.split()] for row in _MATRIX.match(values["cam0"]).group(1).split(";")])
        calibration = {"fx": float(cam0[0, 0]), "cx": float(cam0[0, 2]), "cy": float(cam0[1, 2]),
                       "baseline": float(values["baseline"]) / 1000.0, "doffs": float(values.get("doffs", 0.0))}
        ndisp = int(float(values["ndisp"])) if "ndisp" in values else None
    except (KeyError, AttributeError, ValueError, IndexError) as exc:
        raise InputError(f"{path}: not a Middlebury calib.txt (needs cam0=[fx 0 cx; 0 fy cy; 0 0 1] and "
                         f"baseline=<mm>): {exc}") from None
    return calibration, ndisp


class Middlebury2014:
    """Middlebury 2014: scene folders (``Adirondack-perfect/`` ...) with ``im0.png`` (left), ``im1.png`` (right),
    ``disp0GT.pfm`` / ``disp1GT.pfm`` (left / right disparity, inf = unknown), ``mask0nocc.png`` (255 = not
    occluded) and ``calib.txt`` (cam0, baseline in mm, ``ndisp``). Test scenes without ground truth load with
    ``disparity=None``. ``root`` is the folder of scene folders, or one scene folder.
    """

    def __init__(self, root: str | os.PathLike):
        root = Path(root)
        _require_dir(root, "Middlebury 2014 root")
        self.root = root
        if (root / "im0.png").is_file():
            self.scenes = [root]
        else:
            self.scenes = sorted(p for p in root.iterdir() if p.is_dir() and (p / "im0.png").is_file())
        if not self.scenes:
            raise InputError(f"no Middlebury 2014 scenes in {root}: expected folders holding im0.png, im1.png, "
                             "calib.txt (and disp0GT.pfm for ground truth)")

    def __len__(self) -> int:
        return len(self.scenes)

    def __getitem__(self, index: int) -> StereoSample:
        scene = self.scenes[_check_index(index, len(self), "Middlebury2014")]
        left = read_image(scene / "im0.png")
        right = read_image(_require_file(scene / "im1.png", "Middlebury right image"))
        calibration, ndisp = read_middlebury_calib(scene / "calib.txt")
        sample = StereoSample(left=left, right=right, name=f"middlebury2014/{scene.name}",
                              calibration=calibration, max_disparity=ndisp)
        if (scene / "disp0GT.pfm").is_file():
            sample.disparity, sample.valid = _known(read_pfm(scene / "disp0GT.pfm"))
            mask_path = scene / "mask0nocc.png"
            if mask_path.is_file():
                sample.valid_noc = (read_image(mask_path) == 255) & sample.valid
        if (scene / "disp1GT.pfm").is_file():
            sample.disparity_right, sample.valid_right = _known(read_pfm(scene / "disp1GT.pfm"))
            mask_path = scene / "mask1nocc.png"
            if mask_path.is_file():
                sample.valid_noc_right = (read_image(mask_path) == 255) & sample.valid_right
        return sample

    def __repr__(self) -> str:
        return f"Middlebury2014({str(self.root)!r}) with {len(self)} scenes"


# ------------------------------------------------------------------------------------------------------ Motorcycle
class Motorcycle:
    """The Middlebury 2014 "Motorcycle" pair shipped in scikit-image (741x500, quarter resolution): one sample,
    left ground truth with non-finite = unknown (``valid`` False). EVALUATION ONLY: never train on it."""

    # calibration of the quarter-resolution images, from the scikit-image documentation of stereo_motorcycle
    CALIBRATION = {"fx": 994.978, "cx": 311.193, "cy": 254.877, "baseline": 0.193001, "doffs": 31.086}
    MAX_DISPARITY = math.ceil(270 / 4)  # the full-resolution scene's ndisp, scaled like the images

    def __init__(self, root: str | os.PathLike | None = None):
        self.root = root  # unused: the pair lives inside scikit-image

    def __len__(self) -> int:
        return 1

    def __getitem__(self, index: int) -> StereoSample:
        _check_index(index, 1, "Motorcycle")
        import skimage.data

        left, right, disparity = skimage.data.stereo_motorcycle()
        disparity, valid = _known(np.asarray(disparity, np.float32))
        return StereoSample(left=np.ascontiguousarray(left), right=np.ascontiguousarray(right), disparity=disparity,
                            valid=valid, name="motorcycle", calibration=dict(self.CALIBRATION),
                            max_disparity=self.MAX_DISPARITY)

    def __repr__(self) -> str:
        return "Motorcycle() (scikit-image, evaluation only)"


# --------------------------------------------------------------------------------------------------------- factory
DATASET_KINDS = ("kitti2015", "sceneflow", "middlebury2014", "motorcycle", "synthetic")


def open_dataset(kind: str, root: str | os.PathLike | None = None, **options) -> object:
    """Open a dataset by kind: ``kitti2015`` (options: split), ``sceneflow`` (pass_name, subset),
    ``middlebury2014``, ``motorcycle`` (no root), ``synthetic`` (no root; options: cfg or SyntheticConfig fields,
    n, seed)."""
    key = str(kind).lower().replace("_", "").replace("-", "").replace(" ", "")
    if key not in DATASET_KINDS:
        raise InputError(f"unknown dataset kind {kind!r}; use one of {', '.join(DATASET_KINDS)}")
    if key in ("kitti2015", "sceneflow", "middlebury2014") and root is None:
        raise InputError(f"dataset {key} needs the folder it is unpacked in (root)")
    try:
        if key == "kitti2015":
            return KITTI2015(root, **options)
        if key == "sceneflow":
            return SceneFlow(root, **options)
        if key == "middlebury2014":
            return Middlebury2014(root, **options)
        if key == "motorcycle":
            return Motorcycle(root, **options)
    except TypeError as exc:
        raise InputError(f"bad option for dataset {key}: {exc}") from None
    from .synthetic import SyntheticConfig, SyntheticStereo

    n = int(options.pop("n", 1000))
    seed = int(options.pop("seed", 0))
    cfg = options.pop("cfg", None)
    if cfg is None:
        cfg = SyntheticConfig.from_dict(options)
    elif options:
        raise InputError(f"pass either cfg or synthetic settings, not both: {', '.join(sorted(options))}")
    return SyntheticStereo(cfg, n=n, seed=seed)
