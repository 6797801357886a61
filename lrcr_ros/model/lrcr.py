"""The Left-Right Comparative Recurrent model over a pair of cost volumes."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..settings import Settings
from .comparative import ComparativeBranch, consistency_maps, induced_disparities
from .convlstm import State, StackedConvLSTM
from .disparity import local_soft_argmin, soft_argmin

VARIANTS = ("full", "wo_comp", "wo_atten", "nonrecurrent")


@dataclass
class LRCRConfig(Settings):
    """Shape and behaviour of :class:`LRCR` (stored in checkpoints and preset files).

    ``hidden`` defaults to the paper's ``[D, 2D, 2D, D]`` and ``head_channels`` to ``D``. ``residual`` adds the
    input cost volume (times a learned scale) to the head's output, so step 1 starts from the raw volume's
    estimate; the paper presets leave it off. ``share_views`` runs the right view through the left view's weights
    on horizontally flipped volumes (a flipped right volume is a left volume of the mirrored pair); off gives the
    paper's two parallel networks. ``accumulate`` (with ``residual``) adds each step after the first to the
    previous step's cost tensor instead of the input volume, so the steps are successive updates (as RAFT's)
    rather than independent corrections of the same input. ``attention_gate`` (with ``accumulate``) multiplies
    each later step's update by the last step's error map, pixel by pixel, so the map decides where the model
    refines (the w/o comp and non-recurrent variants, which have no map, stay ungated).
    ``regression`` chooses the inference read-out:
    ``soft`` (equation (2) over all disparities) or ``local`` (soft-argmin within ``local_radius`` of the
    winner); training uses ``train_regression`` (``soft``, the paper's, or ``local``, that window).
    """

    SECTION: ClassVar[str] = "LRCR"

    num_disparities: int = 64
    hidden: list[int] | None = None
    head_channels: int | None = None
    kernel_size: int = 3
    steps: int = 5
    variant: str = "full"
    residual: bool = False
    accumulate: bool = False
    attention_gate: bool = False
    share_views: bool = False
    comparative_channels: int = 16
    comparative_init: str = "random"  # or "consistency": the branch starts as a left-right check (then learns)
    regression: str = "soft"
    local_radius: int = 2
    train_regression: str = "soft"
    early_exit: float | None = None
    cost_scale_init: float = 10.0
    normalize_input: bool = False  # subtract each pixel's minimum cost, so the input is relative costs >= 0
    # channels of per-pixel image context (the cost network's features of each view, at the LRCR's resolution)
    # fed to the first ConvLSTM layer beside the cost volume and the error map: where the volume alone is
    # ambiguous the refinement can see which pixels look alike (0: the paper's input, volume and error map only)
    context_channels: int = 0

    def __post_init__(self) -> None:
        d = self.num_disparities
        if d < 2:
            raise ValueError(f"num_disparities must be at least 2, got {d}")
        if self.variant not in VARIANTS:
            raise ValueError(f"unknown LRCR variant {self.variant!r}; expected one of {', '.join(VARIANTS)}")
        for key in ("regression", "train_regression"):
            if getattr(self, key) not in ("soft", "local"):
                raise ValueError(f"{key} must be 'soft' or 'local', got {getattr(self, key)!r}")
        if self.hidden is None:
            self.hidden = [d, 2 * d, 2 * d, d]
        if self.head_channels is None:
            self.head_channels = d
        if self.accumulate and not self.residual:
            raise ValueError("accumulate needs residual: true (it adds each step's output to the previous one)")
        if self.attention_gate and not self.accumulate:
            raise ValueError("attention_gate needs accumulate: true (it gates each step's update)")
        if self.steps < 1:
            raise ValueError(f"steps must be at least 1, got {self.steps}")
        if self.context_channels < 0:
            raise ValueError(f"context_channels must be >= 0, got {self.context_channels}")

    @property
    def has_error_maps(self) -> bool:
        """Whether the steps feed error maps forward (full: learned; w/o atten: |D - D'|-based); w/o comp and
        non-recurrent feed none."""
        return self.variant in ("full", "wo_atten")


@dataclass
class LRCROutput:
    """Per-step results; index -1 is the final step. Maps are (B, 1, H, W)."""

    disp_left: list[Tensor] = field(default_factory=list)
    disp_right: list[Tensor] = field(default_factory=list)
    attention_left: list[Tensor] = field(default_factory=list)
    attention_right: list[Tensor] = field(default_factory=list)
    costs_left: list[Tensor] = field(default_factory=list)
    costs_right: list[Tensor] = field(default_factory=list)

    @property
    def steps_run(self) -> int:
        return len(self.disp_left)

    @property
    def cost_left(self) -> Tensor:
        """The final step's cost tensor of the left view."""
        return self.costs_left[-1]

    @property
    def cost_right(self) -> Tensor:
        return self.costs_right[-1]


class ViewNetwork(nn.Module):
    """Stacked ConvLSTM + three 1x1 convolutions: (cost volume, error map) -> refined cost tensor."""

    def __init__(self, cfg: LRCRConfig) -> None:
        super().__init__()
        d = cfg.num_disparities
        assert cfg.hidden is not None and cfg.head_channels is not None
        self.lstm = StackedConvLSTM(d + 1 + cfg.context_channels, cfg.hidden, cfg.kernel_size)
        hc = cfg.head_channels
        self.head = nn.Sequential(
            nn.Conv2d(self.lstm.out_channels, hc, 1), nn.ReLU(),
            nn.Conv2d(hc, hc, 1), nn.ReLU(),
            nn.Conv2d(hc, d, 1),
        )
        self.residual = cfg.residual
        self.attention_gate = cfg.attention_gate and cfg.has_error_maps
        if cfg.residual:
            self.cost_scale = nn.Parameter(torch.tensor(float(cfg.cost_scale_init)))
            nn.init.zeros_(self.head[-1].weight)
            nn.init.zeros_(self.head[-1].bias)

    def cost_gates(self, cost: Tensor, context: Tensor | None = None) -> Tensor:
        """The first ConvLSTM layer's input convolution of what stays fixed over the steps (the cost volume and
        the context, with the bias), computed once per frame: only the error map's part changes per step.
        Input channel order: cost volume, error map, context."""
        conv = self.lstm.layers[0].conv_x
        d = cost.shape[1]
        if context is None:
            return F.conv2d(cost, conv.weight[:, :d], conv.bias, padding=conv.padding)
        weight = torch.cat([conv.weight[:, :d], conv.weight[:, d + 1:]], 1)
        return F.conv2d(torch.cat([cost, context], 1), weight, conv.bias, padding=conv.padding)

    def forward(self, cost: Tensor, error: Tensor, state: list[State] | None,
                previous: Tensor | None = None, cost_gates: Tensor | None = None,
                context: Tensor | None = None) -> tuple[Tensor, list[State]]:
        """The refined cost tensor; a residual head adds ``previous`` (the last step's) or the scaled input;
        with ``attention_gate`` the update to ``previous`` is weighted by ``error`` per pixel. ``cost_gates``:
        :meth:`cost_gates` of ``cost`` (and ``context``), computed once for all steps (the same result)."""
        if cost_gates is None:
            parts = [cost, error] + ([context] if context is not None else [])
            h, state = self.lstm(torch.cat(parts, dim=1), state)
        else:
            conv = self.lstm.layers[0].conv_x
            d = cost.shape[1]
            gates = cost_gates + F.conv2d(error, conv.weight[:, d: d + 1], padding=conv.padding)
            h, state = self.lstm(None, state, first_gates=gates)
        out = self.head(h)
        if self.attention_gate and previous is not None:
            out = out * error
        if self.residual:
            out = out + (self.cost_scale * cost if previous is None else previous)
        return out, state


class LRCR(nn.Module):
    """T recurrent steps over both views' cost volumes, guided by learned left-right error maps."""

    def __init__(self, cfg: LRCRConfig) -> None:
        super().__init__()
        self.cfg = cfg
        n_views = 1 if cfg.share_views else 2
        self.views = nn.ModuleList([ViewNetwork(cfg) for _ in range(n_views)])
        self.comparative = nn.ModuleList(
            [ComparativeBranch(cfg.num_disparities, cfg.comparative_channels, cfg.comparative_init)
             for _ in range(n_views)]
            if cfg.variant == "full" else [])

    # -- helpers for the two layouts (shared weights on flipped right views, or two networks) -----------------
    def _view_inputs(self, cost_l: Tensor, cost_r: Tensor, ctx_l: Tensor | None, ctx_r: Tensor | None
                     ) -> list[tuple[Tensor, Tensor]]:
        """Per view network: (its cost volume, the first-layer gates of that volume and its context), fixed
        over the steps."""
        if self.cfg.share_views:
            cost = torch.cat([cost_l, cost_r.flip(-1)], 0)
            ctx = None if ctx_l is None or ctx_r is None else torch.cat([ctx_l, ctx_r.flip(-1)], 0)
            return [(cost, self.views[0].cost_gates(cost, ctx))]
        return [(cost_l, self.views[0].cost_gates(cost_l, ctx_l)), (cost_r, self.views[1].cost_gates(cost_r, ctx_r))]

    def _run_views(self, inputs: list[tuple[Tensor, Tensor]], err_l: Tensor, err_r: Tensor, states,
                   previous: tuple[Tensor, Tensor] | None = None):
        if self.cfg.share_views:
            b = err_l.shape[0]
            (cost, gates), = inputs
            err = torch.cat([err_l, err_r.flip(-1)], 0)
            prev = None if previous is None else torch.cat([previous[0], previous[1].flip(-1)], 0)
            out, states = self.views[0](cost, err, states, prev, gates)
            return out[:b], out[b:].flip(-1), states
        st_l, st_r = states if states is not None else (None, None)
        prev_l, prev_r = previous if previous is not None else (None, None)
        out_l, st_l = self.views[0](inputs[0][0], err_l, st_l, prev_l, inputs[0][1])
        out_r, st_r = self.views[1](inputs[1][0], err_r, st_r, prev_r, inputs[1][1])
        return out_l, out_r, (st_l, st_r)

    def _compare(self, d_l: Tensor, d_r: Tensor, i_l: Tensor, i_r: Tensor) -> tuple[Tensor, Tensor]:
        if self.cfg.share_views:
            b = d_l.shape[0]
            e = self.comparative[0](torch.cat([d_l, d_r.flip(-1)], 0), torch.cat([i_l, i_r.flip(-1)], 0))
            return e[:b], e[b:].flip(-1)
        return self.comparative[0](d_l, i_l), self.comparative[1](d_r, i_r)

    def read_out(self, cost: Tensor) -> Tensor:
        """Disparity from a cost tensor: the training read-out while training, the configured one otherwise."""
        if (self.cfg.train_regression if self.training else self.cfg.regression) == "soft":
            return soft_argmin(cost)
        return local_soft_argmin(cost, self.cfg.local_radius)

    def error_maps(self, d_l: Tensor, d_r: Tensor) -> tuple[Tensor, Tensor]:
        """Error maps of a step for the configured variant (learned, |D - D'|-based, or none)."""
        if not self.cfg.has_error_maps:
            return torch.zeros_like(d_l), torch.zeros_like(d_r)
        if self.cfg.variant == "wo_atten":
            return consistency_maps(d_l, d_r)
        return self._compare(d_l, d_r, *induced_disparities(d_l, d_r))

    def forward(self, cost_left: Tensor, cost_right: Tensor, steps: int | None = None,
                early_exit: float | None = None, keep_costs: bool = True,
                step_times: dict[str, float] | None = None, context_left: Tensor | None = None,
                context_right: Tensor | None = None) -> LRCROutput:
        """Run ``steps`` (default: the config's; 1 for the non-recurrent variant) refinement steps.

        ``early_exit`` (default: the config's) stops after a step whose attention maps of both views have a mean
        below the threshold. Returns every step's disparities and attention maps for both views, and every
        step's cost tensors, or with ``keep_costs`` False only the last step's (memory: D x H x W a view).
        ``step_times`` receives each step's milliseconds (``lrcr_step_1`` ...). ``context_left`` / ``_right``:
        (B, context_channels, H, W) image context of each view, required when the config has context channels.
        """
        cfg = self.cfg
        steps = 1 if cfg.variant == "nonrecurrent" else (steps or cfg.steps)
        early_exit = cfg.early_exit if early_exit is None else early_exit
        if cost_left.shape != cost_right.shape or cost_left.shape[1] != cfg.num_disparities:
            raise ValueError(f"cost volumes must both be (B, {cfg.num_disparities}, H, W); got "
                             f"{tuple(cost_left.shape)} and {tuple(cost_right.shape)}")
        if cfg.context_channels:
            for name, ctx in (("context_left", context_left), ("context_right", context_right)):
                if ctx is None or ctx.shape[1] != cfg.context_channels or ctx.shape[-2:] != cost_left.shape[-2:]:
                    got = "none" if ctx is None else tuple(ctx.shape)
                    raise ValueError(f"{name} must be (B, {cfg.context_channels}, "
                                     f"{cost_left.shape[-2]}, {cost_left.shape[-1]}); got {got}")
        else:
            context_left = context_right = None
        if cfg.normalize_input:
            cost_left = cost_left - cost_left.min(dim=1, keepdim=True).values
            cost_right = cost_right - cost_right.min(dim=1, keepdim=True).values
        b, _, h, w = cost_left.shape
        err_l = cost_left.new_zeros((b, 1, h, w))
        err_r = cost_left.new_zeros((b, 1, h, w))
        states = None
        out = LRCROutput()
        previous = None
        t = time.perf_counter()
        inputs = self._view_inputs(cost_left, cost_right, context_left, context_right)
        for step in range(steps):
            c_l, c_r, states = self._run_views(inputs, err_l, err_r, states, previous)
            if cfg.accumulate:
                previous = (c_l, c_r)
            d_l, d_r = self.read_out(c_l), self.read_out(c_r)
            err_l, err_r = self.error_maps(d_l, d_r)
            out.disp_left.append(d_l)
            out.disp_right.append(d_r)
            out.attention_left.append(err_l)
            out.attention_right.append(err_r)
            if not keep_costs:
                out.costs_left.clear()
                out.costs_right.clear()
            out.costs_left.append(c_l)
            out.costs_right.append(c_r)
            if step_times is not None:
                step_times[f"lrcr_step_{step + 1}"] = round((time.perf_counter() - t) * 1000.0, 2)
                t = time.perf_counter()
            if early_exit is not None and early_exit > 0 and cfg.has_error_maps and (
                    float(err_l.detach().mean()) < early_exit and float(err_r.detach().mean()) < early_exit):
                break
        if not cfg.has_error_maps:
            # nothing is fed back, but the published attention still says where the views disagree
            out.attention_left[-1], out.attention_right[-1] = consistency_maps(out.disp_left[-1], out.disp_right[-1])
        return out
