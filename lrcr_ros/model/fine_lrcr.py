"""The working-resolution LRCR: two stacked ConvLSTMs and a comparative branch that refine both views' disparity
maps where the final output is read, after the coarse-to-fine chain's read-out and left-right fill.

Its channels do not depend on the disparity range: each step sees the aggregated costs at a few offsets around
its current estimate (read from a window gathered once around the starting disparity), the left-right
difference against the other view's current estimate warped in, the photometric error of that warp, the image
and the last step's learned error (attention) map. The inputs are computed at the working resolution and averaged
down by ``downsample``; the ConvLSTMs, the update and the error map run there, and the update and the error map
are upsampled (bilinear) back. With ``context`` a small branch of dilated convolutions sees each step's inputs
at a further reduced resolution and adds what it finds to the recurrence's inputs, so that a step can use
evidence from farther than its 3x3 convolutions reach. The last update convolution starts at zero, so an
untrained module returns its input. ``variant`` gives the paper's three ablations (w/o atten, w/o comp,
non-recurrent) of the same module.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..errors import InputError
from .comparative import consistency_error
from .convlstm import StackedConvLSTM
from .warp import column_grid, left_to_right, right_to_left, sample_rows


VARIANTS = ("full", "wo_atten", "wo_comp", "nonrecurrent")


@dataclass(frozen=True)
class FineLRCRConfig:
    """Shape and defaults of a :class:`FineLRCR` (the preset's ``fine_lrcr:`` block)."""

    channels: int = 8  # hidden channels of each ConvLSTM
    radius: int = 4  # the cost window: aggregated costs at round(D0) - radius .. round(D0) + radius
    taps: int = 2  # each step reads the window at D - taps .. D + taps (linear between levels)
    steps: int = 4  # recurrent steps (the pipeline's ``steps`` when the preset has this block)
    downsample: int = 2  # the recurrence runs at 1 / downsample of the working resolution
    max_update: float = 2.0  # a step moves a pixel by at most this many working pixels
    comparative_channels: int = 8
    # a context branch: each step's inputs averaged down by this further factor, three dilated convolutions
    # (dilation 1, 2, 4: a reach of about 7 x context x downsample working pixels) and upsampled back as
    # ``channels`` more input channels of the recurrence and the update (0: none)
    context: int = 0
    # how the right view's starting estimate is filled where it fails the left-right check: "background" (from
    # its nearest consistent neighbour; the fill the right view gets alone, a fraction of the guided fill's
    # time) or "as_left" (the preset's lr_fill, as the left view)
    right_view_fill: str = "background"
    # the paper's ablations (Table 1): "full"; "wo_atten" (the hand-made map 1 - exp(-|D - D'|) in place of the
    # learned one); "wo_comp" (no comparison of the views: no error map, no left-right difference inputs);
    # "nonrecurrent" (one step; its map is the hand-made one)
    variant: str = "full"
    weights: str | None = None  # checkpoint file under lrcr_ros/weights (or a path) holding ``fine_lrcr``

    def __post_init__(self) -> None:
        checks = [(self.channels >= 1, "channels must be at least 1"),
                  (self.radius >= 1, "radius must be at least 1"),
                  (1 <= self.taps <= self.radius, "taps must be in 1..radius"),
                  (0 <= self.steps <= 32, "steps must be in 0..32"),
                  (self.downsample in (1, 2, 4), "downsample must be 1, 2 or 4"),
                  (self.max_update > 0, "max_update must be positive"),
                  (self.comparative_channels >= 1, "comparative_channels must be at least 1"),
                  (self.context in (0, 2, 4, 8), "context must be 0 (none), 2, 4 or 8"),
                  (self.right_view_fill in ("background", "as_left"),
                   "right_view_fill must be background or as_left"),
                  (self.variant in VARIANTS, f"variant must be one of {', '.join(VARIANTS)}")]
        for ok, text in checks:
            if not ok:
                raise InputError(f"fine_lrcr: {text}")

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "FineLRCRConfig":
        known = {f.name for f in fields(FineLRCRConfig)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError(f"fine_lrcr: unknown settings {', '.join(unknown)} (known: {', '.join(sorted(known))})")
        return FineLRCRConfig(**d)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def input_channels(self) -> int:
        """Costs at 2 taps + 1 offsets, the left-right difference (signed, absolute), the partner-inside mask,
        the image, the photometric error and the attention map."""
        return 2 * self.taps + 1 + 6


# -- pure functions ---------------------------------------------------------------------------------------------
def cost_window(volume: Tensor, centre: Tensor, radius: int) -> Tensor:
    """(B, D, H, W) costs and (B, 1, H, W) integer-valued centres -> (B, 2 radius + 1, H, W): the costs at levels
    ``centre - radius .. centre + radius``; levels outside ``0 .. D-1`` get the pixel's highest cost."""
    dnum = volume.shape[1]
    levels = centre.long() + torch.arange(-radius, radius + 1, device=volume.device).view(1, -1, 1, 1)
    inside = (levels >= 0) & (levels < dnum)
    window = torch.gather(volume, 1, levels.clamp(0, dnum - 1)).float()
    return torch.where(inside, window, volume.amax(dim=1, keepdim=True).float())


def normalise_window(window: Tensor, clip: float = 20.0) -> Tensor:
    """Costs relative to each pixel's lowest, in units of the image's median spread (a cost scale that does
    not depend on the cost network or the aggregation's penalties), clipped at ``clip``."""
    rel = window - window.amin(dim=1, keepdim=True)
    return (rel / (rel.median() + 1e-6)).clamp(0, clip)


def costs_at(window: Tensor, offset: Tensor, taps: int) -> Tensor:
    """Read a (B, 2R+1, H, W) window (level ``k`` at offset ``k - R`` from its centre) at ``offset + j`` for
    ``j = -taps .. taps``, linear between levels and clamped to the window: (B, 2 taps + 1, H, W)."""
    radius = (window.shape[1] - 1) // 2
    shifts = torch.arange(radius - taps, radius + taps + 1, dtype=offset.dtype, device=offset.device)
    pos = (offset + shifts.view(1, -1, 1, 1)).clamp(0, 2 * radius)  # (B, 2 taps + 1, H, W) window positions
    lo = pos.floor().clamp(max=2 * radius - 1)
    frac = pos - lo
    lo_i = lo.long()
    return torch.lerp(torch.gather(window, 1, lo_i), torch.gather(window, 1, lo_i + 1), frac)


def partner_columns(disp: Tensor, view: str) -> Tensor:
    """Column of each pixel's match in the other view: ``x - D`` for the left view, ``x + D`` for the right."""
    sign = -1.0 if view == "left" else 1.0
    return column_grid(disp) + sign * disp


def induced_disparity(disp: Tensor, disp_other: Tensor, view: str) -> Tensor:
    """The other view's disparity at each pixel's match (``D'`` of the paper's comparative branch): warp.py's
    :func:`right_to_left` for the left view, :func:`left_to_right` for the right."""
    return right_to_left(disp, disp_other) if view == "left" else left_to_right(disp, disp_other)


def difference_channels(diff: Tensor) -> Tensor:
    """A left-right difference as two bounded channels: signed and absolute, in units of 4 px, clipped at 8 px."""
    return torch.cat([(diff / 4).clamp(-2, 2), (diff.abs() / 4).clamp(0, 2)], dim=1)


@dataclass
class FineView:
    """One view's inputs to the working-resolution LRCR, all (B, ·, H, W) at the working resolution."""

    disparity: Tensor  # the starting estimate (the read-out after the left-right fill)
    window: Tensor  # :func:`normalise_window` of :func:`cost_window` around ``centre``
    centre: Tensor  # round(starting disparity), the window's centre level
    image: Tensor  # the view's image in [0, 1]

    @staticmethod
    def from_volume(volume: Tensor, disparity: Tensor, image: Tensor, radius: int) -> "FineView":
        centre = torch.round(disparity)
        return FineView(disparity, normalise_window(cost_window(volume, centre, radius)), centre, image)


class FineLRCR(nn.Module):
    """Both views' disparities refined for ``steps`` steps; returns every step's (D_left, D_right, A_left,
    A_right)."""

    def __init__(self, cfg: FineLRCRConfig) -> None:
        super().__init__()
        self.cfg = cfg
        c, cin = cfg.channels, cfg.input_channels
        self.context = None
        if cfg.context:
            self.context = nn.Sequential(
                nn.Conv2d(cin, c, 3, padding=1), nn.ReLU(inplace=True),
                nn.Conv2d(c, c, 3, padding=2, dilation=2), nn.ReLU(inplace=True),
                nn.Conv2d(c, c, 3, padding=4, dilation=4), nn.ReLU(inplace=True))
            cin += c
        self.recurrence = StackedConvLSTM(cin, [c, c])
        self.update = nn.Sequential(nn.Conv2d(c + cin, c, 3, padding=1), nn.ReLU(inplace=True),
                                    nn.Conv2d(c, 1, 3, padding=1))
        nn.init.zeros_(self.update[-1].weight)
        nn.init.zeros_(self.update[-1].bias)
        self.comparative = None
        if cfg.variant == "full":  # the learned error map (the ablations have none)
            self.comparative = nn.Sequential(nn.Conv2d(c + 2, cfg.comparative_channels, 3, padding=1),
                                             nn.ReLU(inplace=True),
                                             nn.Conv2d(cfg.comparative_channels, 1, 3, padding=1))

    def step_inputs(self, view: FineView, other: FineView, disp: Tensor, induced: Tensor, name: str) -> Tensor:
        """The step's input channels computed at the working resolution (all but the attention map); ``induced``:
        :func:`induced_disparity` of ``disp``."""
        cols = partner_columns(disp, name)
        inside = ((cols >= 0) & (cols <= disp.shape[-1] - 1)).to(disp.dtype)
        photometric = (view.image - sample_rows(other.image, cols)).abs()
        costs = costs_at(view.window, disp - view.centre, self.cfg.taps)
        diff = difference_channels(disp - induced)
        if self.cfg.variant == "wo_comp":  # the views are not compared
            diff = torch.zeros_like(diff)
        return torch.cat([costs, diff, inside, view.image, 4 * photometric], dim=1)

    def low(self, x: Tensor) -> Tensor:
        """Working resolution -> the recurrence's (area average), channels-last for the convolutions."""
        f = self.cfg.downsample
        x = F.avg_pool2d(x, f, ceil_mode=True) if f > 1 else x
        return x.contiguous(memory_format=torch.channels_last)

    def forward(self, left: FineView, right: FineView, steps: int | None = None,
                step_times: dict[str, float] | None = None) -> list[tuple[Tensor, ...]]:
        """``steps`` (default: the config's) steps; ``step_times`` receives each step's milliseconds
        (``fine_lrcr_step_1`` ...)."""
        steps = self.cfg.steps if steps is None else int(steps)
        if self.cfg.variant == "nonrecurrent":
            steps = min(steps, 1)
        views = {"left": left, "right": right}
        other = {"left": "right", "right": "left"}
        disp = {k: v.disparity for k, v in views.items()}
        # each view's partner disparities, once per estimate: the comparative branch and the next step read them
        induced = {k: induced_disparity(disp[k], disp[other[k]], k) for k in views}
        att = {k: self.error_map(None, disp[k], induced[k]) for k in views}
        states: dict[str, Any] = {k: None for k in views}
        size = tuple(left.disparity.shape[-2:])
        out = []
        for step in range(steps):
            t = time.perf_counter()
            hidden, new = {}, {}
            for k, v in views.items():
                x = torch.cat([self.low(self.step_inputs(v, views[other[k]], disp[k], induced[k], k)), att[k]], dim=1)
                x = self.with_context(x)
                hidden[k], states[k] = self.recurrence(x, states[k])
                update = self.cfg.max_update * torch.tanh(self.update(torch.cat([hidden[k], x], dim=1)))
                new[k] = disp[k] + self.full(update, size)
            disp = new
            induced = {k: induced_disparity(disp[k], disp[other[k]], k) for k in views}
            att = {k: self.error_map(hidden[k], disp[k], induced[k]) for k in views}
            out.append((disp["left"], disp["right"], self.full(att["left"], size), self.full(att["right"], size)))
            if step_times is not None:
                step_times[f"fine_lrcr_step_{step + 1}"] = round((time.perf_counter() - t) * 1000.0, 2)
        return out

    def error_map(self, hidden: Tensor | None, disp: Tensor, induced: Tensor) -> Tensor:
        """A view's error (attention) map at the recurrence's resolution: learned from the hidden state and the
        left-right difference (the full model, after a step), the hand-made ``1 - exp(-|D - D'|)`` (before the
        first step, and always without the learned map), or zeros (the views not compared)."""
        if self.cfg.variant == "wo_comp":
            return self.low(torch.zeros_like(disp))
        if hidden is None or self.comparative is None:
            return self.low(consistency_error(disp, induced))
        diff = difference_channels(self.low(disp - induced))
        return torch.sigmoid(self.comparative(torch.cat([hidden, diff], dim=1)))

    def with_context(self, x: Tensor) -> Tensor:
        """The recurrence's inputs with the context branch's channels appended (as they are without one)."""
        if self.context is None:
            return x
        f = self.cfg.context
        ctx = self.context(F.avg_pool2d(x, f, ceil_mode=True))
        ctx = F.interpolate(ctx, size=tuple(x.shape[-2:]), mode="bilinear", align_corners=False)
        return torch.cat([x, ctx.contiguous(memory_format=torch.channels_last)], dim=1)

    def full(self, x: Tensor, size: tuple[int, ...]) -> Tensor:
        """The recurrence's resolution -> the working resolution (bilinear), contiguous."""
        if self.cfg.downsample > 1:
            x = F.interpolate(x, size=size, mode="bilinear", align_corners=False)
        return x.contiguous()
