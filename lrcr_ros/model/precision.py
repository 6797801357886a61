"""Number format of the cost network's features and of the cost-volume products.

``float32`` everywhere is the reference. ``bfloat16`` runs the feature tower and the banded products of
:func:`~lrcr_ros.model.cost_volume.dot_cost_volume` in bfloat16 (float32 accumulation inside the products),
channels-last; the volumes, SGM, the LRCR and the post-processing stay float32. On CPUs with AVX-512 BF16
oneDNN runs those convolutions natively: about 8 times faster than in float32 with AMX tiles (Intel Sapphire
Rapids and later), about 3.5 times on AVX-512 BF16 alone (AMD Zen 4 EPYC, measured in docs/research.md); elsewhere
bfloat16 is emulated and slower, so ``auto`` picks it only where it is native. The LRCR stays float32: its small
convolutions gain nothing from bfloat16 on a CPU (measured in docs/research.md).

``int8`` runs the tower's last four convolutions in int8 and returns float32 features (:mod:`.tower_inference`);
``auto`` picks it on AVX2 / AVX-512 CPUs without native bfloat16, for the MC-CNN towers (on an AVX2 AMD EPYC
`default` 1.3 and `fast` 1.5 times faster per pair than float32, at +0.3 / +0.4 % realdev error:
docs/research.md, 2026-12-22).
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

PRECISIONS = ("auto", "float32", "bfloat16", "int8")
PRECISION_HELP = ("number format of the cost network's features: auto (bfloat16 where the device runs it natively: "
                  "CPUs with AVX-512 BF16, bf16 GPUs; else int8 on AVX2 / AVX-512 CPUs for the MC-CNN towers; else "
                  "float32), float32, bfloat16 or int8 (CPU, MC-CNN towers)")


def add_precision_argument(parser: argparse.ArgumentParser) -> None:
    """``--precision auto|float32|bfloat16|int8`` (default auto), as predict, evaluate and benchmark take it."""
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


def int8_is_fast(device: torch.device | str) -> bool:
    """Whether the int8 tower (:mod:`.tower_inference`) is the fast choice on ``device``: a CPU whose torch runs
    AVX2 or AVX-512 kernels and has the oneDNN quantized engine (see the module doc)."""
    import torch

    from .tower_inference import int8_supported

    if torch.device(device).type != "cpu" or not int8_supported():
        return False
    try:
        return torch.backends.cpu.get_cpu_capability() in ("AVX2", "AVX512")
    except AttributeError:  # a torch build without the probe
        return False


def resolve_precision(precision: str, device: torch.device | str, int8_ok: bool = True) -> torch.dtype:
    """``auto`` | ``float32`` | ``bfloat16`` | ``int8`` -> the tower's dtype on ``device``.

    ``auto``: bfloat16 where it is native (:func:`bfloat16_is_fast`), else int8 where that is fast and the
    model's tower can run it (``int8_ok``; :func:`int8_is_fast`), else float32. ``int8`` gives ``torch.qint8``:
    an int8 tower with float32 features (:mod:`.tower_inference`), CPU only."""
    import torch

    if precision not in PRECISIONS:
        raise InputError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        if bfloat16_is_fast(device):
            return torch.bfloat16
        return torch.qint8 if int8_ok and int8_is_fast(device) else torch.float32
    if precision == "int8":
        from .tower_inference import int8_supported

        if torch.device(device).type != "cpu":
            raise InputError("precision int8 runs on the CPU only; use auto, float32 or bfloat16 on a GPU")
        if not int8_supported():
            raise InputError("precision int8 needs torch's oneDNN quantized engine, which this torch build lacks")
        return torch.qint8
    return torch.bfloat16 if precision == "bfloat16" else torch.float32


def bfloat16_bits(tensor: torch.Tensor) -> np.ndarray:
    """The uint16 bit patterns of a bfloat16 CPU tensor as a numpy view of its memory (numpy has no bfloat16:
    compiled kernels widen them to float32 exactly by ``bits << 16``, and write results back the same way)."""
    import numpy as np
    import torch

    return tensor.view(torch.int16).numpy().view(np.uint16)


def dtype_name(dtype: torch.dtype) -> str:
    """torch.float32 -> 'float32', torch.qint8 -> 'int8' (the names :data:`PRECISIONS` uses)."""
    name = str(dtype).removeprefix("torch.")
    return "int8" if name == "qint8" else name


class LowPrecisionCopy:
    """A channels-last inference copy of a module in another dtype (its ReLUs in place), or for ``torch.qint8``
    the int8 copy of an MC-CNN tower (:func:`~.tower_inference.quantize_tower`); rebuilt when the source's
    parameters change (an optimiser step, a loaded state dict) or the device does. Kept outside the module tree
    on purpose: it is a cache, not part of the model's state dict."""

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._module: nn.Module | None = None

    def get(self, source: nn.Module, dtype: torch.dtype, device: torch.device) -> nn.Module:
        key = (dtype, device, tuple((id(p), p._version, p.data_ptr()) for p in source.parameters()))
        if self._module is None or key != self._key:
            import torch

            if dtype == torch.qint8:  # CPU only (resolve_precision refuses int8 elsewhere)
                from .tower_inference import quantize_tower

                self._module = quantize_tower(source)
            else:
                module = copy.deepcopy(source).to(device=device, dtype=dtype, memory_format=torch.channels_last)
                for m in module.modules():  # inference only: no activation is kept for a backward pass
                    if isinstance(m, torch.nn.ReLU):
                        m.inplace = True
                self._module = module.eval()
            self._key = key
        return self._module
