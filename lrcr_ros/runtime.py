"""Process-wide settings that lrcr_ros's own processes apply at start (the CLI, every console script including
``ros2 run lrcr_ros stereo_node``, and the benchmark's workers); a program that imports the library decides
for itself and may call :func:`keep_freed_memory` too.

**Freed memory kept for reuse.** Every frame allocates and frees the same large buffers: the cost volumes,
the tower's activations, the aggregation's output (hundreds of MB at 640x480). glibc's malloc serves blocks
over its mmap threshold (at most 32 MB) with fresh ``mmap`` pages and returns them on ``free``, so each frame
page-faults every one of those pages again: on a 2-core AMD EPYC (AVX2) that was about a third of ``default``'s
time (docs/research.md, "2026-12-22 (2)"). :func:`keep_freed_memory` turns ``mmap`` off for the main arena and
stops trimming, so the next frame reuses the pages the last one faulted in. The resident set then stays at the
largest frame's peak (plus what reuse cannot fill) instead of falling back between frames.
``LRCR_ROS_ALLOCATOR=system`` keeps glibc's defaults.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os

from .errors import InputError

ALLOCATOR_ENV = "LRCR_ROS_ALLOCATOR"
ALLOCATOR_CHOICES = ("keep", "system")
# glibc <malloc.h>
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_TRIM_NEVER = 2 ** 31 - 1  # the largest value mallopt takes: free memory at the heap's top is kept up to 2 GB

_state: dict[str, str] = {}


def allocator_choice() -> str:
    """``keep`` (the default) or ``system``, from ``LRCR_ROS_ALLOCATOR``; anything else is an InputError."""
    choice = os.environ.get(ALLOCATOR_ENV, "keep").strip().lower() or "keep"
    if choice not in ALLOCATOR_CHOICES:
        raise InputError(f"{ALLOCATOR_ENV} must be one of {', '.join(ALLOCATOR_CHOICES)}, got {choice!r}")
    return choice


def keep_freed_memory() -> str:
    """Apply :func:`allocator_choice` to this process once; returns what is in force: ``keep`` (glibc told to
    keep freed memory), ``system`` (asked for, or not glibc: nothing changed). Safe to call again."""
    if "policy" in _state:
        return _state["policy"]
    policy = allocator_choice()
    if policy == "keep":
        libc = _glibc()
        if libc is None or not (libc.mallopt(_M_MMAP_MAX, 0) and libc.mallopt(_M_TRIM_THRESHOLD, _TRIM_NEVER)):
            policy = "system"
    _state["policy"] = policy
    return policy


def allocator_policy() -> str:
    """What :func:`keep_freed_memory` put in force in this process (``system`` if it was never called)."""
    return _state.get("policy", "system")


def _glibc() -> ctypes.CDLL | None:
    """The C library when it is glibc (the only one whose ``mallopt`` takes these settings), else None."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        libc.gnu_get_libc_version  # noqa: B018 - only glibc has it
    except (OSError, AttributeError, TypeError):
        return None
    libc.mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    libc.mallopt.restype = ctypes.c_int
    return libc
