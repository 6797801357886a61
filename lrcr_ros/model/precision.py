"""Number format of the cost network's features and of the cost-volume products.

``float32`` everywhere is the reference. ``bfloat16`` runs the feature tower and the banded products of
:func:`~lrcr_ros.model.cost_volume.dot_cost_volume` in bfloat16 (float32 accumulation inside the products),
channels-last; the volumes, SGM, the LRCR and the post-processing stay float32. On CPUs with AVX-512 BF16
oneDNN runs those convolutions natively: about 8 times faster than in float32 with AMX tiles (Intel Sapphire
Rapids and later), about 3.5 times on AVX-512 BF16 alone (AMD Zen 4 EPYC, measured in docs/research.md); elsewhere
bfloat16 is emulated and slower, so ``auto`` picks it only where it is native. The LRCR stays float32: its small
convolutions gain nothing from bfloat16 on a CPU (measured in docs/research.md).
"""
from __future__ import annotations

import copy
import argparse
from typing import TYPE_CHECKING

from ..errors import InputError

if TYPE_CHECKING:  # torch is imported where it is used, so the CLI can name PRECISIONS without it
    import numpy as np
    import torch
    from torch import nn

PRECISIONS = ("auto", "float32", "bfloat16")
PRECISION_HELP = ("number format of the cost network's features: auto (bfloat16 where the device runs it natively: "
                  "CPUs with AVX-512 BF16, bf16 GPUs; else float32), float32 or bfloat16")


def add_precision_argument(parser: argparse.ArgumentParser) -> None:
    """``--precision auto|float32|bfloat16`` (default auto), as predict, evaluate and benchmark take it."""
    parser.add_argument("--precision", default="auto", choices=PRECISIONS, help=PRECISION_HELP)


def bfloat16_is_fast(device: torch.device | str) -> bool:
    """Whether bfloat16 convolutions and matrix products are native on ``device``: a CUDA GPU that supports
    bfloat16, or a CPU with AVX-512 BF16 (with or without AMX tiles)."""
    import torch

    device = torch.device(device)
    if device.type == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    cpu = getattr(torch, "cpu", None)
    try:
        return bool(torch.backends.mkldnn.is_available() and cpu._is_avx512_bf16_supported())
    except AttributeError:  # a torch build without these probes: assume emulated
        return False


def resolve_precision(precision: str, device: torch.device | str) -> torch.dtype:
    """``auto`` | ``float32`` | ``bfloat16`` -> the features' dtype on ``device`` (auto: bfloat16 where it is
    fast, see :func:`bfloat16_is_fast`)."""
    import torch

    if precision not in PRECISIONS:
        raise InputError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return torch.bfloat16 if bfloat16_is_fast(device) else torch.float32
    return torch.bfloat16 if precision == "bfloat16" else torch.float32


def bfloat16_bits(tensor: torch.Tensor) -> np.ndarray:
    """The uint16 bit patterns of a bfloat16 CPU tensor as a numpy view of its memory (numpy has no bfloat16:
    compiled kernels widen them to float32 exactly by ``bits << 16``, and write results back the same way)."""
    import numpy as np
    import torch

    return tensor.view(torch.int16).numpy().view(np.uint16)


def dtype_name(dtype: torch.dtype) -> str:
    """torch.float32 -> 'float32' (the names :data:`PRECISIONS` uses)."""
    return str(dtype).removeprefix("torch.")


class LowPrecisionCopy:
    """A channels-last inference copy of a module in another dtype (its ReLUs in place), rebuilt when the source's parameters change (an
    optimiser step, a loaded state dict) or the device does. Kept outside the module tree on purpose: it is a
    cache, not part of the model's state dict."""

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._module: nn.Module | None = None

    def get(self, source: nn.Module, dtype: torch.dtype, device: torch.device) -> nn.Module:
        key = (dtype, device, tuple((id(p), p._version, p.data_ptr()) for p in source.parameters()))
        if self._module is None or key != self._key:
            import torch

            module = copy.deepcopy(source).to(device=device, dtype=dtype, memory_format=torch.channels_last)
            for m in module.modules():  # inference only: no activation is kept for a backward pass
                if isinstance(m, torch.nn.ReLU):
                    m.inplace = True
            self._module = module.eval()
            self._key = key
        return self._module
