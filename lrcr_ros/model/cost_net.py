"""Matching-cost networks: siamese feature extractors with a similarity head.

Two families live here, behind one interface (:class:`MatchingCostNet`):

* the constant highway network of Shaked & Wolf (CVPR 2017, "lambda-ResMatch"), which the LRCR paper uses:
  5 stages of an unpadded 3x3 convolution followed by residual blocks whose skip is a learned scalar
  (``out = F(x) + lambda * x``), with a *fast* head (cosine similarity) and a *hybrid* head (fast plus a
  decision network on the concatenated features);
* the plain MC-CNN layouts of Zbontar & LeCun (fast: 5 convs, 64 channels, cosine; accurate: 5 convs, 112
  channels, then fully connected layers 224-384-384-384-1 cast to 1x1 convolutions), loadable from the
  pretrained state dicts that the ``mccnn`` wheel ships.

Every extractor has an 11x11 receptive field and no padding inside, so :meth:`MatchingCostNet.features` pads
the image by 5 px (replicate) to return one feature vector per input pixel.
"""
from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..errors import InputError
from .precision import LowPrecisionCopy, bfloat16_bits
from .tower_inference import FastFloatTower, is_plain_tower

try:
    import numba
except ImportError:  # pragma: no cover - numba is a pinned requirement; the torch ops are the fallback
    numba = None

RECEPTIVE_RADIUS = 5  # five unpadded 3x3 convolutions


class ConstantHighwayBlock(nn.Module):
    """Residual block with a learned scalar skip: ``out = F(x) + lambda * x`` (lambda initialised to 1).

    Its convolutions are 1x1, so the tower's receptive field stays the 11x11 of its five 3x3 convolutions and
    dense inference equals patch inference exactly.
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(channels, channels, 1)
        self.conv2 = nn.Conv2d(channels, channels, 1)
        self.skip = nn.Parameter(torch.ones(()))

    def forward(self, x: Tensor) -> Tensor:
        return self.conv2(F.relu(self.conv1(x))) + self.skip * x


class ConstantHighwayFeatures(nn.Module):
    """5 stages: an unpadded 3x3 conv (+ReLU but for the last), then ``blocks_per_stage`` highway blocks."""

    def __init__(self, channels: int = 64, blocks_per_stage: int = 1, in_channels: int = 1) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for stage in range(5):
            layers.append(nn.Conv2d(in_channels if stage == 0 else channels, channels, 3))
            if stage < 4:
                layers.append(nn.ReLU())
            for _ in range(blocks_per_stage if stage < 4 else 0):
                layers.append(ConstantHighwayBlock(channels))
        self.body = nn.Sequential(*layers)
        self.out_channels = channels

    def forward(self, x: Tensor) -> Tensor:
        return self.body(x)


class MCCNNFeatures(nn.Module):
    """MC-CNN feature tower: 5 unpadded 3x3 convs; key layout ``conv_blocks.{0,2,4,6,8}`` as in the mccnn wheel.

    ``hidden_channels`` (default ``channels``) narrows the first four convolutions only: the features keep
    ``channels`` dimensions, so a narrow tower distilled from the wheel's (lrcr_ros/train/distil.py) drops
    into what was trained on the wide one's features.
    """

    def __init__(self, channels: int = 64, relu_last: bool = False, in_channels: int = 1,
                 hidden_channels: int | None = None) -> None:
        super().__init__()
        hidden = hidden_channels or channels
        layers: list[nn.Module] = []
        for i in range(5):
            layers.append(nn.Conv2d(in_channels if i == 0 else hidden, channels if i == 4 else hidden, 3))
            if i < 4 or relu_last:
                layers.append(nn.ReLU())
        self.conv_blocks = nn.Sequential(*layers)
        self.out_channels = channels

    def forward(self, x: Tensor) -> Tensor:
        return self.conv_blocks(x)


class DecisionNetwork(nn.Module):
    """Fully connected decision layers on concatenated (left, right) features, as 1x1 convolutions.

    Key layout ``fl_blocks.{0,2,4,6}`` matches the mccnn wheel (``nn.Linear`` weights are reshaped on load).
    The first layer is split into a left and a right part so that a cost volume costs one projection per view
    plus the remaining layers per disparity.
    """

    def __init__(self, feature_channels: int, hidden: int = 384, layers: int = 3) -> None:
        super().__init__()
        blocks: list[nn.Module] = []
        in_ch = 2 * feature_channels
        for _ in range(layers):
            blocks += [nn.Conv2d(in_ch, hidden, 1), nn.ReLU()]
            in_ch = hidden
        blocks.append(nn.Conv2d(in_ch, 1, 1))
        self.fl_blocks = nn.Sequential(*blocks)
        self.feature_channels = feature_channels

    def project(self, left: Tensor, right: Tensor) -> tuple[Tensor, Tensor]:
        """First-layer contributions of each view (bias added to the left one)."""
        first: nn.Conv2d = self.fl_blocks[0]  # type: ignore[assignment]
        c = self.feature_channels
        pl = F.conv2d(left, first.weight[:, :c], first.bias)
        pr = F.conv2d(right, first.weight[:, c:])
        return pl, pr

    def finish(self, first_layer_sum: Tensor) -> Tensor:
        """Similarity in (0, 1) from the summed first-layer projections."""
        return torch.sigmoid(self.fl_blocks[2:](F.relu(first_layer_sum)))

    def forward(self, left: Tensor, right: Tensor) -> Tensor:
        pl, pr = self.project(left, right)
        return self.finish(pl + pr)


@dataclass(frozen=True)
class CostNetSpec:
    """What a :class:`MatchingCostNet` is built from (stored in checkpoints)."""

    kind: str = "mccnn_fast"  # mccnn_fast | mccnn_accurate | highway_fast | highway_hybrid
    channels: int = 64
    hidden_channels: int = 0  # MC-CNN layouts: width of the first four convolutions (0: ``channels``)
    blocks_per_stage: int = 1
    hybrid_hidden: int = 384
    hybrid_layers: int = 3

    @staticmethod
    def from_dict(d: dict) -> "CostNetSpec":
        names = ("kind", "channels", "hidden_channels", "blocks_per_stage", "hybrid_hidden", "hybrid_layers")
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise InputError(f"unknown cost_network settings: {', '.join(unknown)} (known: weights, "
                             f"{', '.join(names)})")
        known = {k: d[k] for k in names if k in d}
        spec = CostNetSpec(**known)
        if spec.hidden_channels and spec.kind not in MCCNN_CHANNELS:
            raise InputError(f"cost_network.hidden_channels applies to the MC-CNN layouts, not {spec.kind!r}")
        if int(spec.channels) < 1 or int(spec.hidden_channels) < 0:
            raise InputError(f"cost_network channels must be >= 1 and hidden_channels >= 0, not "
                             f"{spec.channels!r} and {spec.hidden_channels!r}")
        return spec


KINDS = ("mccnn_fast", "mccnn_accurate", "highway_fast", "highway_hybrid")
MCCNN_CHANNELS = {"mccnn_fast": 64, "mccnn_accurate": 112}  # feature channels of the pretrained layouts


class MatchingCostNet(nn.Module):
    """Siamese matching-cost network: features per view, a similarity per (pixel, disparity).

    ``similarity`` is higher for better matches. Fast heads give the cosine of L2-normalised features in
    [-1, 1]; decision heads give a probability in (0, 1). The cost used downstream is ``-similarity``.
    """

    def __init__(self, spec: CostNetSpec = CostNetSpec()) -> None:
        super().__init__()
        if spec.kind not in KINDS:
            raise ValueError(f"unknown cost network kind {spec.kind!r}; expected one of {', '.join(KINDS)}")
        self.spec = spec
        hidden = spec.hidden_channels or None
        if spec.kind == "mccnn_fast":
            self.features_net: nn.Module = MCCNNFeatures(spec.channels, relu_last=False, hidden_channels=hidden)
        elif spec.kind == "mccnn_accurate":
            self.features_net = MCCNNFeatures(spec.channels, relu_last=True, hidden_channels=hidden)
        else:
            self.features_net = ConstantHighwayFeatures(spec.channels, spec.blocks_per_stage)
        self.decision: DecisionNetwork | None = None
        self._low_precision = LowPrecisionCopy()
        if spec.kind in ("mccnn_accurate", "highway_hybrid"):
            self.decision = DecisionNetwork(spec.channels, spec.hybrid_hidden, spec.hybrid_layers)

    @property
    def normalises_features(self) -> bool:
        """Fast heads compare L2-normalised features by their dot product."""
        return self.spec.kind in ("mccnn_fast", "highway_fast", "highway_hybrid")

    def features(self, image: Tensor, dtype: torch.dtype = torch.float32) -> Tensor:
        """(B, 1, H, W) standardised gray image -> (B, C, H, W) features, one per pixel.

        ``dtype`` bfloat16 runs a bfloat16 channels-last copy of the tower (:mod:`.precision`) and returns
        bfloat16 channels-last features; ``torch.qint8`` an int8 copy (:mod:`.tower_inference`) that returns float32.
        """
        padded = F.pad(image, [RECEPTIVE_RADIUS] * 4, mode="replicate")
        if dtype in (torch.float32, torch.qint8):  # float32 features either way
            if dtype == torch.qint8:
                tower = self._low_precision.get(self.features_net, dtype, padded.device)
            elif not torch.is_grad_enabled() and is_plain_tower(self.features_net):
                tower = FastFloatTower(self.features_net)
            else:  # training: the plain tower and its gradients
                tower = self.features_net
            feats = tower(padded)
            return F.normalize(feats, p=2, dim=1) if self.normalises_features else feats
        tower = self._low_precision.get(self.features_net, dtype, padded.device)
        feats = tower(padded.to(dtype).contiguous(memory_format=torch.channels_last))
        if self.normalises_features:
            return normalise_low_precision(feats)
        return feats

    def patch_features(self, patches: Tensor) -> Tensor:
        """(N, 1, 11, 11) patches -> (N, C) features (training on patches, no padding)."""
        feats = self.features_net(patches).flatten(1)
        return F.normalize(feats, p=2, dim=1) if self.normalises_features else feats


def mccnn_weights_path(kind: str) -> Path:
    """Path of a pretrained state dict inside the installed ``mccnn`` wheel, without importing the package."""
    spec = importlib.util.find_spec("mc_cnn")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(
            "pretrained MC-CNN weights need the 'mccnn' wheel: pip install --no-deps mccnn==1.4.1 "
            "(make sets this up in .venv)"
        )
    name = {"mccnn_fast": "mc_cnn_fast_mb_weights.pt", "mccnn_accurate": "mc_cnn_accurate_mb_weights.pt"}[kind]
    path = Path(list(spec.submodule_search_locations)[0]) / "weights" / name
    if not path.is_file():
        raise FileNotFoundError(f"the mccnn wheel has no {name} at {path}")
    return path


def convert_mccnn_state_dict(state: dict[str, Tensor]) -> dict[str, Tensor]:
    """Rename an mccnn wheel state dict to this module's keys (Linear weights become 1x1 conv weights)."""
    out: dict[str, Tensor] = {}
    for key, value in state.items():
        if key.startswith("conv_blocks."):
            out["features_net." + key] = value
        elif key.startswith("fl_blocks."):
            out["decision." + key] = value[:, :, None, None] if key.endswith("weight") else value
        else:
            raise KeyError(f"unexpected key {key!r} in MC-CNN state dict")
    return out


def load_pretrained_mccnn(kind: str = "mccnn_fast", path: str | Path | None = None) -> MatchingCostNet:
    """Build an MC-CNN layout and load the wheel's (or a given file's) pretrained weights, strictly."""
    net = MatchingCostNet(CostNetSpec(kind=kind, channels=MCCNN_CHANNELS[kind]))
    raw = torch.load(path or mccnn_weights_path(kind), map_location="cpu", weights_only=True)
    state = raw["model"] if isinstance(raw, dict) and "model" in raw else raw
    net.load_state_dict(convert_mccnn_state_dict(state), strict=True)
    return net


def normalise_low_precision(feats: Tensor) -> Tensor:
    """bfloat16 (B, C, H, W) features divided by their L2 norm over C: the norm accumulated in float32 and
    floored at 1e-12 as F.normalize's, rounded to bfloat16, each quotient rounded to bfloat16 as torch's
    bfloat16 division does. Channels-last CPU features without gradients take one compiled pass
    (:func:`_normalise_bf16`; the norm's float32 sum may round differently in its last bit, which changes
    a bfloat16 quotient rarely and by one unit: tested); others torch's ops."""
    if (numba is not None and feats.dtype == torch.bfloat16 and feats.device.type == "cpu"
            and not feats.requires_grad and feats.is_contiguous(memory_format=torch.channels_last)):
        hwc = feats.permute(0, 2, 3, 1)
        out = torch.empty_like(hwc)
        c = hwc.shape[-1]
        _normalise_bf16_compiled(bfloat16_bits(hwc).reshape(-1, c), bfloat16_bits(out).reshape(-1, c))
        return out.permute(0, 3, 1, 2)
    norm = torch.linalg.vector_norm(feats, dim=1, keepdim=True, dtype=torch.float32).clamp_min(1e-12)
    return feats / norm.to(feats.dtype)


def _normalise_bf16(src, out):  # pragma: no cover - runs compiled
    """``src``, ``out``: (N, C) bfloat16 bit patterns (uint16) of N pixels; parallel over pixels."""
    n, c = src.shape
    for p in numba.prange(n):
        vals = np.empty(c + 1, np.uint32)
        for k in range(c):
            vals[k] = np.uint32(src[p, k]) << 16
        f = vals.view(np.float32)
        acc = np.float32(0.0)
        for k in range(c):
            acc += f[k] * f[k]
        f[c] = max(np.float32(np.sqrt(acc)), np.float32(1e-12))
        vals[c] = _bf16_bits_rounded_compiled(vals[c]) << 16  # the norm rounded to bfloat16
        norm = f[c]
        for k in range(c):
            f[k] = f[k] / norm
            out[p, k] = np.uint16(_bf16_bits_rounded_compiled(vals[k]))


def _bf16_bits_rounded(u):  # pragma: no cover - runs compiled
    """The bfloat16 bits (the upper 16, as uint32) of the float32 bits ``u`` rounded to nearest, ties to even."""
    return (u + np.uint32(0x7FFF) + ((u >> 16) & np.uint32(1))) >> 16


if numba is not None:
    _bf16_bits_rounded_compiled = numba.njit(cache=True)(_bf16_bits_rounded)
    _normalise_bf16_compiled = numba.njit(parallel=True, cache=True)(_normalise_bf16)
