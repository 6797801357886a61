"""On-disk formats: PFM (Middlebury / Scene Flow), KITTI 16-bit PNG disparity, NPY, and images."""
from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError

DISPARITY_SUFFIXES = (".pfm", ".npy", ".png")


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a PFM file into a float32 array, rows top to bottom (PFM stores them bottom to top).

    Grayscale ``Pf`` gives (H, W), colour ``PF`` gives (H, W, 3). Scale < 0 means little-endian.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such PFM file: {path}")
    with path.open("rb") as f:
        header = f.readline().strip()
        if header not in (b"PF", b"Pf"):
            raise InputError(f"{path} is not a PFM file (header {header[:8]!r})")
        dims = f.readline()
        while dims.startswith(b"#"):
            dims = f.readline()
        match = re.match(rb"^\s*(\d+)\s+(\d+)\s*$", dims)
        if not match:
            raise InputError(f"{path}: malformed PFM size line {dims[:32]!r}")
        width, height = int(match.group(1)), int(match.group(2))
        scale = float(f.readline().strip())
        channels = 3 if header == b"PF" else 1
        dtype = "<f4" if scale < 0 else ">f4"
        data = np.frombuffer(f.read(), dtype=dtype)
    expected = width * height * channels
    if data.size < expected:
        raise InputError(f"{path}: PFM data is truncated ({data.size} of {expected} values)")
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.flipud(data[:expected].reshape(shape)).astype(np.float32)


def write_pfm(path: str | Path, array: np.ndarray) -> None:
    """Write a float32 (H, W) or (H, W, 3) array as little-endian PFM (scale -1, rows bottom to top)."""
    array = np.asarray(array, dtype=np.float32)
    if array.ndim == 2:
        header = b"Pf"
    elif array.ndim == 3 and array.shape[2] == 3:
        header = b"PF"
    else:
        raise InputError(f"PFM holds (H, W) or (H, W, 3) arrays, not {array.shape}")
    h, w = array.shape[:2]
    with Path(path).open("wb") as f:
        f.write(header + b"\n" + f"{w} {h}\n".encode() + b"-1\n")
        f.write(np.ascontiguousarray(np.flipud(array)).astype("<f4").tobytes())


def read_kitti_disparity(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """KITTI disparity PNG (uint16, value / 256, 0 = unknown) -> (disparity float32, valid mask bool)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such KITTI disparity file: {path}")
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        raise InputError(f"{path} is not a 16-bit single-channel KITTI disparity PNG")
    valid = raw > 0
    return raw.astype(np.float32) / 256.0, valid


def write_kitti_disparity(path: str | Path, disparity: np.ndarray) -> None:
    """Write disparity as KITTI uint16 PNG (value * 256, clipped to the format's range; non-finite -> 0)."""
    d = np.nan_to_num(np.asarray(disparity, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    raw = np.clip(np.round(d * 256.0), 0, 65535).astype(np.uint16)
    if not cv2.imwrite(str(path), raw):
        raise InputError(f"could not write {path}")


def read_disparity(path: str | Path) -> np.ndarray:
    """Read a disparity map by extension (.pfm, .npy, KITTI .png); unknown values are inf (PFM) or 0 (PNG)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".pfm":
        return read_pfm(path)
    if suffix == ".npy":
        if not path.is_file():
            raise InputError(f"no such file: {path}")
        return np.load(path).astype(np.float32)
    if suffix == ".png":
        return read_kitti_disparity(path)[0]
    raise InputError(f"unsupported disparity format {suffix!r} for {path}; use one of {', '.join(DISPARITY_SUFFIXES)}")


def write_disparity(path: str | Path, disparity: np.ndarray) -> None:
    """Write a (H, W) float map by extension: .pfm, .npy (float32) or .png (KITTI uint16 * 256)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in DISPARITY_SUFFIXES:
        raise InputError(f"unsupported output format {suffix!r} for {path}; use one of {', '.join(DISPARITY_SUFFIXES)}")
    if not path.parent.exists():
        raise InputError(f"output folder does not exist: {path.parent}")
    if suffix == ".pfm":
        write_pfm(path, disparity)
    elif suffix == ".npy":
        np.save(path, np.asarray(disparity, np.float32))
    else:
        write_kitti_disparity(path, disparity)


def _imread_quietly(path: Path) -> np.ndarray | None:
    """``cv2.imread`` with OpenCV's own log lines (printed to stderr for damaged files) switched off."""
    log = cv2.utils.logging
    level = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_SILENT)
    try:
        return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    finally:
        log.setLogLevel(level)


def read_image(path: str | Path) -> np.ndarray:
    """Read an 8- or 16-bit gray or colour image as stored (colour returned in RGB order)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such image file: {path}")
    img = _imread_quietly(path)
    if img is None:
        raise InputError(f"cannot read image {path} (not an image format OpenCV reads, or a damaged file)")
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGBA)
    elif img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return img


def colorize_disparity(disparity: np.ndarray, max_disparity: float | None = None) -> np.ndarray:
    """Colour-mapped (turbo) uint8 RGB image of a disparity map; non-finite pixels black."""
    d = np.asarray(disparity, np.float32)
    finite = np.isfinite(d)
    top = float(max_disparity) if max_disparity else (float(d[finite].max()) if finite.any() else 1.0)
    norm = np.clip(np.where(finite, d, 0) / max(top, 1e-6), 0, 1)
    bgr = cv2.applyColorMap((norm * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    bgr[~finite] = 0
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def write_rgb_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG."""
    if not cv2.imwrite(str(path), cv2.cvtColor(np.asarray(rgb, np.uint8), cv2.COLOR_RGB2BGR)):
        raise InputError(f"could not write {path}")
