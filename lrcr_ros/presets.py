"""Model presets (YAML under ``config/presets``) and checkpoints (``.pt`` files that embed their preset).

A preset names the whole chain: cost network, disparity range, working resolution, method (``wta`` or
``lrcr``), LRCR shape, the working-resolution LRCR (``fine_lrcr``), weights and post-processing. A checkpoint
is ``{"format", "preset", "cost_net", "lrcr", "meta"}``; loading one needs nothing else. A working-resolution
LRCR's checkpoint holds ``fine_lrcr`` (its weights) instead of ``lrcr`` and runs with its preset's own weights
file for the rest of the chain.
"""
from __future__ import annotations

import copy
import math
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from .checkpoint import read_checkpoint
from .errors import InputError

PACKAGE_DIR = Path(__file__).resolve().parent
WEIGHTS_DIR = PACKAGE_DIR / "weights"
# the disparity ranges every any-range preset takes (max_disparity, input pixels), all at the preset's scale
RANGE_LIMITS = (16, 512)
SMALL_IMAGE_REFERENCE = (640, 480)  # small_images.reference_size when a preset leaves it out (width, height)


def config_dir() -> Path:
    """The ``config`` folder: ``$LRCR_ROS_CONFIG_DIR``, the source tree's, or the installed ``share/lrcr_ros``."""
    candidates = []
    if os.environ.get("LRCR_ROS_CONFIG_DIR"):
        candidates.append(Path(os.environ["LRCR_ROS_CONFIG_DIR"]))
    candidates.append(PACKAGE_DIR.parent / "config")
    candidates.append(Path(sys.prefix) / "share" / "lrcr_ros" / "config")
    try:  # a colcon/ament install
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("lrcr_ros")) / "config")
    except Exception:  # noqa: BLE001 - not installed through ament, or no ament_index
        pass
    for c in candidates:
        if (c / "presets").is_dir():
            return c
    raise InputError("cannot find lrcr_ros's config folder (set LRCR_ROS_CONFIG_DIR to the package's config/)")


def preset_names() -> list[str]:
    return sorted(p.stem for p in (config_dir() / "presets").glob("*.yaml"))


@dataclass
class Preset:
    """A parsed preset. ``lrcr`` and ``postprocess`` are plain dicts validated by their config classes."""

    name: str
    description: str = ""
    cost_network: dict[str, Any] = field(default_factory=lambda: {"kind": "mccnn_fast", "weights": "pretrained"})
    cost_head: str = "auto"
    max_disparity: int = 64
    scale: float = 1.0
    method: str = "lrcr"
    lrcr: dict[str, Any] = field(default_factory=dict)
    weights: str | None = None
    postprocess: dict[str, Any] = field(default_factory=dict)
    aggregation: dict[str, Any] = field(default_factory=dict)
    cross_aggregation: dict[str, Any] = field(default_factory=dict)
    coarse_lrcr: dict[str, Any] = field(default_factory=dict)
    fine_lrcr: dict[str, Any] = field(default_factory=dict)  # the working-resolution LRCR (model/fine_lrcr.py)
    pad_borders: bool = False
    # images with fewer pixels than reference_size run at a larger scale, up to max_scale (see scale_for)
    small_images: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        if self.method not in ("wta", "lrcr"):
            raise InputError(f"preset {self.name!r}: method must be 'wta' or 'lrcr', not {self.method!r}")
        if not 0.05 <= float(self.scale) <= 1.0:
            raise InputError(f"preset {self.name!r}: scale must be in [0.05, 1], got {self.scale}")
        if int(self.max_disparity) < 2:
            raise InputError(f"preset {self.name!r}: max_disparity must be at least 2, got {self.max_disparity}")
        if self.coarse_lrcr and self.method != "lrcr":
            raise InputError(f"preset {self.name!r}: coarse_lrcr needs method lrcr")
        if self.fine_lrcr and not self.coarse_lrcr:
            raise InputError(f"preset {self.name!r}: fine_lrcr refines the coarse-to-fine read-out and needs "
                             "coarse_lrcr")
        self._check_small_images()

    def _check_small_images(self) -> None:
        rule = self.small_images
        if not rule:
            return
        where = f"preset {self.name!r}: small_images"
        unknown = sorted(set(rule) - {"max_scale", "reference_size"})
        if unknown:
            raise InputError(f"{where} has unknown keys {', '.join(unknown)} (max_scale, reference_size)")
        top = float(rule.get("max_scale", 1.0))
        if not float(self.scale) <= top <= 1.0:
            raise InputError(f"{where}.max_scale must be in [scale = {self.scale}, 1], got {top}")
        size = rule.get("reference_size", SMALL_IMAGE_REFERENCE)
        if (not isinstance(size, (list, tuple)) or len(size) != 2
                or not all(isinstance(v, int) and v > 0 for v in size)):
            raise InputError(f"{where}.reference_size must be [width, height] in pixels, got {size!r}")

    def scale_for(self, height: int, width: int) -> float:
        """The working scale of an input of ``height`` x ``width``: ``scale``, or for an image with fewer pixels
        than ``small_images.reference_size`` the scale that gives it the reference's working pixels, rounded
        down to a multiple of 1/16 and at most ``small_images.max_scale``. So no image smaller than the
        reference works on more pixels than the reference does, and small images use that budget for
        resolution. Meant for the preset as configured, not for a copy :meth:`at_size` returned."""
        base = float(self.scale)
        if not self.small_images:
            return base
        ref_w, ref_h = self.small_images.get("reference_size", SMALL_IMAGE_REFERENCE)
        wanted = base * math.sqrt(ref_w * ref_h / max(1, int(height) * int(width)))
        top = float(self.small_images.get("max_scale", 1.0))
        return min(top, max(base, math.floor(wanted * 16.0 + 1e-9) / 16.0))

    def at_size(self, height: int, width: int) -> "Preset":
        """This preset at the working scale of an input of ``height`` x ``width`` (:meth:`scale_for`): itself,
        or a copy with that ``scale``."""
        scale = self.scale_for(height, width)
        return self if scale == float(self.scale) else replace(self, scale=scale)

    @property
    def any_range(self) -> bool:
        """Whether the preset runs any disparity range in :data:`RANGE_LIMITS` with the same weights (WTA
        presets and coarse-to-fine LRCRs); a plain LRCR's input channels are its disparities."""
        return self.method == "wta" or bool(self.coarse_lrcr)

    def with_max_disparity(self, max_disparity: int) -> "Preset":
        """This preset at another disparity range; :class:`InputError` where it cannot change range."""
        d = int(max_disparity)
        if d == int(self.max_disparity):
            return self
        if not self.any_range:
            raise InputError(f"model {self.name!r} was trained for max_disparity {self.max_disparity}; its LRCR "
                             "reads one channel per disparity, so it cannot change range (the presets default "
                             "and fast, and every WTA preset, take any range)")
        lo, hi = RANGE_LIMITS
        if not lo <= d <= hi:
            raise InputError(f"max_disparity must be in {lo}..{hi}, got {d}")
        return replace(self, max_disparity=d)

    def for_range(self, max_disparity: int) -> "Preset":
        """This preset at ``max_disparity`` where it takes any range, else unchanged (it runs at its own)."""
        return self.with_max_disparity(max_disparity) if self.any_range else self

    @property
    def num_disparities(self) -> int:
        """Disparity levels at the working resolution: ``ceil(max_disparity * scale)``."""
        return max(2, math.ceil(int(self.max_disparity) * float(self.scale)))

    def weights_path(self) -> Path:
        """The checkpoint file ``weights`` names: absolute, in the package, or relative to the preset file."""
        if not self.weights:
            raise InputError(f"preset {self.name!r} has no weights file")
        return resolve_weights_path(self.weights, self._source_dir)

    def cost_weights_path(self) -> Path | None:
        """The tower checkpoint ``cost_network.weights`` names (resolved as :meth:`weights_path`), or None
        when it is ``pretrained`` (the mccnn wheel's) or absent (the cost network's weights come from
        ``weights``' checkpoint, or are trained)."""
        name = self.cost_network.get("weights")
        if name in (None, "", "pretrained"):
            return None
        return resolve_weights_path(str(name), self._source_dir)

    def fine_weights_path(self) -> Path | None:
        """The checkpoint ``fine_lrcr.weights`` names (resolved as :meth:`weights_path`), or None."""
        name = self.fine_lrcr.get("weights")
        return resolve_weights_path(str(name), self._source_dir) if name else None

    @property
    def _source_dir(self) -> Path | None:
        """The folder of the preset file (or checkpoint) this preset came from: where relative weights live."""
        return Path(self.source).parent if self.source else None

    def to_dict(self) -> dict[str, Any]:
        return {k: copy.deepcopy(getattr(self, k)) for k in (
            "name", "description", "cost_network", "cost_head", "max_disparity", "scale", "method", "lrcr",
            "weights", "postprocess", "aggregation", "cross_aggregation", "coarse_lrcr", "fine_lrcr", "pad_borders",
            "small_images")}

    @staticmethod
    def from_dict(d: dict[str, Any], source: str = "") -> "Preset":
        known = set(Preset.__dataclass_fields__) - {"source"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError(f"preset {d.get('name', source)!r}: unknown keys {', '.join(unknown)}")
        return Preset(**{**d, "source": source})


def load_preset_file(path: Path) -> Preset:
    """A preset YAML file; ``extends: NAME`` (a preset name or a .yaml path relative to this file) starts from
    that preset: a mapping value (``lrcr``, ``postprocess``, ...) is merged key by key into the base's, any
    other value replaces it, and ``null`` resets a key to its default."""
    data = _preset_data(path, [])
    data.setdefault("name", path.stem)
    return Preset.from_dict(data, source=str(path))


def _preset_data(path: Path, chain: list[Path]) -> dict[str, Any]:
    """The mapping of a preset file with its ``extends`` chain resolved (a cycle is an error)."""
    if path.resolve() in chain:
        raise InputError(f"preset file {path} extends itself (through {' -> '.join(str(c) for c in chain)})")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise InputError(f"preset file {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"preset file {path} must hold a mapping")
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    base_path = Path(str(base_name))
    if base_path.suffix not in (".yaml", ".yml"):
        base_path = config_dir() / "presets" / f"{base_name}.yaml"
    elif not base_path.is_absolute():
        base_path = path.parent / base_path
    if not base_path.is_file():
        raise InputError(f"preset file {path} extends {base_name!r}, which is not a preset ({', '.join(preset_names())})")
    merged = _preset_data(base_path, [*chain, path.resolve()])
    merged.pop("name", None)
    for key, value in data.items():
        if value is None:
            merged.pop(key, None)
        elif isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


def resolve_weights_path(weights: str, relative_to: Path | None = None) -> Path:
    """A preset's ``weights``: an absolute path, a path relative to the preset file, or a file in the package."""
    p = Path(weights)
    for cand in ([p] if p.is_absolute() else [WEIGHTS_DIR / p, *([relative_to / p] if relative_to else []), p]):
        if cand.is_file():
            return cand
    raise InputError(f"weights file {weights!r} not found (looked in {WEIGHTS_DIR}"
                     f"{' and ' + str(relative_to) if relative_to else ''})")


def resolve_model(name_or_path: str) -> Preset:
    """A preset name (``default``, ``fast``, ...), a preset ``.yaml`` file, or a ``.pt`` checkpoint."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        if not p.is_file():
            raise InputError(f"no such preset file: {p}")
        return load_preset_file(p)
    if p.suffix == ".pt":
        if not p.is_file():
            raise InputError(f"no such checkpoint: {p}")
        ckpt = read_checkpoint(p)
        if ckpt.get("lrcr") is None and ckpt.get("fine_lrcr") is not None:
            # only a working-resolution LRCR: its preset's own weights run the rest of the chain
            fine = {**(ckpt["preset"].get("fine_lrcr") or {}), "weights": str(p.resolve())}
            return Preset.from_dict({**ckpt["preset"], "fine_lrcr": fine}, source=str(p))
        return Preset.from_dict({**ckpt["preset"], "weights": str(p.resolve())}, source=str(p))
    path = config_dir() / "presets" / f"{name_or_path}.yaml"
    if not path.is_file():
        raise InputError(f"unknown model {name_or_path!r}: not a preset ({', '.join(preset_names())}), "
                         "a .yaml preset file or a .pt checkpoint")
    return load_preset_file(path)
