"""Reading and writing ``.pt`` checkpoints that embed their preset."""
from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import torch

from .errors import InputError

CHECKPOINT_FORMAT = "lrcr_ros/1"


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint onto the CPU and check its format; a clear error for anything else.

    Only plain data is unpickled (``weights_only``: tensors, numbers, strings, lists, dicts), so a model file from
    elsewhere cannot run code when it is loaded.
    """
    path = Path(path)
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if "unsupported global" in str(exc).lower():
            raise InputError(f"checkpoint {path} holds Python objects besides plain data; it is not unpickled (an "
                             "lrcr_ros checkpoint holds only tensors, numbers, strings, lists and dicts)") from None
        raise InputError(f"cannot read checkpoint {path}: not a torch checkpoint (damaged, or another format)"
                         ) from None
    except Exception as exc:  # noqa: BLE001 - torch raises many types for damaged files
        raise InputError(f"cannot read checkpoint {path}: {type(exc).__name__}: {exc}") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"{path} is not an lrcr_ros checkpoint (expected format {CHECKPOINT_FORMAT!r})")
    return ckpt


def write_checkpoint(path: str | Path, preset: dict[str, Any], cost_net_state: dict | None,
                     lrcr_state: dict | None, meta: dict[str, Any] | None = None,
                     extra: dict[str, Any] | None = None) -> None:
    """Write atomically (temporary file then rename), so an interrupted save never leaves a broken file.
    ``extra``: more top-level entries (``fine_lrcr``: a working-resolution LRCR's weights)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": CHECKPOINT_FORMAT, "preset": preset, "cost_net": cost_net_state, "lrcr": lrcr_state,
                "meta": meta or {}, **(extra or {})}, tmp)
    tmp.replace(path)
