"""lrcr_ros/runtime.py: freed memory kept for reuse (the CLI's, the node's and the benchmark workers' default),
and returned when the heap has grown."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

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
