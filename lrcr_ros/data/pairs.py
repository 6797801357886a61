"""A folder of rectified pairs with ground truth: ``NAME/left.png``, ``NAME/right.png``, ``NAME/disp_left.npy``
(or ``disp_left.pfm``), and optionally ``index.json`` giving each pair's domain.

The layout of ``shared/realdev`` and of any set a user lays out the same way. Unknown ground truth is NaN, inf
or (PFM) inf; ``domain`` is read from ``index.json`` (a list of ``{"name", "domain", ...}``), else guessed from
the folder name's prefix (``kitti``, ``mb``/``middlebury``, ``eth3d``, ``sceneflow``/``ft3d``), else
``unknown``.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..presets import RANGE_LIMITS
from .formats import read_image, read_pfm
from .sample import StereoSample

DOMAINS = ("kitti", "middlebury", "eth3d", "sceneflow", "unknown")
_PREFIXES = (("kitti", "kitti"), ("middlebury", "middlebury"), ("mb", "middlebury"), ("eth3d", "eth3d"),
             ("sceneflow", "sceneflow"), ("ft3d", "sceneflow"), ("flyingthings", "sceneflow"))


@dataclass
class PairEntry:
    """One pair folder and what ``index.json`` says of it."""

    name: str
    folder: Path
    domain: str


def guess_domain(name: str) -> str:
    low = name.lower()
    for prefix, domain in _PREFIXES:
        if low.startswith(prefix):
            return domain
    return "unknown"


def pair_range(max_true_disparity: float, width: int, limits: tuple[int, int] = RANGE_LIMITS) -> int:
    """The disparity range a pair is run at: its largest true disparity plus a margin of 8 px, rounded up to a
    multiple of 16, within ``limits`` and below the image width."""
    lo, hi = limits
    d = int(math.ceil((max_true_disparity + 8.0) / 16.0) * 16)
    return max(lo, min(hi, d, (width - 1) // 16 * 16))


class PairFolder:
    """``PairFolder(root)[i]`` -> :class:`StereoSample` with the left ground truth, ``valid`` where it is known,
    and ``max_disparity`` the range to run it at (:func:`pair_range`); ``domain(i)`` its domain, ``domains()``
    every pair's."""

    def __init__(self, root: str | os.PathLike, names: list[str] | None = None) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputError(f"pairs folder {self.root} does not exist")
        index = self._read_index()
        folders = sorted(p for p in self.root.iterdir() if p.is_dir() and (p / "left.png").is_file())
        if names:
            wanted = set(names)
            missing = sorted(wanted - {p.name for p in folders})
            if missing:
                raise InputError(f"pairs folder {self.root} has no pair named {', '.join(missing)}")
            folders = [p for p in folders if p.name in wanted]
        if not folders:
            raise InputError(f"pairs folder {self.root} holds no NAME/left.png pair folders")
        self.entries = [PairEntry(p.name, p, str(index.get(p.name, {}).get("domain") or guess_domain(p.name)))
                        for p in folders]

    def _read_index(self) -> dict[str, dict]:
        path = self.root / "index.json"
        if not path.is_file():
            return {}
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{path} is not valid JSON: {exc}") from None
        if not isinstance(data, list):
            raise InputError(f"{path} must hold a list of {{name, domain, ...}} entries")
        return {str(e["name"]): e for e in data if isinstance(e, dict) and "name" in e}

    def __len__(self) -> int:
        return len(self.entries)

    def domain(self, index: int) -> str:
        return self.entries[index].domain

    def domains(self) -> dict[str, str]:
        """Each pair's name -> its domain (from the folder listing and index.json: no image is read)."""
        return {e.name: e.domain for e in self.entries}

    def __getitem__(self, index: int) -> StereoSample:
        entry = self.entries[index]
        left = read_image(entry.folder / "left.png")
        right_path = entry.folder / "right.png"
        if not right_path.is_file():
            raise InputError(f"pair {entry.name}: {right_path} is missing")
        right = read_image(right_path)
        disp = read_left_ground_truth(entry.folder)
        if disp.shape != left.shape[:2] or right.shape[:2] != left.shape[:2]:
            raise InputError(f"pair {entry.name}: left {left.shape[:2]}, right {right.shape[:2]} and ground truth "
                             f"{disp.shape} differ in size")
        valid = np.isfinite(disp) & (disp >= 0)
        if not valid.any():
            raise InputError(f"pair {entry.name}: the ground truth has no known pixel")
        gt = np.where(valid, disp, 0.0).astype(np.float32)
        return StereoSample(left=left, right=right, disparity=gt, valid=valid, name=entry.name,
                            max_disparity=pair_range(float(gt[valid].max()), left.shape[1]))


def read_left_ground_truth(folder: Path) -> np.ndarray:
    """``disp_left.npy`` or ``disp_left.pfm`` of a pair folder, float32, unknown pixels non-finite."""
    npy, pfm = folder / "disp_left.npy", folder / "disp_left.pfm"
    if npy.is_file():
        return np.load(npy).astype(np.float32)
    if pfm.is_file():
        return read_pfm(pfm).astype(np.float32)
    raise InputError(f"pair {folder.name}: neither disp_left.npy nor disp_left.pfm in {folder}")
