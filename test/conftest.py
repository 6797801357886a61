"""Fixtures shared by the stereo node and bag tests (the helpers themselves are in ros_harness.py).

Module-scoped fixtures read the requesting module's constants: ``DOMAIN_ID`` (its ROS domain, distinct per
module so runs do not cross-talk) and ``H``, ``W`` (its image size).
"""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lrcr_ros.ros.fastdds_profile import PROFILES_FILE_VARS

from ros_harness import Tester, environ_set, motorcycle_pair, write_tiny_preset


@pytest.fixture(scope="module", autouse=True)
def fastdds_profile_stays_in_its_module() -> Iterator[None]:
    """bag_replay and the cold-start benchmark point this process's Fast DDS at lrcr_ros's profile (and the
    nodes they start inherit it): undo that after each module, so every module's nodes choose for themselves."""
    with environ_set(PROFILES_FILE_VARS):
        yield


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny WTA preset (MC-CNN fast at half resolution, 16 px) as a YAML file."""
    return write_tiny_preset(tmp_path_factory.mktemp("preset"))


@pytest.fixture(scope="module")
def tester(request: pytest.FixtureRequest) -> Iterator[Tester]:
    """A tester node on the module's ``DOMAIN_ID``."""
    t = Tester(request.module.DOMAIN_ID)
    yield t
    t.close()


@pytest.fixture(scope="module")
def pair(request: pytest.FixtureRequest) -> tuple[np.ndarray, np.ndarray]:
    """skimage's Motorcycle pair (RGB uint8) at the module's ``H`` x ``W``."""
    return motorcycle_pair(request.module.H, request.module.W)


@pytest.fixture(scope="module")
def pipe(tiny: Path) -> Any:
    """A StereoPipeline on the tiny preset, one torch thread (do not change its settings: it is shared)."""
    import torch

    from lrcr_ros.pipeline import StereoPipeline

    torch.set_num_threads(1)
    return StereoPipeline.from_model(str(tiny), threads=1)
