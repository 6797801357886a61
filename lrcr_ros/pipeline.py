"""``StereoPipeline``: the one entry point that the CLI, the ROS node and the bag tools all call.

images -> validation -> gray, standardised, resized to the working resolution -> cost volumes -> LRCR (or WTA)
-> read-out (sub-pixel) -> upsampled to the input resolution -> median / bilateral -> :class:`StereoResult`.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
import torch
from torch import Tensor

from .errors import InputError
from .model.coarse import guided_disparity, upsample_coarse_disparity
from .model.comparative import consistency_maps, induced_disparities
from .model.disparity import parabola_subpixel, winner_takes_all
from .model.fine_lrcr import FineView
from .model.full_res_step import full_res_subpixel
from .model.precision import dtype_name, resolve_precision
from .model.postprocess import (PostProcessConfig, error_refill, filter_disparity, left_right_fill,
                               upsample_disparity, upsample_map)
from .model.stereo_model import StereoModel, default_steps, load_stereo_model
from .model.tower_inference import is_plain_tower
from .presets import Preset, resolve_model
from .runtime import pooled_volumes, release_growth

SUPPORTED_DTYPES = (np.uint8, np.uint16, np.float32, np.float64)
Context = tuple[Tensor, Tensor] | tuple[None, None]  # both views' LRCR image context, or none


@dataclass
class StepResult:
    """One recurrent step at the input resolution (post-processed like the final output)."""

    disparity: np.ndarray
    disparity_right: np.ndarray
    attention: np.ndarray
    attention_right: np.ndarray


@dataclass
class StereoResult:
    """Dense float32 maps at the input resolution; ``timings`` in milliseconds per stage and ``total``."""

    disparity: np.ndarray
    disparity_right: np.ndarray | None
    attention: np.ndarray
    attention_right: np.ndarray | None
    steps: list[StepResult] = field(default_factory=list)
    steps_run: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    model: str = ""
    working_scale: float = 1.0  # model resolution / input resolution this pair ran at


def validate_pair(left: np.ndarray, right: np.ndarray) -> None:
    """Raise :class:`InputError` naming the problem with an image pair, before any tensor work."""
    for name, img in (("left", left), ("right", right)):
        if not isinstance(img, np.ndarray):
            raise InputError(f"{name} image must be a numpy array, got {type(img).__name__}")
        if img.size == 0 or img.ndim not in (2, 3) or min(img.shape[:2]) == 0:
            raise InputError(f"{name} image is empty or not an image (shape {img.shape})")
        if img.ndim == 3 and img.shape[2] not in (1, 3, 4):
            raise InputError(f"{name} image has {img.shape[2]} channels; expected 1 (gray), 3 or 4 (colour)")
        if img.dtype.type not in SUPPORTED_DTYPES:
            raise InputError(f"{name} image has dtype {img.dtype}; expected uint8, uint16, float32 or float64")
        if img.dtype.kind == "f" and not np.isfinite(img).all():
            raise InputError(f"{name} image has non-finite (NaN or inf) pixels")
        if min(img.shape[:2]) < 12:
            raise InputError(f"{name} image is {img.shape[1]}x{img.shape[0]}; at least 12x12 pixels are needed")
    if left.shape[:2] != right.shape[:2]:
        raise InputError(f"left and right images differ in size: {left.shape[1]}x{left.shape[0]} vs "
                         f"{right.shape[1]}x{right.shape[0]}")


def to_gray(img: np.ndarray, channel_order: str = "rgb") -> np.ndarray:
    """Any supported image -> float32 (H, W) gray in its own units (8 bit: 0..255, 16 bit: 0..65535)."""
    x = img.astype(np.float32)
    if x.ndim == 3:
        if x.shape[2] == 1:
            return x[:, :, 0]
        rgb = x[:, :, :3]
        if channel_order == "bgr":
            rgb = rgb[:, :, ::-1]
        return rgb @ np.array([0.299, 0.587, 0.114], np.float32)
    return x


def standardise(gray: np.ndarray) -> np.ndarray:
    """Per-image zero mean, unit variance (as MC-CNN's inference does)."""
    std = float(gray.std())
    return (gray - float(gray.mean())) / (std if std > 1e-6 else 1.0)


def unit_range(gray: np.ndarray) -> np.ndarray:
    """Gray image rescaled to [0, 1] by its own min and max (the bilateral filter's guide)."""
    lo, hi = float(gray.min()), float(gray.max())
    return (gray - lo) / (hi - lo) if hi > lo else np.zeros_like(gray)


def working_images(left: np.ndarray, right: np.ndarray, scale: float, channel_order: str = "rgb"
                   ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Standardised float32 gray images at the working resolution, and [0, 1] guides at the input resolution.

    The one preprocessing path shared by inference and training: gray, area-resized by ``scale``, per-image
    standardised.
    """
    gl, gr = to_gray(left, channel_order), to_gray(right, channel_order)
    guides = (unit_range(gl), unit_range(gr))
    if scale != 1.0:
        h, w = gl.shape
        size = (max(12, round(w * scale)), max(12, round(h * scale)))
        gl = cv2.resize(gl, size, interpolation=cv2.INTER_AREA)
        gr = cv2.resize(gr, size, interpolation=cv2.INTER_AREA)
    return standardise(gl), standardise(gr), guides


class StereoPipeline:
    """Stereo pair -> left (and right) disparity, attention maps, per-step results and timings.

    Build with :meth:`from_model` from a preset name (``default``, ``fast``, ...), a preset YAML file or a
    ``.pt`` checkpoint. ``steps`` and the post-processing switches can change between calls (live parameters).
    """

    def __init__(self, preset: Preset, model: StereoModel, device: str = "cpu", precision: str = "auto") -> None:
        self.preset = preset
        self.model = model.to(device)
        self.device = torch.device(device)
        self.set_precision(precision)
        self.postprocess = PostProcessConfig.from_dict(preset.postprocess)
        self.steps = default_steps(preset)
        self.input_scale = 1.0
        self.early_exit: float | None = model.lrcr.cfg.early_exit if model.lrcr is not None else None

    @classmethod
    def from_model(cls, name_or_path: str = "default", device: str = "cpu", max_disparity: int | None = None,
                   steps: int | None = None, threads: int | None = None, input_scale: float = 1.0,
                   precision: str = "auto") -> "StereoPipeline":
        """Load a preset or checkpoint. ``max_disparity`` sets the range (presets that take any range: WTA and
        coarse-to-fine LRCRs, see :meth:`Preset.with_max_disparity`); ``steps`` the number of recurrent steps
        (0: the refinement skipped); ``input_scale`` see :meth:`set_input_scale`; ``precision`` see
        :meth:`set_precision`."""
        if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
            raise InputError(f"device must be 'cpu' or 'cuda', got {device!r}")
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise InputError("device 'cuda' was asked for but this torch build sees no CUDA GPU")
        if threads:
            torch.set_num_threads(int(threads))
        preset = resolve_model(name_or_path)
        if max_disparity is not None:
            preset = preset.with_max_disparity(int(max_disparity))
        resolve_precision(precision, device)  # a bad name fails before the model loads
        pipe = cls(preset, load_stereo_model(preset), device, precision)
        if steps is not None:
            pipe.set_steps(steps)
        pipe.set_input_scale(input_scale)
        return pipe

    # -- live settings -------------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.preset.name

    @property
    def is_learned(self) -> bool:
        return self.model.lrcr is not None

    @property
    def max_disparity(self) -> int:
        """The preset's range, in pixels of the images the model sees (input pixels at ``input_scale`` 1)."""
        return int(self.preset.max_disparity)

    @property
    def working_scale(self) -> float:
        """Model resolution / input resolution: the preset's ``scale`` times ``input_scale`` (for an input of
        a given size, :meth:`at_size`'s)."""
        return float(self.preset.scale) * self.input_scale

    def at_size(self, height: int, width: int) -> "StereoPipeline":
        """This pipeline for inputs of ``height`` x ``width``: itself, or where the preset's ``small_images``
        raises the working scale of such an image (:meth:`Preset.scale_for`), a shallow copy at that scale
        sharing the weights and the settings of this call. ``__call__`` runs each pair through it."""
        preset = self.preset.at_size(height, width)
        if preset is self.preset:
            return self
        sized = copy.copy(self)
        sized.preset, sized.model = preset, self.model.at_geometry(preset)
        return sized

    @property
    def delta_d(self) -> float:
        """Smallest disparity step the output resolves, in input pixels (sub-pixel read-outs: 1/16 px, times
        1 / ``input_scale``)."""
        if self.is_learned or self.postprocess.subpixel:
            return 1.0 / 16.0 / self.input_scale
        return 1.0 / self.working_scale

    def set_input_scale(self, input_scale: float) -> None:
        """Run on images downscaled by ``input_scale`` (0.1..1) on top of the preset's own ``scale``: faster,
        coarser; the results stay at the input size and the range grows to ``max_disparity / input_scale``
        input pixels."""
        if not 0.1 <= float(input_scale) <= 1.0:
            raise InputError(f"input_scale must be in [0.1, 1], got {input_scale}")
        self.input_scale = float(input_scale)

    @property
    def precision(self) -> str:
        """The cost network's number format in use: ``float32`` or ``bfloat16``."""
        return dtype_name(self.model.feature_dtype)

    def set_precision(self, precision: str) -> None:
        """``auto`` (bfloat16 where this device runs it natively: AVX-512 BF16 CPUs, bf16 GPUs; else int8 on
        AVX2 / AVX-512 CPUs for an MC-CNN tower; else float32), ``float32``, ``bfloat16`` for the cost network's
        features and the volume's products (lrcr_ros/model/precision.py), or ``int8`` (CPU, MC-CNN towers: an
        int8 tower with float32 features, lrcr_ros/model/tower_inference.py)."""
        plain = is_plain_tower(self.model.cost_net.features_net)
        dtype = resolve_precision(precision, self.device, int8_ok=plain)
        if dtype == torch.qint8 and not plain:
            raise InputError(f"precision int8 runs the MC-CNN feature towers only; {self.name!r} has a "
                             f"{self.model.cost_net.spec.kind} tower: use auto, float32 or bfloat16")
        self.model.feature_dtype = dtype

    def set_steps(self, steps: int) -> None:
        """Recurrent steps per pair; 0 skips the refinement (the LRCR's input volume read out instead). With a
        working-resolution LRCR (``fine_lrcr``) these are its steps, and the coarse LRCR is not run."""
        if not 0 <= int(steps) <= 32:
            raise InputError(f"steps must be in 0..32, got {steps}")
        self.steps = int(steps)

    def set_postprocess(self, **switches: object) -> None:
        self.postprocess = PostProcessConfig.from_dict({**self.postprocess.to_dict(), **switches})

    def describe(self) -> str:
        return self.preset.description or self.preset.name

    def warm_up(self, right_view: bool = True, size: tuple[int, int] | None = None) -> float:
        """Run one seeded pair so that one-time costs (compiled kernels, allocations for that image size) are paid
        before the first real frame; returns its seconds. ``size``: (height, width) of the pair, best the
        camera's (widened to fit the range); None: 96 rows just wider than the range."""
        least = int(np.ceil(self.max_disparity / self.input_scale)) + 96
        height, width = size if size is not None else (96, least)
        left = np.random.default_rng(0).integers(0, 256, (max(int(height), 16), max(int(width), least)),
                                                 dtype=np.uint8)
        t0 = time.perf_counter()
        self(left, np.roll(left, -4, axis=1), channel_order="gray", right_view=right_view)
        return time.perf_counter() - t0

    # -- inference -----------------------------------------------------------------------------------------
    def prepare(self, left: np.ndarray, right: np.ndarray, channel_order: str = "rgb"
                ) -> tuple[Tensor, Tensor, tuple[np.ndarray, np.ndarray]]:
        """Validate, convert to standardised gray at the working resolution; also return full-res guides."""
        validate_pair(left, right)
        if self.max_disparity / self.input_scale >= left.shape[1]:
            at_scale = f" at input_scale {self.input_scale:g}" if self.input_scale != 1.0 else ""
            raise InputError(f"max_disparity {self.max_disparity / self.input_scale:g}{at_scale} is not smaller "
                             f"than the image width {left.shape[1]}; choose a range below the width")
        gl, gr, guides = working_images(left, right, self.working_scale, channel_order)
        tl = torch.from_numpy(gl)[None, None].to(self.device)
        tr = torch.from_numpy(gr)[None, None].to(self.device)
        return tl, tr, guides

    @torch.no_grad()
    def __call__(self, left: np.ndarray, right: np.ndarray, channel_order: str = "rgb", keep_steps: bool = False,
                 right_view: bool = True, steps: int | None = None) -> StereoResult:
        """Disparity of the left view (and the right one when ``right_view``) at the input resolution.

        ``keep_steps`` also returns every recurrent step's maps, post-processed like the final ones.
        """
        validate_pair(left, right)
        with pooled_volumes():  # the volumes in buffers kept from frame to frame (lrcr_ros/runtime.py)
            result = self.at_size(*left.shape[:2])._predict(left, right, channel_order, keep_steps, right_view,
                                                            steps)
        release_growth()  # the frame's buffers are free now: bounds the kept heap (lrcr_ros/runtime.py)
        return result

    def _predict(self, left: np.ndarray, right: np.ndarray, channel_order: str, keep_steps: bool,
                 right_view: bool, steps: int | None) -> StereoResult:
        t0 = time.perf_counter()
        tl, tr, guides = self.prepare(left, right, channel_order)
        size = tuple(guides[0].shape)
        timings: dict[str, float] = {"preprocess": _ms(t0)}
        steps = self.steps if steps is None else int(steps)
        vol_l, vol_r, context, work_guides = self._volumes(tl, tr, timings, self._runs_volume_lrcr(steps))
        raw_steps, steps_run = self._disparity_steps(vol_l, vol_r, steps, keep_steps, work_guides, right_view,
                                                     timings, context)
        t = time.perf_counter()
        kept = ([StepResult(*self._finish(s, size, guides, True, timings if i == len(raw_steps) - 1 else None))
                 for i, s in enumerate(raw_steps)] if keep_steps else [])
        if kept:
            last = kept[-1]
            disp, disp_r, att, att_r = last.disparity, last.disparity_right, last.attention, last.attention_right
        else:
            disp, disp_r, att, att_r = self._finish(raw_steps[-1], size, guides, right_view, timings)
        timings["postprocess"] = _ms(t)
        timings["total"] = _ms(t0)
        return StereoResult(disp, disp_r if right_view else None, att, att_r if right_view else None, kept,
                            steps_run, timings, self.name, self.working_scale)

    def _runs_volume_lrcr(self, steps: int) -> bool:
        """Whether a pair run with ``steps`` runs the volume's LRCR (steps > 0 without a working-resolution
        LRCR, which runs the coarse chain at steps 0)."""
        return steps > 0 and self.model.fine is None

    def _volumes(self, tl: Tensor, tr: Tensor, timings: dict[str, float], volume_lrcr: bool = False
                 ) -> tuple[Tensor, Tensor, Context, tuple[np.ndarray, np.ndarray]]:
        """Working-resolution images -> both views' (aggregated) cost volumes, the image context of the
        volume's LRCR when ``volume_lrcr`` and it takes one (else (None, None)) and both images in [0, 1];
        each stage's milliseconds into ``timings``.

        The features are dropped once the volumes (and the context pooled from them) exist, and each raw volume
        once its aggregate does (:meth:`StereoModel.aggregate_in_place`): at wide ranges the volumes are most
        of the memory, and the features (as wide as the image plus the range) are the next largest."""
        t = time.perf_counter()
        feats = self.model.features(tl, tr)
        timings["features"] = _ms(t)
        t = time.perf_counter()
        volumes = list(self.model.volumes_from_features(feats))
        timings["cost_volume"] = _ms(t)
        t = time.perf_counter()
        pooled = self.model.lrcr_context(feats) if volume_lrcr else (None, None)
        if pooled[0] is not None:
            timings["context"] = _ms(t)
        del feats
        if self.model.aggregates:
            t = time.perf_counter()
            self.model.aggregate_in_place(volumes, tl, tr)
            timings["aggregation"] = _ms(t)
        vol_l, vol_r = volumes
        return vol_l, vol_r, pooled, (unit_range(tl[0, 0].cpu().numpy()), unit_range(tr[0, 0].cpu().numpy()))

    def _disparity_steps(self, vol_l: Tensor, vol_r: Tensor, steps: int, every_step: bool,
                         guides: tuple[np.ndarray, np.ndarray], right_view: bool, timings: dict[str, float],
                         context: Context = (None, None)) -> tuple[list[tuple[Tensor, ...]], int]:
        """(disp_l, disp_r, att_l, att_r) at the working resolution for every step or only the last one, and the
        number of steps run. With a working-resolution LRCR: the coarse chain's read-out of its input volume
        (both views filled), then ``steps`` steps of it; else :meth:`_coarse_steps`."""
        if self.model.fine is None:
            return self._coarse_steps(vol_l, vol_r, steps, every_step, guides, right_view, timings, context)
        # the LRCR refines both views, so the right one is filled for it even when it is not asked for
        start, _ = self._coarse_steps(vol_l, vol_r, 0, False, guides, right_view or steps > 0, timings)
        if steps == 0:
            return start, 0
        t = time.perf_counter()
        left, right = self.fine_views(vol_l, vol_r, start[-1], guides)
        out = self.model.fine(left, right, steps, step_times=timings)
        timings["fine_lrcr"] = _ms(t)
        out = out if every_step else out[-1:]
        if self.postprocess.error_refill > 0:
            t = time.perf_counter()
            out = [self._error_refill(s, guides, right_view) for s in out]
            timings["error_refill"] = _ms(t)
        return out, steps

    def _error_refill(self, step: tuple[Tensor, ...], guides: tuple[np.ndarray, np.ndarray], right_view: bool
                      ) -> tuple[Tensor, ...]:
        """One step's (disp_l, disp_r, att_l, att_r) with the pixels whose error map exceeds ``error_refill``
        refilled by the preset's ``lr_fill`` (the right view only when ``right_view``, by its own fill)."""
        d_l, d_r, a_l, a_r = step
        d_l = error_refill(d_l, a_l, "left", guides[0], self.postprocess)
        if right_view:
            d_r = error_refill(d_r, a_r, "right", guides[1], self._right_fill_config())
        return d_l, d_r, a_l, a_r

    def fine_views(self, vol_l: Tensor, vol_r: Tensor, start: tuple[Tensor, ...],
                   guides: tuple[np.ndarray, np.ndarray]) -> tuple[FineView, FineView]:
        """The working-resolution LRCR's inputs: each view's working cost volume, starting disparity (``start``:
        the filled read-out, both views) and [0, 1] image."""
        fine = self.model.fine
        assert fine is not None
        radius = fine.cfg.radius
        images = [torch.from_numpy(np.ascontiguousarray(g))[None, None].to(self.device) for g in guides]
        return (FineView.from_volume(vol_l, start[0].float(), images[0], radius),
                FineView.from_volume(vol_r, start[1].float(), images[1], radius))

    def refinement_inputs(self, left: np.ndarray, right: np.ndarray, channel_order: str = "rgb"
                          ) -> tuple[FineView, FineView]:
        """A pair -> the working-resolution LRCR's inputs at this pipeline's own scale (what it refines at
        inference, for a pair of a size :meth:`at_size` leaves as it is): its training data."""
        tl, tr, _ = self.prepare(left, right, channel_order)
        with torch.no_grad():
            vol_l, vol_r, _, guides = self._volumes(tl, tr, {})
            start, _ = self._coarse_steps(vol_l, vol_r, 0, False, guides, True, {})
            return self.fine_views(vol_l, vol_r, start[-1], guides)

    def _coarse_steps(self, vol_l: Tensor, vol_r: Tensor, steps: int, every_step: bool,
                      guides: tuple[np.ndarray, np.ndarray], right_view: bool, timings: dict[str, float],
                      context: Context = (None, None)) -> tuple[list[tuple[Tensor, ...]], int]:
        """The volume's LRCR (coarse-to-fine or not) or WTA: (disp_l, disp_r, att_l, att_r) at the working
        resolution, read out as configured and filled, for every step or only the last one; and the number of
        steps run. ``guides``: both views in [0, 1] at that resolution.
        ``steps`` 0 reads out the LRCR's input volume instead of refining it (same read-out and filling).
        ``context``: both views' image context for an LRCR that takes one (:meth:`StereoModel.lrcr_context`)."""
        pp = self.postprocess
        t = time.perf_counter()
        if self.model.lrcr is None or (steps == 0 and self.model.coarse is None):
            d_l, d_r = winner_takes_all(vol_l), winner_takes_all(vol_r)
            if pp.subpixel:
                d_l, d_r = parabola_subpixel(vol_l, d_l), parabola_subpixel(vol_r, d_r)
            timings["wta"] = _ms(t)
            errors = consistency_maps(d_l, d_r)
            return [self._lr_fill(d_l, d_r, *errors, guides, right_view, timings)], 0 if self.is_learned else 1
        c_l, c_r = self.model.lrcr_volumes(vol_l, vol_r)
        if self.model.coarse is not None:
            timings["pool"] = _ms(t)
        t = time.perf_counter()
        if steps == 0:  # the coarse input volume's winners, through the same fine read-out
            d_l, d_r = winner_takes_all(c_l), winner_takes_all(c_r)
            coarse_steps = [(d_l, d_r, *consistency_maps(d_l, d_r), None, None)]
            steps_run = 0
        else:
            out = self.model.refine(c_l, c_r, steps=steps, early_exit=self.early_exit, keep_costs=every_step,
                                    step_times=timings, context=context)
            coarse_steps = [(out.disp_left[k], out.disp_right[k], out.attention_left[k], out.attention_right[k],
                             out.costs_left[k if every_step else -1], out.costs_right[k if every_step else -1])
                            for k in (range(out.steps_run) if every_step else [out.steps_run - 1])]
            steps_run = out.steps_run
        timings["lrcr"] = _ms(t)
        t = time.perf_counter()
        results = []
        for d_l, d_r, a_l, a_r, cost_l, cost_r in coarse_steps:
            if self.model.coarse is not None:
                d_l, d_r, a_l, a_r = self._fine_read_out(vol_l, vol_r, d_l, d_r, a_l, a_r)
            elif pp.subpixel:  # parabola around the winner of the step's cost tensor replaces the soft read-out
                d_l = parabola_subpixel(cost_l, winner_takes_all(cost_l))
                d_r = parabola_subpixel(cost_r, winner_takes_all(cost_r))
            results.append(self._lr_fill(d_l, d_r, a_l, a_r, guides, right_view, timings))
        timings["fine_read_out"] = round(_ms(t) - timings.get("lr_fill", 0.0), 2)
        return results, steps_run

    def _fine_read_out(self, vol_l: Tensor, vol_r: Tensor, d_l: Tensor, d_r: Tensor, a_l: Tensor, a_r: Tensor
                       ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Coarse disparities and attention -> the working resolution: the best cost of the working volume near
        the upsampled coarse estimate (sub-pixel when configured); attention resampled."""
        coarse = self.model.coarse
        assert coarse is not None
        f = self.model.pool_factor
        size = tuple(vol_l.shape[-2:])
        radius = coarse.window(f)
        sub = self.postprocess.subpixel
        fine_l = guided_disparity(vol_l, upsample_coarse_disparity(d_l, f, size), radius, sub)
        fine_r = guided_disparity(vol_r, upsample_coarse_disparity(d_r, f, size), radius, sub)
        return fine_l, fine_r, upsample_map(a_l, size), upsample_map(a_r, size)

    def _lr_fill(self, d_l: Tensor, d_r: Tensor, a_l: Tensor, a_r: Tensor, guides: tuple[np.ndarray, np.ndarray],
                 right_view: bool = True, timings: dict[str, float] | None = None) -> tuple[Tensor, ...]:
        """The left-right check and the filling of the left view (and the right one when ``right_view``), when
        switched on; with ``attention_fill`` also the pixels whose attention exceeds it."""
        pp = self.postprocess
        if not pp.lr_check:
            return d_l, d_r, a_l, a_r
        t = time.perf_counter()
        i_l, i_r = induced_disparities(d_l, d_r)
        tau = pp.attention_fill
        also_l, also_r = (a_l > tau, a_r > tau) if tau > 0 else (None, None)
        fill_l = left_right_fill(d_l, i_l, pp.lr_threshold, "left", guides[0], pp, also_l)
        fill_r = (left_right_fill(d_r, i_r, pp.lr_threshold, "right", guides[1], self._right_fill_config(), also_r)
                  if right_view else d_r)
        if timings is not None:
            timings["lr_fill"] = round(timings.get("lr_fill", 0.0) + _ms(t), 2)
        return fill_l, fill_r, a_l, a_r

    def _right_fill_config(self) -> PostProcessConfig:
        """The right view's fill settings: the preset's, but for the background fill where the
        working-resolution LRCR's ``right_view_fill`` asks for it."""
        fine = self.model.fine
        if fine is None or fine.cfg.right_view_fill == "as_left":
            return self.postprocess
        return replace(self.postprocess, lr_fill="background")

    def _finish(self, step: tuple[Tensor, ...], size: tuple[int, int], guides: tuple[np.ndarray, np.ndarray],
                right_view: bool, timings: dict[str, float] | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Upsample to the input size, the full-resolution step when on, then median / bilateral (each view
        guided by its own image)."""
        d_l, d_r, a_l, a_r = step
        disp = self._full_res(upsample_disparity(d_l, size)[0, 0].cpu().numpy(), guides, "left", timings)
        att = upsample_map(a_l, size)[0, 0].clamp(0, 1).cpu().numpy()
        disp = filter_disparity(disp, guides[0], self.postprocess)
        if not right_view:
            return disp, None, att, None  # type: ignore[return-value]
        disp_r = self._full_res(upsample_disparity(d_r, size)[0, 0].cpu().numpy(), guides, "right", timings)
        att_r = upsample_map(a_r, size)[0, 0].clamp(0, 1).cpu().numpy()
        disp_r = filter_disparity(disp_r, guides[1], self.postprocess)
        return disp, disp_r, att, att_r

    def _full_res(self, disp: np.ndarray, guides: tuple[np.ndarray, np.ndarray], view: str,
                  timings: dict[str, float] | None) -> np.ndarray:
        """The full-resolution sub-pixel step of one view's upsampled disparity, when switched on."""
        pp = self.postprocess
        if not pp.full_res_step:
            return disp
        t = time.perf_counter()
        target, source = guides if view == "left" else guides[::-1]
        out = full_res_subpixel(disp, target, source, pp.full_res_radius, pp.full_res_window, view,
                                pp.full_res_p1, pp.full_res_p2, pp.full_res_gradient_scale)
        if timings is not None:
            timings["full_res_step"] = round(timings.get("full_res_step", 0.0) + _ms(t), 2)
        return out


def _ms(t0: float) -> float:
    return round((time.perf_counter() - t0) * 1000.0, 2)
