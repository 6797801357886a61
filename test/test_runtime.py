"""lrcr_ros/runtime.py: freed memory kept for reuse (the CLI's, the node's and the benchmark workers' default),
and returned when the heap has grown."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from lrcr_ros import runtime
from lrcr_ros.errors import InputError

# allocate, free and allocate again a 64 MB buffer; print the minor page faults of the second allocation
_REUSE = """
import json, resource, sys
import numpy as np
from lrcr_ros.runtime import configure_allocator
policy = configure_allocator()
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
buf = np.ones(16 * 2 ** 20, np.float32); del buf
before = faults(); buf = np.ones(16 * 2 ** 20, np.float32); after = faults()
print(json.dumps({"policy": policy, "faults": after - before}))
"""


def _second_allocation(choice: str) -> dict:
    env = {**os.environ, runtime.ALLOCATOR_ENV: choice, "PYTHONPATH": os.getcwd()}
    env.pop("THP_MEM_ALLOC_ENABLE", None)
    out = subprocess.run([sys.executable, "-c", _REUSE], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


@pytest.mark.skipif(runtime._glibc() is None, reason="mallopt needs glibc")
def test_kept_memory_is_reused_without_page_faults_and_system_returns_it() -> None:
    kept, system = _second_allocation("keep"), _second_allocation("system")
    assert kept["policy"] == "keep" and system["policy"] == "system"
    # 64 MB is 16384 pages of 4 KB (or 32 huge pages where numpy asks for them): the system allocator faults
    # them in again, the kept heap hands back pages that are already resident
    assert kept["faults"] < 100, kept
    assert system["faults"] > kept["faults"], (kept, system)


def test_allocator_choice_reads_the_environment_and_names_a_bad_value(monkeypatch) -> None:
    monkeypatch.delenv(runtime.ALLOCATOR_ENV, raising=False)
    assert runtime.allocator_choice() == "keep"
    monkeypatch.setenv(runtime.ALLOCATOR_ENV, " System ")
    assert runtime.allocator_choice() == "system"
    monkeypatch.setenv(runtime.ALLOCATOR_ENV, "jemalloc")
    with pytest.raises(InputError, match="LRCR_ROS_ALLOCATOR must be one of keep, system, got 'jemalloc'"):
        runtime.allocator_choice()


@pytest.mark.skipif(runtime._glibc() is None, reason="malloc_trim needs glibc")
def test_release_growth_trims_only_past_the_limit_over_the_second_frame(monkeypatch) -> None:
    calls = []

    class FakeLibc:
        def malloc_trim(self, pad: int) -> int:
            calls.append(pad)
            return 1

    state = runtime._AllocatorState(policy="keep", libc=FakeLibc())
    monkeypatch.setattr(runtime, "_state", state)
    resident = iter([900, 1000, 1090, 1101, 1000, 1200])  # after frames 1..6
    monkeypatch.setattr(runtime, "_resident_bytes", lambda: next(resident))
    done = [runtime.release_growth() for _ in range(6)]
    assert done == [False, False, False, True, False, True]  # the limit: 1.1 x 1000 (frame 2)
    assert calls == [0, 0] and runtime.trims() == 2
    monkeypatch.setattr(runtime, "_state", runtime._AllocatorState(policy="system"))
    assert runtime.release_growth() is False  # nothing to do under the system allocator


def test_the_cli_reports_a_bad_allocator_value_as_one_line() -> None:
    env = {**os.environ, runtime.ALLOCATOR_ENV: "jemalloc", "PYTHONPATH": os.getcwd()}
    out = subprocess.run([sys.executable, "-m", "lrcr_ros", "predict", "--help"], env=env, capture_output=True,
                         text=True)
    assert out.returncode == 0  # --help exits before anything runs
    out = subprocess.run([sys.executable, "-m", "lrcr_ros", "predict", "--left", "a.png", "--right", "b.png",
                          "--output", "x.pfm"], env=env,
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip() == ("lrcr_ros predict: error: LRCR_ROS_ALLOCATOR must be one of keep, system, "
                                  "got 'jemalloc'")


def test_the_volume_pool_hands_a_buffer_out_again_only_once_nothing_uses_it() -> None:
    pool = runtime.VolumePool()
    a = pool.empty((2, 3, 4))
    assert a.shape == (2, 3, 4) and a.dtype == torch.float32
    a.fill_(7.0)
    view = a.permute(2, 0, 1)[1:]  # a view keeps the buffer in use after the tensor itself is gone
    del a
    b = pool.empty((2, 3, 4))
    assert pool.mapped_bytes == 2 * 96  # a second buffer: the first is still used by the view
    b.fill_(1.0)
    assert float(view.min()) == 7.0  # and was not handed out again
    del view, b
    c = pool.empty((2, 3, 4))
    assert pool.mapped_bytes == 2 * 96  # a free one was taken again
    c2 = pool.empty((4, 6))  # same bytes, another shape: the other free buffer
    assert pool.mapped_bytes == 2 * 96 and c2.shape == (4, 6)
    d = pool.empty((5,))  # another size: a new buffer
    assert pool.mapped_bytes == 2 * 96 + 20
    del c, c2, d
    pool.end_frame()  # all three were taken this frame: kept
    assert pool.mapped_bytes == 2 * 96 + 20
    e = pool.empty((2, 3, 4))
    pool.end_frame()  # the buffers not taken since the last call are unmapped; e is in use and stays
    assert pool.mapped_bytes == 96
    del e
    pool.end_frame()
    assert pool.mapped_bytes == 0
    assert pool.empty((0, 3)).shape == (0, 3) and pool.mapped_bytes == 0


def test_volumes_come_from_the_pool_only_inside_a_pooled_frame_under_keep(monkeypatch) -> None:
    pool = runtime.VolumePool()
    monkeypatch.setattr(runtime, "POOL_MIN_BYTES", 48)
    monkeypatch.setattr(runtime, "_state", runtime._AllocatorState(policy="system", pool=pool))
    with runtime.pooled_volumes():
        runtime.volume_buffer((3, 4))
    assert pool.mapped_bytes == 0  # system: torch.empty
    monkeypatch.setattr(runtime, "_state", runtime._AllocatorState(policy="keep", libc=object(), pool=pool))
    runtime.volume_buffer((3, 4))
    assert pool.mapped_bytes == 0  # outside a frame (training, scripts): torch.empty
    with runtime.pooled_volumes():
        kept = runtime.volume_buffer((3, 4))
        with runtime.pooled_volumes():  # nested: one frame
            runtime.volume_buffer((3, 4))
        runtime.volume_buffer((2, 5))  # 40 bytes: under POOL_MIN_BYTES, from the heap
        assert pool.mapped_bytes == 96
    assert pool.mapped_bytes == 96  # both taken this frame; kept for the next one
    del kept
    with runtime.pooled_volumes():
        pass
    assert pool.mapped_bytes == 0  # a frame that took none of them unmaps them


class FakeTrimLibc:
    """Stands in for glibc under ``keep`` (release_growth may trim)."""

    def malloc_trim(self, pad: int) -> int:
        return 1


def test_a_pipeline_frame_under_keep_reuses_three_pooled_volumes_and_gives_the_same_disparity(monkeypatch) -> None:
    """``default`` holds three volumes at its peak (two raw, one aggregate; then the left raw one is reused for
    the right aggregate): three buffers, the same ones in the next frame, and the output of torch.empty's."""
    from lrcr_ros.pipeline import StereoPipeline

    pipe = StereoPipeline.from_model("default", max_disparity=32)
    rng = np.random.default_rng(3)
    left = rng.integers(0, 256, (96, 160), dtype=np.uint8)
    right = np.roll(left, -5, axis=1)
    plain = pipe(left, right, channel_order="gray")
    pool = runtime.VolumePool()
    monkeypatch.setattr(runtime, "POOL_MIN_BYTES", 0)  # these volumes are small
    monkeypatch.setattr(runtime, "_state", runtime._AllocatorState(policy="keep", libc=FakeTrimLibc(), pool=pool))
    pooled = pipe(left, right, channel_order="gray")
    slots = [id(s.mapping) for s in pool._slots]
    assert len(slots) == 3
    again = pipe(left, right, channel_order="gray")
    assert [id(s.mapping) for s in pool._slots] == slots
    np.testing.assert_array_equal(plain.disparity, pooled.disparity)
    np.testing.assert_array_equal(plain.disparity, again.disparity)
    np.testing.assert_array_equal(plain.disparity_right, again.disparity_right)
