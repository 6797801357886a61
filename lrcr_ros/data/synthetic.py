"""Seeded synthetic stereo pairs with exact ground truth for both views (FlyingThings3D in spirit).

Two kinds of scene, both described as layers (mask + texture + disparity plane) and rendered into each view by
z-buffering (see :mod:`lrcr_ros.data.scene`):

- ``shapes``: polygons, rectangles, ellipses, rings and blobs, textured with real photographs (the images
  inside scikit-image) or procedural patterns, on slanted planes at different depths over a slanted background;
- ``photo_regions``: a real photograph cut into regions along its edges, each region on its own plane.

Disparity planes are drawn so that the per-pixel disparity distribution is flat over
[min_disparity, max_disparity - 1] (no prior over absolute disparity). The two views then get independent
camera responses (gain, gamma, brightness, blur, noise).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError
from .photometric import CameraResponse, PhotometricRanges, draw_stereo_cameras
from .sample import StereoSample
from .scene import Layer, render_view, shade_layer_textures, visible_in_other_view
from .scene_regions import build_region_layers
from .scene_shapes import build_shapes_layers, domain_width

MODES = ("shapes", "photo_regions", "mixed")


@dataclass
class SyntheticConfig:
    """What the generator makes. Disparities are drawn in [min_disparity, max_disparity - 1]."""

    height: int = 240
    width: int = 320
    max_disparity: int = 64
    min_disparity: int = 0
    mode: str = "mixed"  # "shapes" | "photo_regions" | "mixed" (chosen per sample)
    photo_regions_fraction: float = 0.5  # share of photo_regions scenes in "mixed" mode
    # shapes scenes
    objects_min: int = 6
    objects_max: int = 16
    object_radius: tuple[float, float] = (0.06, 0.4)  # fraction of min(height, width), log-uniform
    photo_texture_fraction: float = 0.5  # share of surfaces textured with a photograph (else procedural)
    # photo_regions scenes
    regions_min: int = 6
    regions_max: int = 40
    # planes
    max_slope: float = 0.25  # |d disparity / d pixel| of slanted planes, per axis
    slant_probability: float = 0.7  # share of slanted (not fronto-parallel) surfaces
    # camera differences between the views
    photometric: bool = True
    photometric_ranges: PhotometricRanges = field(default_factory=PhotometricRanges)
    # calibration reported with each sample (depth = fx * baseline / disparity)
    focal_length_px: float | None = None  # default 0.8 * width
    baseline_m: float = 0.12

    def validate(self) -> "SyntheticConfig":
        """Raise InputError naming the first bad setting; return self."""
        if self.height < 8 or self.width < 8:
            raise InputError(f"synthetic image size must be at least 8x8, not {self.height}x{self.width}")
        if not 0 <= self.min_disparity < self.max_disparity:
            raise InputError(f"need 0 <= min_disparity < max_disparity, got {self.min_disparity}, {self.max_disparity}")
        if self.mode not in MODES:
            raise InputError(f"unknown synthetic mode {self.mode!r}; use one of {', '.join(MODES)}")
        if not 0 <= self.objects_min <= self.objects_max:
            raise InputError(f"need 0 <= objects_min <= objects_max, got {self.objects_min}, {self.objects_max}")
        if not 1 <= self.regions_min <= self.regions_max:
            raise InputError(f"need 1 <= regions_min <= regions_max, got {self.regions_min}, {self.regions_max}")
        if not 0 <= self.max_slope < 0.9:
            raise InputError(f"max_slope must be in [0, 0.9), not {self.max_slope}")
        return self

    @classmethod
    def from_dict(cls, values: dict) -> "SyntheticConfig":
        """Build from a plain mapping (e.g. a YAML section); unknown keys are an InputError."""
        values = dict(values or {})
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - known)
        if unknown:
            raise InputError(f"unknown synthetic setting(s): {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        if isinstance(values.get("photometric_ranges"), dict):
            values["photometric_ranges"] = PhotometricRanges(**values["photometric_ranges"])
        if "object_radius" in values:
            values["object_radius"] = tuple(values["object_radius"])
        return cls(**values).validate()

    def calibration(self) -> dict:
        """Pinhole calibration of the virtual rig: fx, cx, cy in pixels, baseline in metres."""
        fx = float(self.focal_length_px or 0.8 * self.width)
        return {"fx": fx, "cx": (self.width - 1) / 2.0, "cy": (self.height - 1) / 2.0, "baseline": self.baseline_m}


def _streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent generators for the scene and the cameras, so switching photometrics off keeps the scene."""
    scene_seq, camera_seq = np.random.SeedSequence(int(seed)).spawn(2)
    return np.random.default_rng(scene_seq), np.random.default_rng(camera_seq)


def _scene_kind(rng: np.random.Generator, cfg: SyntheticConfig) -> str:
    if cfg.mode != "mixed":
        return cfg.mode
    return "photo_regions" if rng.random() < cfg.photo_regions_fraction else "shapes"


def render_sample(layers: list[Layer], shader, cfg: SyntheticConfig, cameras: tuple[CameraResponse, CameraResponse],
                  noise_rng: np.random.Generator, name: str = "") -> StereoSample:
    """Render both views of a layered scene into a StereoSample (``shader=None``: per-layer textures)."""
    h, w = cfg.height, cfg.width
    left = render_view(layers, h, w, "left")
    right = render_view(layers, h, w, "right")
    if shader is None:
        left_rgb, right_rgb = shade_layer_textures(layers, left), shade_layer_textures(layers, right)
    else:
        left_rgb, right_rgb = shader(left), shader(right)
    return StereoSample(
        left=cameras[0].apply(noise_rng, left_rgb),
        right=cameras[1].apply(noise_rng, right_rgb),
        disparity=left.disparity,
        valid=left.owner >= 0,
        disparity_right=right.disparity,
        valid_right=right.owner >= 0,
        valid_noc=visible_in_other_view(left, right, "left"),
        valid_noc_right=visible_in_other_view(right, left, "right"),
        name=name,
        calibration=cfg.calibration(),
        max_disparity=cfg.max_disparity,
    )


def generate_pair(seed: int, cfg: SyntheticConfig | None = None) -> StereoSample:
    """One synthetic pair, deterministic given (seed, cfg)."""
    cfg = (cfg or SyntheticConfig()).validate()
    scene_rng, camera_rng = _streams(seed)
    kind = _scene_kind(scene_rng, cfg)
    if kind == "photo_regions":
        layers, shader = build_region_layers(scene_rng, cfg)
    else:
        layers, shader = build_shapes_layers(scene_rng, cfg), None
    cameras = draw_stereo_cameras(camera_rng, cfg.photometric_ranges if cfg.photometric else None)
    return render_sample(layers, shader, cfg, cameras, camera_rng, name=f"synthetic_{kind}_{seed}")


def derived_seed(seed: int, index: int) -> int:
    """A well-mixed 63-bit seed for item ``index`` of a dataset seeded with ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(2, np.uint64)[0] >> np.uint64(1))


class SyntheticStereo:
    """A dataset of ``n`` synthetic pairs generated on the fly; item i is always the same pair."""

    def __init__(self, cfg: SyntheticConfig | None = None, n: int = 1000, seed: int = 0):
        if n < 1:
            raise InputError(f"a synthetic dataset needs at least one sample, not {n}")
        self.cfg = (cfg or SyntheticConfig()).validate()
        self.n = int(n)
        self.seed = int(seed)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, index: int) -> StereoSample:
        if not -self.n <= index < self.n:
            raise IndexError(f"synthetic sample {index} out of range for {self.n} samples")
        index %= self.n
        sample = generate_pair(derived_seed(self.seed, index), self.cfg)
        sample.name = f"synthetic_{self.seed}_{index:06d}"
        return sample


def _bounce(value: float, velocity: float, low: float, high: float) -> tuple[float, float]:
    """Move ``value`` by ``velocity`` reflecting at [low, high]."""
    value += velocity
    if high <= low:
        return (low + high) / 2.0, 0.0
    if value < low:
        value, velocity = 2 * low - value, -velocity
    elif value > high:
        value, velocity = 2 * high - value, -velocity
    return float(np.clip(value, low, high)), velocity


def generate_sequence(seed: int, n_frames: int, cfg: SyntheticConfig | None = None,
                      object_speed: float = 1.5, depth_speed: float = 0.3, camera_pan: float = 0.02
                      ) -> list[StereoSample]:
    """A moving ``shapes`` scene: each object drifts (``object_speed`` px/frame at most) and changes depth
    (``depth_speed`` px of disparity per frame at most, bouncing inside the range), and the camera pans sideways,
    shifting every surface by ``camera_pan`` x its disparity per frame (parallax). Deterministic given its inputs."""
    cfg = replace((cfg or SyntheticConfig()), mode="shapes").validate()
    if n_frames < 1:
        raise InputError(f"a sequence needs at least one frame, not {n_frames}")
    scene_rng, camera_rng = _streams(seed)
    pan_dir = 1.0 if scene_rng.random() < 0.5 else -1.0
    margin_x = int(np.ceil(n_frames * camera_pan * cfg.max_disparity)) + 2
    layers = build_shapes_layers(scene_rng, cfg, background_margin=(margin_x, 2))
    low, high = float(cfg.min_disparity), float(cfg.max_disparity - 1)
    velocity = [(0.0, 0.0)] + [tuple(scene_rng.uniform(-object_speed, object_speed, 2)) for _ in layers[1:]]
    depth_velocity = [0.0] + list(scene_rng.uniform(-depth_speed, depth_speed, len(layers) - 1))
    cameras = draw_stereo_cameras(camera_rng, cfg.photometric_ranges if cfg.photometric else None)  # fixed rig
    frames = []
    for t in range(n_frames):
        frames.append(render_sample(layers, None, cfg, cameras, camera_rng, name=f"synthetic_seq_{seed}_{t:05d}"))
        for k, layer in enumerate(layers):
            dmin, dmax = layer.disparity_range()
            mean_d = (dmin + dmax) / 2.0
            vx, vy = velocity[k]
            shift = vx + pan_dir * camera_pan * mean_d  # image motion: own motion plus parallax of the pan
            layer.offset = (layer.offset[0] - shift, layer.offset[1] - vy)
            if k:
                a, b, c = layer.plane
                new_mid, depth_velocity[k] = _bounce(mean_d, depth_velocity[k], low + (mean_d - dmin),
                                                     high - (dmax - mean_d))
                layer.plane = (a, b, c + new_mid - mean_d)
    return frames
