"""Cross-based cost aggregation (Zhang et al. 2009), the first aggregation stage of MC-CNN's pipeline.

Each pixel ``p`` gets four arms (left, right, up, down): an arm grows pixel by pixel while the intensity stays
within ``intensity`` of ``I(p)`` and is shorter than ``distance``. For the left volume at disparity ``d`` the
arms of ``p`` in the left image and of its partner ``p - d`` in the right image are intersected (the shorter
wins), so the support region does not straddle an edge in either view. One iteration averages the costs over the
upright cross: a horizontal segment within the horizontal arms, then the vertical arms over those segments
(``sum / count``). Every disparity slice is aggregated independently, so slices are processed in chunks.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor

from ..settings import Settings

ARMS = ("left", "right", "up", "down")
_STEPS = {"left": (0, -1), "right": (0, 1), "up": (-1, 0), "down": (1, 0)}


@dataclass
class CBCAConfig(Settings):
    """Cross-based cost aggregation: arms by intensity and length, averaged over the cross ``iterations`` times."""

    SECTION: ClassVar[str] = "cross aggregation"

    enabled: bool = False
    intensity: float = 0.2  # arm stops at |I(q) - I(p)| >= intensity (standardised image units)
    distance: int = 9  # arm length < distance pixels
    iterations: int = 2
    chunk: int = 16  # disparity slices aggregated at a time (memory)

    def __post_init__(self) -> None:
        if self.enabled and (self.intensity <= 0 or self.distance < 1 or self.iterations < 1 or self.chunk < 1):
            raise ValueError("cross aggregation needs intensity > 0, distance >= 1, iterations >= 1, chunk >= 1")


def arm_lengths(image: Tensor, intensity: float, distance: int) -> dict[str, Tensor]:
    """(H, W) image -> arm lengths (int64, 0 .. distance - 1) for each of :data:`ARMS`; arms end at the border."""
    h, w = image.shape
    m = distance
    padded = F.pad(image[None, None], (m, m, m, m), value=float("nan"))[0, 0]  # nan never passes the test
    out = {}
    for name in ARMS:
        dy, dx = _STEPS[name]
        alive = torch.ones((h, w), dtype=torch.bool, device=image.device)
        arm = torch.zeros((h, w), dtype=torch.int64, device=image.device)
        for k in range(1, distance):
            q = padded[m + k * dy: m + k * dy + h, m + k * dx: m + k * dx + w]
            alive &= (q - image).abs() < intensity
            arm += alive
        out[name] = arm
    return out


def partner_arms(arms: Tensor, disparities: range, direction: int, fill: int) -> Tensor:
    """(H, W) arms of the other view -> (len(disparities), H, W) read at each pixel's partner ``x + direction*d``.

    ``direction`` is -1 for the left volume (partner ``x - d`` in the right image) and +1 for the right one.
    Pixels whose partner is outside the image get ``fill``.
    """
    h, w = arms.shape
    out = arms.new_full((len(disparities), h, w), fill)
    for i, d in enumerate(disparities):
        if d >= w:
            continue
        if direction < 0:
            out[i, :, d:] = arms[:, : w - d]
        else:
            out[i, :, : w - d] = arms[:, d:]
    return out


def segment_sum(values: Tensor, before: Tensor, after: Tensor) -> Tensor:
    """Sum of ``values`` (..., W) over ``[x - before, x + after]`` along the last axis (indices clipped to the row)."""
    w = values.shape[-1]
    cs = F.pad(values.cumsum(-1), (1, 0))
    x = torch.arange(w, device=values.device)
    hi = (x + after + 1).clamp(max=w)
    lo = (x - before).clamp(min=0)
    return cs.gather(-1, hi) - cs.gather(-1, lo)


def cross_average(cost: Tensor, arms: dict[str, Tensor], iterations: int) -> Tensor:
    """(D, H, W) costs averaged ``iterations`` times over each pixel's cross region given by (D, H, W) arms."""
    left, right = arms["left"], arms["right"]
    up, down = arms["up"].transpose(1, 2), arms["down"].transpose(1, 2)
    count_h = (left + right + 1).to(cost.dtype)
    count = segment_sum(count_h.transpose(1, 2), up, down)  # (D, W, H)
    out = cost
    for _ in range(iterations):
        horizontal = segment_sum(out, left, right)
        out = (segment_sum(horizontal.transpose(1, 2), up, down) / count).transpose(1, 2)
    return out.contiguous()


def cross_aggregate(cost: Tensor, own: Tensor, other: Tensor, view: str, cfg: CBCAConfig) -> Tensor:
    """(1, D, H, W) cost of ``view`` ('left' or 'right') aggregated over crosses intersected with the partner's.

    ``own`` and ``other`` are (H, W) images of this view and of the other one.
    """
    return _aggregate_with_arms(cost, arm_lengths(own, cfg.intensity, cfg.distance),
                                arm_lengths(other, cfg.intensity, cfg.distance), view, cfg)


def _aggregate_with_arms(cost: Tensor, own_arms: dict[str, Tensor], other_arms: dict[str, Tensor], view: str,
                         cfg: CBCAConfig) -> Tensor:
    """:func:`cross_aggregate` from the two images' :func:`arm_lengths`."""
    if cost.dim() != 4 or cost.shape[0] != 1:
        raise ValueError(f"cross_aggregate takes one (1, D, H, W) volume, got {tuple(cost.shape)}")
    if view not in ("left", "right"):
        raise ValueError(f"view must be 'left' or 'right', got {view!r}")
    dnum = cost.shape[1]
    direction = -1 if view == "left" else 1
    out = torch.empty_like(cost[0])
    for d0 in range(0, dnum, cfg.chunk):
        ds = range(d0, min(dnum, d0 + cfg.chunk))
        arms = {name: torch.minimum(own_arms[name].expand(len(ds), -1, -1),
                                    partner_arms(other_arms[name], ds, direction, cfg.distance))
                for name in ARMS}
        out[d0: d0 + len(ds)] = cross_average(cost[0, d0: d0 + len(ds)], arms, cfg.iterations)
    return out[None]


def cross_aggregate_pair(vol_l: Tensor, vol_r: Tensor, left: Tensor, right: Tensor, cfg: CBCAConfig
                         ) -> tuple[Tensor, Tensor]:
    """Both views' (B, D, H, W) volumes, guided by (B, 1, H, W) images; unchanged when ``cfg`` is off.
    Each image's arms are computed once and serve both views."""
    if not cfg.enabled:
        return vol_l, vol_r
    out_l, out_r = [], []
    for i in range(vol_l.shape[0]):
        arms_l = arm_lengths(left[i, 0], cfg.intensity, cfg.distance)
        arms_r = arm_lengths(right[i, 0], cfg.intensity, cfg.distance)
        out_l.append(_aggregate_with_arms(vol_l[i:i + 1], arms_l, arms_r, "left", cfg))
        out_r.append(_aggregate_with_arms(vol_r[i:i + 1], arms_r, arms_l, "right", cfg))
    return torch.cat(out_l), torch.cat(out_r)
