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

Under ``keep``, inside a pipeline frame (:func:`pooled_volumes`), large cost volumes and their aggregates, the
frame's largest buffers (265 MB a view at range 512 and 640x480), do not come from the heap either:
:func:`volume_buffer` hands them out of a pool of private anonymous mappings kept between frames
(:class:`VolumePool`). In the heap they fragmented it: at range 512 the second frame grew the heap from 1.2 to
2.0 GB while 0.9 GB of it lay free in pieces between live blocks (docs/research.md, "2026-12-22 (8)").
"""
from __future__ import annotations

import ctypes
import ctypes.util
import mmap
import os
import threading
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError

if TYPE_CHECKING:
    import torch

ALLOCATOR_ENV = "LRCR_ROS_ALLOCATOR"
ALLOCATOR_CHOICES = ("keep", "system")
GROWTH_LIMIT = 1.1  # x the resident set after the first two frames
# volumes from this size up come from the pool: smaller ones fit the heap's holes, which then serve the frame's
# later stages too (at range 128, 63 MB volumes: 560-590 MB peak from the heap, 660-670 MB pooled; at 256,
# 127 MB volumes: 964 MB from the heap, 831 MB pooled; docs/research.md, "2026-12-22 (8)")
POOL_MIN_BYTES = 96 * 2 ** 20
REFERENCE_FRAME = 2
# glibc <malloc.h>
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_TRIM_NEVER = 2 ** 31 - 1  # the largest value mallopt takes


@dataclass
class _Slot:
    """One mapping of the pool and the array last handed out of it (None: never, or dead: the slot is free)."""

    mapping: mmap.mmap
    nbytes: int
    holder: weakref.ref | None = None
    taken_this_frame: bool = False

    def is_free(self) -> bool:
        return self.holder is None or self.holder() is None


class VolumePool:
    """Float32 buffers in anonymous mappings, kept from frame to frame and handed out again once free.

    A buffer is free when the array it was handed out as has died, that is when no tensor or view anywhere uses
    its memory any more (a torch tensor made by ``from_numpy`` keeps its array alive), so a buffer is never
    handed out twice at once. A frame that needs more buffers of a size than are free maps new ones.
    :meth:`end_frame` unmaps the free buffers the frame did not take (a size the camera no longer sends), so
    the pool holds what one frame at a time needs: three volumes for ``default`` (its peak). The mappings are
    private: a forked child writes into its own copies.
    """

    def __init__(self) -> None:
        self._slots: list[_Slot] = []
        self._lock = threading.Lock()

    def empty(self, shape: tuple[int, ...]) -> "torch.Tensor":
        """An uninitialised float32 tensor of ``shape`` in a pooled buffer (C-contiguous)."""
        import torch

        count = int(np.prod(shape))
        nbytes = count * 4
        if nbytes == 0:
            return torch.empty(shape, dtype=torch.float32)
        with self._lock:
            slot = next((s for s in self._slots if s.nbytes == nbytes and s.is_free()), None)
            if slot is None:
                slot = _Slot(mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE), nbytes)
                self._slots.append(slot)
            array = np.frombuffer(slot.mapping, np.float32, count).reshape(shape)
            slot.holder, slot.taken_this_frame = weakref.ref(array), True
        return torch.from_numpy(array)

    def end_frame(self) -> None:
        """Unmap the free buffers that were not taken since the last call; the others stay for the next frame."""
        with self._lock:
            kept = []
            for slot in self._slots:
                if slot.is_free() and not slot.taken_this_frame:
                    slot.holder = None
                    slot.mapping.close()  # no export left: the array that held one is dead
                else:
                    slot.taken_this_frame = False
                    kept.append(slot)
            self._slots = kept

    @property
    def mapped_bytes(self) -> int:
        """Bytes of all the pool's buffers, free or in use."""
        with self._lock:
            return sum(s.nbytes for s in self._slots)


@dataclass
class _AllocatorState:
    policy: str | None = None  # None: configure_allocator not called yet
    libc: ctypes.CDLL | None = None
    frames: int = 0
    reference_bytes: int = 0
    trims: int = 0
    pool: VolumePool = field(default_factory=VolumePool)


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


_frame = threading.local()  # .pooled: this thread is inside pooled_volumes()


@contextmanager
def pooled_volumes() -> Iterator[None]:
    """One frame whose :func:`volume_buffer` calls, in this thread, take the process's :class:`VolumePool`
    under ``keep``; at its end the pool unmaps the free buffers the frame did not take. Outside such a frame
    (training, scripts, other threads) and under any other policy, volumes come from ``torch.empty``."""
    if _state.libc is None or getattr(_frame, "pooled", False):
        yield
        return
    _frame.pooled = True
    try:
        yield
    finally:
        _frame.pooled = False
        _state.pool.end_frame()


def volume_buffer(shape: tuple[int, ...]) -> "torch.Tensor":
    """An uninitialised float32 tensor for a cost volume or its aggregate: from the pool inside
    :func:`pooled_volumes` when it has at least :data:`POOL_MIN_BYTES`, else ``torch.empty``."""
    if getattr(_frame, "pooled", False) and 4 * int(np.prod(shape)) >= POOL_MIN_BYTES:
        return _state.pool.empty(shape)
    import torch

    return torch.empty(shape, dtype=torch.float32)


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
