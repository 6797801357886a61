"""Cost network + (optional) aggregation + LRCR, built from a preset: the learned part of the pipeline."""
from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..checkpoint import read_checkpoint
from ..errors import InputError
from ..presets import Preset
from .cost_net import MCCNN_CHANNELS, RECEPTIVE_RADIUS, CostNetSpec, MatchingCostNet, load_pretrained_mccnn
from .cbca import CBCAConfig, cross_aggregate_pair
from .coarse import CoarseConfig, pool_volume
from .cost_volume import (INVALID_COST, cost_volumes, one_sided_cost_volumes, one_sided_layout, resolve_head,
                          two_sided_frame)
from .fine_lrcr import FineLRCR, FineLRCRConfig
from .lrcr import LRCR, LRCRConfig, LRCROutput
from .sgm import SGMConfig, sgm_aggregate


def build_cost_net(preset: Preset, load_pretrained: bool = True) -> MatchingCostNet:
    """The preset's cost network, with pretrained MC-CNN weights when it asks for them (and
    ``load_pretrained``: a checkpoint that carries its own cost-network weights needs no mccnn wheel), or with
    the weights of the tower file ``cost_network.weights`` names (:meth:`Preset.cost_weights_path`)."""
    spec_d = dict(preset.cost_network)
    weights = spec_d.pop("weights", None)
    spec = CostNetSpec.from_dict(spec_d)
    if weights == "pretrained" and load_pretrained:
        return load_pretrained_mccnn(spec.kind)
    if weights == "pretrained":  # the layout of the pretrained weights, to be filled from a checkpoint
        spec = CostNetSpec.from_dict({**spec_d, "channels": MCCNN_CHANNELS.get(spec.kind, spec.channels)})
    net = MatchingCostNet(spec)
    tower = preset.cost_weights_path()
    if tower is not None:  # a distilled tower (lrcr_ros/train/distil.py)
        load_checkpoint_entry(net, tower, "cost_net", preset)
    return net


def load_checkpoint_entry(module: nn.Module, path: Path, entry: str, preset: Preset) -> None:
    """Fill ``module`` strictly from the ``entry`` of the checkpoint at ``path`` that ``preset`` names: a file
    without it, or whose weights do not fit, is one InputError naming the file."""
    ckpt = read_checkpoint(path)
    if ckpt.get(entry) is None:
        raise InputError(f"checkpoint {path} has no {entry} weights but preset {preset.name!r} needs them")
    try:
        module.load_state_dict(ckpt[entry], strict=True)
    except RuntimeError as exc:  # missing/unexpected keys or shapes: say which, in one line
        raise _misfit(path, preset, exc) from None


def coarse_config(preset: Preset) -> CoarseConfig | None:
    """The preset's coarse-to-fine settings, or None for an LRCR at the working resolution (or WTA)."""
    return CoarseConfig.from_dict(preset.coarse_lrcr) if preset.coarse_lrcr else None


def lrcr_levels(preset: Preset) -> int:
    """The disparities the LRCR's channels stand for: the coarse levels, or the working-resolution range."""
    coarse = coarse_config(preset)
    return coarse.levels if coarse is not None else preset.num_disparities


def lrcr_config(preset: Preset) -> LRCRConfig:
    return LRCRConfig.from_dict({**preset.lrcr, "num_disparities": lrcr_levels(preset)})


def default_steps(preset: Preset) -> int:
    """The recurrent steps a preset runs unless told otherwise: its working-resolution LRCR's, else its LRCR's;
    1 without either (WTA)."""
    if preset.fine_lrcr:
        return int(FineLRCRConfig.from_dict(preset.fine_lrcr).steps)
    return int(lrcr_config(preset).steps) if preset.method == "lrcr" else 1


# LRCR settings that change what trained weights compute without changing their shapes (the loader's strict
# state-dict check cannot see them); the read-out, the number of steps and early exit stay free at inference.
TRAINED_LRCR_SETTINGS = ("variant", "residual", "accumulate", "attention_gate", "share_views", "normalize_input")


def saved_lrcr_settings(ckpt: dict) -> dict | None:
    """The LRCR settings a checkpoint was trained with, as stored in its preset (None if it has none)."""
    saved = (ckpt.get("preset") or {}).get("lrcr")
    return saved if isinstance(saved, dict) else None


def check_trained_lrcr_settings(preset: Preset, ckpt: dict, path: Path) -> None:
    """InputError when ``preset`` runs the checkpoint's LRCR weights with other :data:`TRAINED_LRCR_SETTINGS`
    than they were trained with (e.g. a preset file pointing at a run trained with ``accumulate: true``)."""
    saved = saved_lrcr_settings(ckpt)
    if preset.method != "lrcr" or saved is None:
        return
    try:
        trained = LRCRConfig.from_dict({**saved, "num_disparities": lrcr_levels(preset)})
    except InputError:
        return  # settings of another version of the package: the strict state-dict check speaks for them
    ours = lrcr_config(preset)
    diff = [f"{k}: {getattr(trained, k)!r} (the preset: {getattr(ours, k)!r})"
            for k in TRAINED_LRCR_SETTINGS if getattr(trained, k) != getattr(ours, k)]
    if diff:
        raise InputError(f"checkpoint {path} was trained with other LRCR settings than preset {preset.name!r} "
                         f"gives it: {'; '.join(diff)}; set them in the preset's lrcr: as the checkpoint has")


def replicate_columns(maps: Tensor, first: list[int], width: int) -> Tensor:
    """Columns ``first[i] .. first[i] + width - 1`` of each (C, H, W) map ``maps[i]``, those outside
    ``0 .. W - 1`` repeating the nearest border column; one channels-last (N, C, H, width) copy."""
    n_img, c, h, w = maps.shape
    starts = torch.tensor(first, device=maps.device)[:, None, None]
    cols = (starts + torch.arange(width, device=maps.device)).clamp_(0, w - 1)  # (N, 1, width)
    rows = torch.arange(n_img * h, device=maps.device).view(n_img, h, 1) * w + cols  # into the (N H W, C) rows
    picked = maps.permute(0, 2, 3, 1).reshape(-1, c).index_select(0, rows.flatten())
    return picked.view(n_img, h, width, c).permute(0, 3, 1, 2)


@dataclass(frozen=True)
class PairFeatures:
    """Cost-network features of the left views then the right views (stacked on dim 0) and where they sit:
    column ``c`` of a left map is image column ``x = c``, of a right map ``x = c - right_lead``; the images are
    ``width`` columns wide (``right_lead`` > 0: the one-sided border padding of :meth:`StereoModel.features`)."""

    maps: Tensor
    width: int
    right_lead: int = 0

    def views(self) -> tuple[Tensor, Tensor]:
        """Both views' maps as (B, C, H, W) views over the image columns ``0 .. W-1``."""
        b, w, lead = self.maps.shape[0] // 2, self.width, self.right_lead
        return self.maps[:b, ..., :w], self.maps[b:, ..., lead:lead + w]


class StereoModel(nn.Module):
    """Standardised gray images at working resolution -> cost volumes -> (SGM) -> LRCR (or none, for WTA)."""

    def __init__(self, preset: Preset, load_pretrained: bool = True) -> None:
        super().__init__()
        self.preset = preset
        self.cost_net = build_cost_net(preset, load_pretrained)
        self.cross_aggregation = CBCAConfig.from_dict(preset.cross_aggregation or {})
        self.aggregation = SGMConfig.from_dict(preset.aggregation or {})
        self.lrcr: LRCR | None = LRCR(lrcr_config(preset)) if preset.method == "lrcr" else None
        self.coarse: CoarseConfig | None = coarse_config(preset)
        self.fine: FineLRCR | None = (FineLRCR(FineLRCRConfig.from_dict(preset.fine_lrcr)) if preset.fine_lrcr
                                      else None)
        self.feature_dtype = torch.float32  # bfloat16: the feature tower and the volume's products (.precision)

    @property
    def num_disparities(self) -> int:
        return self.preset.num_disparities

    def at_geometry(self, preset: Preset) -> "StereoModel":
        """This model's weights under ``preset``, the same preset at another range
        (:meth:`Preset.with_max_disparity`) or working scale (:meth:`Preset.at_size`): a shallow copy sharing
        every module and parameter."""
        free = {"max_disparity": 0, "scale": 0}
        if preset.to_dict() | free != self.preset.to_dict() | free:
            raise ValueError(f"at_geometry takes the same preset at another range or scale, not {preset.name!r}")
        moved = copy.copy(self)
        moved.preset = preset
        return moved

    def volumes(self, left: Tensor, right: Tensor) -> tuple[Tensor, Tensor]:
        """(B, 1, h, w) standardised images -> both views' (B, D, h, w) cost volumes (one feature pass a view),
        aggregated when the preset asks for it."""
        vol_l, vol_r, _ = self.volumes_and_features(left, right)
        return vol_l, vol_r

    def volumes_and_features(self, left: Tensor, right: Tensor) -> tuple[Tensor, Tensor, PairFeatures]:
        """:meth:`volumes`, and the features they were computed from (left views, then right views)."""
        feats = self.features(left, right)
        vol_l, vol_r = self.volumes_from_features(feats)
        return (*self.aggregate(vol_l, vol_r, left, right), feats)

    def features(self, left: Tensor, right: Tensor) -> PairFeatures:
        """Features of the left then the right images, one tower pass for both.

        With ``pad_borders`` the images are first extended by replicating their border columns, as OpenCV's
        StereoSGBM users do: the left image on its right and the right image on its left, by at least the
        disparity range less one (:func:`~.cost_volume.one_sided_layout`). Every pixel's partner at every
        level then lies inside the other view: pixels whose partner falls outside the other image get
        ordinary, uninformative costs instead of a forbidden range, and aggregation carries the disparity of
        their neighbours into them.

        The tower runs on the images extended by only its receptive radius ``r``: every feature column more
        than ``r`` past a replicated border equals the one ``r`` past it, so the rest of the extension is
        copied (:func:`replicate_columns`) instead of computed (the same values; about a sixth of the
        default's tower work at range 128).
        """
        w = left.shape[-1]
        if not self.preset.pad_borders:
            return PairFeatures(self.cost_net.features(torch.cat([left, right], 0), self.feature_dtype), w)
        lead, r, b = self.num_disparities - 1, RECEPTIVE_RADIUS, left.shape[0]
        _, width = one_sided_layout(w, self.num_disparities)
        images = F.pad(torch.cat([left, right], 0), (r, r, 0, 0), mode="replicate")
        maps = self.cost_net.features(images, self.feature_dtype)  # column j: image column x = j - r
        return PairFeatures(replicate_columns(maps, [r] * b + [r - lead] * b, width), w, lead)

    @property
    def aggregates(self) -> bool:
        """Whether the preset aggregates its cost volumes (cross-based and / or semi-global)."""
        return self.cross_aggregation.enabled or self.aggregation.enabled

    def aggregate(self, vol_l: Tensor, vol_r: Tensor, left: Tensor, right: Tensor) -> tuple[Tensor, Tensor]:
        """Cross-based then semi-global aggregation of both volumes (each guided by the images), as enabled;
        MC-CNN's order. Unchanged when neither is on."""
        volumes = [vol_l, vol_r]
        del vol_l, vol_r
        self.aggregate_in_place(volumes, left, right)
        return volumes[0], volumes[1]

    def aggregate_in_place(self, volumes: list[Tensor], left: Tensor, right: Tensor) -> None:
        """:meth:`aggregate` of ``[vol_l, vol_r]``, replacing the list's items by their aggregates.

        On the CPU the views are aggregated one at a time and each raw volume is dropped from the list as
        soon as its aggregate exists: where the list holds the only reference, the peak is three volumes
        (the right raw one and both aggregates) instead of four (at range 512, 384 levels of a 360x480
        working image are 265 MB a volume)."""
        volumes[:] = cross_aggregate_pair(volumes[0], volumes[1], left, right, self.cross_aggregation)
        if not self.aggregation.enabled:
            return
        if volumes[0].device.type == "cpu":  # one view at a time: no stacked copy of both volumes at the peak
            for i, guide in enumerate((left, right)):
                volumes[i] = sgm_aggregate(volumes[i], self.aggregation, guide)
            return
        b = volumes[0].shape[0]
        agg = sgm_aggregate(torch.cat(volumes, 0), self.aggregation, torch.cat([left, right], 0))
        volumes[:] = [agg[:b], agg[b:]]

    def volumes_from_features(self, features: PairFeatures) -> tuple[Tensor, Tensor]:
        """Both views' features (:meth:`features`) -> both views' (B, D, H, W) cost volumes."""
        b, dnum, head = features.maps.shape[0] // 2, self.num_disparities, self.preset.cost_head
        left, right = features.maps[:b], features.maps[b:]
        if not features.right_lead:
            return cost_volumes(self.cost_net, left, right, dnum, head)
        if resolve_head(self.cost_net, head) == "fast":
            return one_sided_cost_volumes(left, right, dnum, features.width, INVALID_COST["fast"])
        return cost_volumes(self.cost_net, *two_sided_frame(left, right, dnum, features.width), dnum, head,
                            crop=features.right_lead)

    @property
    def pool_factor(self) -> int:
        """How much the LRCR's volume is pooled from the working resolution's (1: the LRCR runs there)."""
        return self.coarse.pool_factor(self.num_disparities) if self.coarse is not None else 1

    def lrcr_volumes(self, vol_l: Tensor, vol_r: Tensor) -> tuple[Tensor, Tensor]:
        """The volumes the LRCR refines: pooled to its levels (coarse-to-fine presets), else unchanged."""
        if self.coarse is None:
            return vol_l, vol_r
        f, k = self.pool_factor, self.coarse.levels
        return pool_volume(vol_l, f, k), pool_volume(vol_r, f, k)

    def lrcr_context(self, features: PairFeatures) -> tuple[Tensor, Tensor] | tuple[None, None]:
        """Both views' features (:meth:`features`) -> each view's context at the LRCR's resolution (border
        padding cropped, pooled by :attr:`pool_factor`, scaled to unit mean square); (None, None) when the
        LRCR takes none."""
        if self.lrcr is None or not self.lrcr.cfg.context_channels:
            return None, None
        c = self.lrcr.cfg.context_channels
        views = features.views()
        if views[0].shape[1] != c:
            raise InputError(f"the LRCR takes {c} context channels but the cost network gives {views[0].shape[1]}")
        f = self.pool_factor
        if f > 1:  # pooled in the features' own dtype (float accumulation), then float32: 1 / f^2 of the copy
            views = tuple(F.avg_pool2d(v, f, ceil_mode=True) for v in views)
        gain = c ** 0.5 if self.cost_net.normalises_features else 1.0
        return tuple((v.float() * gain).contiguous() for v in views)

    def refine(self, vol_l: Tensor, vol_r: Tensor, steps: int | None = None,
               early_exit: float | None = None, keep_costs: bool = True,
               step_times: dict[str, float] | None = None,
               context: tuple[Tensor, Tensor] | tuple[None, None] = (None, None)) -> LRCROutput:
        if self.lrcr is None:
            raise RuntimeError("this preset has no LRCR (method: wta)")
        return self.lrcr(vol_l, vol_r, steps=steps, early_exit=early_exit, keep_costs=keep_costs,
                         step_times=step_times, context_left=context[0], context_right=context[1])


def load_stereo_model(preset: Preset) -> StereoModel:
    """Build the model and load the preset's checkpoint, strictly (missing or unexpected keys are an error)."""
    if not preset.weights:
        model = StereoModel(preset)
    else:
        path = preset.weights_path()
        ckpt = read_checkpoint(path)
        if preset.cost_weights_path() is not None:  # the preset's own tower replaces the checkpoint's
            ckpt = {**ckpt, "cost_net": None}
        model = StereoModel(preset, load_pretrained=ckpt.get("cost_net") is None)
        if model.lrcr is not None and ckpt.get("lrcr") is None:
            raise InputError(f"checkpoint {path} has no LRCR weights but preset {preset.name!r} needs them")
        check_trained_lrcr_settings(preset, ckpt, path)
        try:
            if ckpt.get("cost_net") is not None:
                model.cost_net.load_state_dict(ckpt["cost_net"], strict=True)
            if model.lrcr is not None:
                model.lrcr.load_state_dict(ckpt["lrcr"], strict=True)
        except RuntimeError as exc:  # missing/unexpected keys or shapes: say which, in one line
            raise _misfit(path, preset, exc) from None
    if model.fine is not None:
        load_fine_lrcr(model.fine, preset)
    model.eval()
    return model


def _misfit(path: Path, preset: Preset, exc: RuntimeError) -> InputError:
    """load_state_dict's error (missing/unexpected keys or shapes) as one line naming the checkpoint."""
    detail = " ".join(str(exc).split())[:300]
    return InputError(f"checkpoint {path} does not fit preset {preset.name!r}: {detail}")


def load_fine_lrcr(fine: FineLRCR, preset: Preset) -> None:
    """Fill the working-resolution LRCR from the checkpoint ``fine_lrcr.weights`` names (strictly); without
    one it keeps its initial weights, which return the read-out unchanged."""
    path = preset.fine_weights_path()
    if path is None:
        return
    load_checkpoint_entry(fine, path, "fine_lrcr", preset)
