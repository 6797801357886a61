"""Process-wide memory settings that lrcr_ros's own processes apply at start (the CLI, every console script
including ``ros2 run lrcr_ros stereo_node``, and the benchmark's workers); a program that imports the library
decides for itself and may call :func:`configure_allocator` too.

Every frame allocates and frees the same large buffers: the tower's activations, the cost volumes, the
aggregation's output (hundreds of MB at 640x480). glibc serves blocks over its mmap threshold (at most 32 MB)
with fresh ``mmap`` pages and returns them on ``free``, so each frame page-faults every 4 KB page of them
again: on a 2-core AMD EPYC (AVX2) that was a third of ``default``'s time (docs/research.md, "2026-12-22 (2)").
``LRCR_ROS_ALLOCATOR`` chooses:

* ``keep`` (the default): glibc keeps freed memory for reuse (``mallopt``: no mmap, no trim), so a frame
  reuses the pages the last one faulted in. The heap fragments, though: left alone, ``default``'s resident
  set crept from 750 to 926 MB over 30 frames at 640x480. So :func:`release_growth`, which the pipeline calls
  after every frame, returns the free pages to the system whenever the resident set has grown past
  :data:`GROWTH_LIMIT` times what it was after the first two frames: the next frame faults those pages in
  again, and the resident set stays bounded.
* ``system``: glibc's defaults (and no trimming).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass

from .errors import InputError

ALLOCATOR_ENV = "LRCR_ROS_ALLOCATOR"
ALLOCATOR_CHOICES = ("keep", "system")
GROWTH_LIMIT = 1.1  # x the resident set after the first two frames
REFERENCE_FRAME = 2
# glibc <malloc.h>
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_TRIM_NEVER = 2 ** 31 - 1  # the largest value mallopt takes


@dataclass
class _AllocatorState:
    policy: str | None = None  # None: configure_allocator not called yet
    libc: ctypes.CDLL | None = None
    frames: int = 0
    reference_bytes: int = 0
    trims: int = 0


_state = _AllocatorState()


def allocator_choice() -> str:
    """``LRCR_ROS_ALLOCATOR``, ``keep`` when unset; anything but :data:`ALLOCATOR_CHOICES` is an InputError."""
    choice = os.environ.get(ALLOCATOR_ENV, "").strip().lower() or "keep"
    if choice not in ALLOCATOR_CHOICES:
        raise InputError(f"{ALLOCATOR_ENV} must be one of {', '.join(ALLOCATOR_CHOICES)}, got {choice!r}")
    return choice


def configure_allocator() -> str:
    """Apply :func:`allocator_choice` to this process once and return what is in force (``keep`` falls back
    to ``system`` without glibc). Safe to call again: the first call decides."""
    if _state.policy is None:
        policy = allocator_choice()
        if policy == "keep":
            libc = _glibc()
            if libc is not None and libc.mallopt(_M_MMAP_MAX, 0) and libc.mallopt(_M_TRIM_THRESHOLD, _TRIM_NEVER):
                _state.libc = libc
            else:
                policy = "system"
        _state.policy = policy
    return _state.policy


def release_growth() -> bool:
    """After a frame, under ``keep``: return the heap's free pages to the system if the resident set has grown
    past :data:`GROWTH_LIMIT` times its size after frame :data:`REFERENCE_FRAME`. Returns whether it did; a
    no-op (False) under any other policy."""
    if _state.libc is None:
        return False
    _state.frames += 1
    resident = _resident_bytes()
    if _state.frames == REFERENCE_FRAME:
        _state.reference_bytes = resident
    if _state.frames <= REFERENCE_FRAME or resident <= GROWTH_LIMIT * _state.reference_bytes:
        return False
    _state.libc.malloc_trim(0)
    _state.trims += 1
    return True


def trims() -> int:
    """How many times :func:`release_growth` returned memory in this process."""
    return _state.trims


def _resident_bytes() -> int:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _glibc() -> ctypes.CDLL | None:
    """The C library when it is glibc (the only one whose ``mallopt`` takes these settings), else None."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"))
        libc.gnu_get_libc_version  # noqa: B018 - only glibc has it
    except (OSError, AttributeError, TypeError):
        return None
    libc.mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    libc.mallopt.restype = ctypes.c_int
    libc.malloc_trim.argtypes = (ctypes.c_size_t,)
    libc.malloc_trim.restype = ctypes.c_int
    return libc
