"""Inference forms of an MC-CNN feature tower: a faster float32 view, and an int8 copy for CPUs without native
bfloat16.

Both compute the first 3x3 convolution (one input channel) as one matrix product of the shifted image
(:func:`single_channel_conv`): the convolution kernels are slow for one input channel on a CPU.

int8: the first 3x3 convolution (one input channel, under 1 % of the multiply-adds) stays float32: quantizing the
standardised image to 8 bits cost accuracy (docs/research.md, 2026-12-22). Its ReLU output is quantized, and
the other four convolutions (each but the last fused with its ReLU) run as PyTorch's quantized oneDNN kernels:
weights int8 per output channel, activations uint8 per tensor, with ranges calibrated once (histogram
observers) on deterministic procedural images (:func:`calibration_images`: no photograph, no evaluation pair).
The last layer's output is dequantized, so the features, the volumes and everything after them stay float32.
The shipped towers' ranges are stored in ``lrcr_ros/weights/int8_calibration.json`` (written by
``scripts/int8_calibration.py``), so that they are not calibrated at start-up.

PyTorch marks its quantized tensors as deprecated (2.13): this path is tied to the pinned torch.
"""
from __future__ import annotations

import copy
import functools
import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

CALIBRATION_SEED = 20261222
ENGINE = "onednn"  # 1.35x the "x86" engine's speed for these layers on an AVX2 EPYC, equal accuracy


def single_channel_conv(x: Tensor, conv: nn.Conv2d) -> Tensor:
    """``conv`` (one input channel, k x k, stride 1, no padding) of (N, 1, H, W) ``x`` as one matrix product
    of the k * k shifted copies of the image: several times faster than the convolution kernels for one input
    channel on a CPU, and equal to them to float32 rounding. Returns channels-last (N, C, H - k + 1, W - k + 1)."""
    kh, kw = conv.kernel_size
    h, w = x.shape[-2] - kh + 1, x.shape[-1] - kw + 1
    taps = torch.stack([x[:, 0, i:i + h, j:j + w] for i in range(kh) for j in range(kw)], -1)
    weight = conv.weight.reshape(conv.out_channels, kh * kw)
    flat = taps.reshape(-1, kh * kw)
    out = torch.addmm(conv.bias, flat, weight.t()) if conv.bias is not None else flat @ weight.t()
    return out.reshape(x.shape[0], h, w, conv.out_channels).permute(0, 3, 1, 2)


def is_plain_tower(tower: nn.Module) -> bool:
    """Whether ``tower`` is an MC-CNN layout: ``conv_blocks``, a stack of 3x3 convolutions and ReLUs whose first
    convolution takes one channel (what :func:`quantize_tower` and :class:`FastFloatTower` run)."""
    body = getattr(tower, "conv_blocks", None)
    return (isinstance(body, nn.Sequential) and len(body) > 0 and isinstance(body[0], nn.Conv2d)
            and body[0].in_channels == 1 and body[0].stride == (1, 1) and body[0].padding == (0, 0)
            and body[0].dilation == (1, 1) and body[0].groups == 1
            and all(isinstance(m, (nn.Conv2d, nn.ReLU)) for m in body))


def _first_stage_end(body: nn.Sequential) -> int:
    """Index just past the first convolution and its ReLU (if any)."""
    return 2 if len(body) > 1 and isinstance(body[1], nn.ReLU) else 1


class _FirstConvAsProduct(nn.Module):
    """A tower's body split as its first convolution (run by :func:`single_channel_conv`, then its ReLU if it
    has one) and the rest."""

    def __init__(self, body: nn.Sequential) -> None:
        super().__init__()
        cut = _first_stage_end(body)
        self.first = body[0]
        self.first_relu = cut == 2
        self.rest = body[cut:]

    def first_stage(self, x: Tensor) -> Tensor:
        y = single_channel_conv(x, self.first)
        return F.relu_(y) if self.first_relu else y


class FastFloatTower(_FirstConvAsProduct):
    """A float32 inference view of an MC-CNN ``tower`` (shares its parameters): the first convolution as
    :func:`single_channel_conv`, the others on channels-last tensors. Equal to the tower to float32 rounding,
    about 1.5 times faster on a CPU (docs/research.md, 2026-12-22)."""

    def __init__(self, tower: nn.Module) -> None:
        super().__init__(tower.conv_blocks)

    def forward(self, x: Tensor) -> Tensor:
        return self.rest(self.first_stage(x))


class _Int8Tower(_FirstConvAsProduct):
    """The first stage float32, then quantize, the quantized layers, dequantize."""

    def __init__(self, body: nn.Sequential) -> None:
        super().__init__(body)
        from torch.ao.quantization import DeQuantStub, QuantStub

        self.quant = QuantStub()
        self.dequant = DeQuantStub()

    def forward(self, x: Tensor) -> Tensor:
        return self.dequant(self.rest(self.quant(self.first_stage(x))))


def int8_supported() -> bool:
    """Whether this torch build has the quantized engine the int8 tower uses (:data:`ENGINE`)."""
    return ENGINE in torch.backends.quantized.supported_engines


def calibration_images(count: int = 6, height: int = 120, width: int = 200) -> list[Tensor]:
    """``count`` deterministic (1, 1, H + 10, W + 10) images of procedural textures (noise of several scales,
    stripes, checks, ramps, blobs: :func:`~lrcr_ros.data.textures.procedural_texture`) as the tower sees them:
    gray, zero mean, unit variance, padded by 5 px by replication."""
    from ..data.textures import procedural_texture
    from .cost_net import RECEPTIVE_RADIUS  # here: cost_net imports this module

    rng = np.random.default_rng(CALIBRATION_SEED)
    images = []
    for _ in range(count):
        gray = procedural_texture(rng, height, width).mean(axis=2)
        gray = (gray - gray.mean()) / max(float(gray.std()), 1e-6)
        image = torch.from_numpy(np.ascontiguousarray(gray, dtype=np.float32))[None, None]
        images.append(F.pad(image, [RECEPTIVE_RADIUS] * 4, mode="replicate"))
    return images


CALIBRATION_FILE = Path(__file__).resolve().parent.parent / "weights" / "int8_calibration.json"
_CALIBRATED: dict[str, nn.Module] = {}  # weights fingerprint -> int8 copy with the default calibration


def weights_fingerprint(module: nn.Module) -> str:
    """SHA-1 of a module's parameter names, shapes and values: equal for equal weights, whichever object holds them."""
    digest = hashlib.sha1()
    for name, p in module.named_parameters():
        digest.update(f"{name}:{tuple(p.shape)}".encode())
        digest.update(p.detach().cpu().float().contiguous().numpy().tobytes())
    return digest.hexdigest()


@functools.lru_cache(maxsize=1)
def shipped_calibrations() -> dict[str, dict]:
    """``lrcr_ros/weights/int8_calibration.json``'s ranges by weights fingerprint (empty if the file is absent):
    what :func:`calibration_images` gives the shipped presets' towers, written by
    ``scripts/int8_calibration.py`` so that they need no calibration at start-up."""
    if not CALIBRATION_FILE.is_file():
        return {}
    return dict(json.loads(CALIBRATION_FILE.read_text()).get("towers", {}))


def _int8_layers(model: nn.Module) -> list[nn.Module]:
    """A converted int8 copy's quantized layers, in order (those with an output scale and zero point)."""
    return [m for m in model.rest if hasattr(m, "zero_point")]


def activation_ranges(model: nn.Module) -> dict[str, list]:
    """A converted int8 copy's activation quantization: ``{"input": [scale, zero_point], "layers": [[scale,
    zero_point], ...]}`` (the quantized input of the second convolution, then each int8 layer's output)."""
    layers = [[float(m.scale), int(m.zero_point)] for m in _int8_layers(model)]
    return {"input": [float(model.quant.scale), int(model.quant.zero_point)], "layers": layers}


def _set_activation_ranges(model: nn.Module, ranges: dict[str, list]) -> None:
    convs = _int8_layers(model)
    if len(convs) != len(ranges["layers"]):
        raise ValueError(f"{len(ranges['layers'])} layer ranges for {len(convs)} int8 layers")
    model.quant.scale.fill_(float(ranges["input"][0]))
    model.quant.zero_point.fill_(int(ranges["input"][1]))
    for m, (scale, zero_point) in zip(convs, ranges["layers"]):
        m.scale, m.zero_point = float(scale), int(zero_point)


def quantize_tower(tower: nn.Module, images: list[Tensor] | None = None) -> nn.Module:
    """An int8 inference copy of an MC-CNN ``tower`` (see the module doc), calibrated on ``images`` (padded
    (1, 1, H, W) standardised gray). CPU only.

    Without ``images``: the default calibration (:func:`calibration_images`), kept per process for each set of
    weights (``evaluate`` and the bag tools build a pipeline per range). Its ranges come from
    :func:`shipped_calibrations` for the shipped towers; others are calibrated here, 1.5-2 s on two cores."""
    if images is None:
        key = weights_fingerprint(tower)
        if key not in _CALIBRATED:
            shipped = shipped_calibrations().get(key)
            if shipped is None:
                _CALIBRATED[key] = quantize_tower(tower, calibration_images())
            else:  # observers primed on one small image, then the shipped ranges
                model = quantize_tower(tower, calibration_images(1, 16, 16))
                _set_activation_ranges(model, shipped)
                _CALIBRATED[key] = model
        return _CALIBRATED[key]
    from torch.ao.quantization import (QConfig, HistogramObserver, convert, default_per_channel_weight_observer,
                                       fuse_modules, prepare)

    if not is_plain_tower(tower):
        raise ValueError("int8 runs the MC-CNN feature towers only (3x3 convolutions and ReLUs)")
    if not int8_supported():
        raise RuntimeError(f"this torch build has no {ENGINE!r} quantized engine")
    torch.backends.quantized.engine = ENGINE
    body = copy.deepcopy(tower.conv_blocks).cpu().float().eval()
    cut = _first_stage_end(body)
    fuse = [[str(i), str(i + 1)] for i in range(cut, len(body) - 1)
            if isinstance(body[i], nn.Conv2d) and isinstance(body[i + 1], nn.ReLU)]
    if fuse:
        fuse_modules(body, fuse, inplace=True)
    model = _Int8Tower(body).eval()
    model.qconfig = QConfig(activation=HistogramObserver.with_args(reduce_range=False),
                            weight=default_per_channel_weight_observer)
    model.first.qconfig = None  # stays float32
    with warnings.catch_warnings():  # torch.ao.quantization's own deprecation notices
        warnings.simplefilter("ignore")
        prepare(model, inplace=True)
        with torch.no_grad():
            for image in images:
                model(image)
        convert(model, inplace=True)
    return model
