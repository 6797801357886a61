"""Which Fast DDS profile lrcr_ros's own ROS processes load: shared-memory segments that hold camera images.

Fast DDS (ROS 2 Jazzy's default middleware) moves messages between processes on one host through a 512 KB
shared-memory segment per process. Larger messages overrun it before the subscriber has read them: a 640x480
rgb8 pair over SensorDataQoS reached a live ``stereo_node`` 0 to 2 times in 10, and under reliable QoS the lost
samples came on the writer's next heartbeat, 2-3 s late (docs/node.md, "Images over 512 KB on one host").
``config/dds/fastdds_large_images.xml`` gives each process a 16 MB segment instead.

The profile acts on the segment of the process that *publishes*, so the node loading it makes its own outputs
arrive; the camera driver needs it too (docs/node.md). ``LRCR_ROS_FASTDDS_PROFILE`` chooses, for the node, the
benchmark's and the bag replay's publishers:

* ``auto`` (the default): lrcr_ros's profile, unless the user has configured Fast DDS already (a profiles file
  or builtin-transport variable, or a ``DEFAULT_FASTRTPS_PROFILES.xml`` in the working directory, which Fast DDS
  loads by itself), the middleware is not Fast DDS, or ``/dev/shm`` has less than 32 MB free (a Docker
  container's default 64 MB shared by several such processes);
* ``off``: Fast DDS's own defaults;
* a path: that profiles file, on the same conditions as ``auto``.

It has to be set before the process creates its first DDS participant (``rclpy.init``).
"""
from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Mapping, MutableMapping
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

PROFILE_ENV = "LRCR_ROS_FASTDDS_PROFILE"
# Fast DDS 2.x (Jazzy) reads the first, 3.x the second: both are set, and either set by the user wins
PROFILES_FILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
USER_TRANSPORT_VARS = (*PROFILES_FILE_VARS, "FASTDDS_BUILTIN_TRANSPORTS")
CWD_PROFILE_FILES = ("DEFAULT_FASTRTPS_PROFILES.xml", "DEFAULT_FASTDDS_PROFILES.xml")
PROFILE_NAME = "fastdds_large_images.xml"
SHM_DIR = "/dev/shm"
SHM_DEFAULT_SEGMENT_BYTES = 512 * 1024  # Fast DDS's builtin shared-memory segment
# auto loads the profile only with room for two of its 16 MB segments: a full tmpfs would fail the process
SHM_FREE_NEEDED_BYTES = 32 * 2 ** 20


@dataclass(frozen=True)
class ProfileChoice:
    """``path``: the profiles file to load (None: leave Fast DDS as configured); ``reason``: one line why."""

    path: Path | None
    reason: str


def large_images_profile() -> Path:
    """lrcr_ros's profile: ``config/dds/fastdds_large_images.xml`` of the source tree or the installed share."""
    from ..presets import config_dir

    path = config_dir() / "dds" / PROFILE_NAME
    if not path.is_file():
        raise InputError(f"lrcr_ros's Fast DDS profile {path} is missing: reinstall the package, or set "
                         f"{PROFILE_ENV}=off")
    return path


def _fast_dds(env: Mapping[str, str]) -> bool:
    """The middleware is Fast DDS: ``RMW_IMPLEMENTATION`` unset (Jazzy's default) or an rmw_fastrtps one."""
    rmw = env.get("RMW_IMPLEMENTATION", "").strip()
    return not rmw or "fastrtps" in rmw


def choose_profile(env: Mapping[str, str], cwd: Path,
                   free_shm: Callable[[], int | None] | None = None) -> ProfileChoice:
    """What :func:`apply_profile` does for the environment ``env`` in the working directory ``cwd``;
    ``free_shm`` gives the free bytes of ``/dev/shm`` (:func:`shm_free_bytes` by default)."""
    setting = env.get(PROFILE_ENV, "").strip() or "auto"
    if setting.lower() == "off":
        return ProfileChoice(None, f"Fast DDS's own transport settings ({PROFILE_ENV}=off)")
    if not _fast_dds(env):
        return ProfileChoice(None, f"middleware {env['RMW_IMPLEMENTATION']}: no Fast DDS profile applied")
    configured = [v for v in USER_TRANSPORT_VARS if env.get(v, "").strip()]
    if configured:
        return ProfileChoice(None, f"Fast DDS as configured by {configured[0]}={env[configured[0]]}")
    local = [name for name in CWD_PROFILE_FILES if (cwd / name).is_file()]
    if local:
        return ProfileChoice(None, f"Fast DDS as configured by {cwd / local[0]}")
    if setting.lower() == "auto":
        free = (free_shm or shm_free_bytes)()
        if free is not None and free < SHM_FREE_NEEDED_BYTES:
            return ProfileChoice(None, f"Fast DDS's own transport settings: only {free / 2 ** 20:.0f} MB free in "
                                 f"{SHM_DIR}, under the {SHM_FREE_NEEDED_BYTES // 2 ** 20} MB that lrcr_ros's profile "
                                 "needs (a Docker container needs a larger --shm-size)")
        path = large_images_profile()
    else:
        path = Path(setting).expanduser()
        if not path.is_file():
            raise InputError(f"{PROFILE_ENV}={setting!r}: no such file (use auto, off or a Fast DDS XML "
                             "profiles file)")
    return ProfileChoice(path.resolve(), f"Fast DDS profile {path.resolve()}")


def shm_free_bytes(folder: str | None = None) -> int | None:
    """Free bytes in the shared-memory file system (None where there is none, as on macOS)."""
    try:
        return shutil.disk_usage(folder or SHM_DIR).free
    except OSError:
        return None


def apply_profile(environ: MutableMapping[str, str] | None = None, cwd: Path | None = None,
                  free_shm: Callable[[], int | None] | None = None) -> ProfileChoice:
    """Point Fast DDS at :func:`choose_profile`'s file in ``environ`` (this process's environment by default,
    inherited by the processes it starts). Call it before ``rclpy.init``."""
    environ = os.environ if environ is None else environ
    choice = choose_profile(environ, Path.cwd() if cwd is None else cwd, free_shm)
    if choice.path is not None:
        for var in PROFILES_FILE_VARS:
            environ[var] = str(choice.path)
    return choice


def profile_in_force(env: Mapping[str, str] | None = None) -> str:
    """The profiles file Fast DDS loads in this environment, or ``defaults``: for diagnostics."""
    env = os.environ if env is None else env
    return next((env[v] for v in PROFILES_FILE_VARS if env.get(v, "").strip()), "defaults")


def lost_sample_hint(message_bytes: int, env: Mapping[str, str] | None = None) -> str:
    """A hint for missing inputs when they are larger than Fast DDS's default segment ("" otherwise, or when
    the middleware is not Fast DDS): the publisher's segment decides, and the node cannot see it."""
    env = os.environ if env is None else env
    if message_bytes <= SHM_DEFAULT_SEGMENT_BYTES or not _fast_dds(env):
        return ""
    try:
        profile = str(large_images_profile())
    except InputError:
        profile = f"lrcr_ros's config/dds/{PROFILE_NAME}"
    return (f"; these images are {message_bytes / 2 ** 20:.1f} MB, larger than Fast DDS's default 512 KB "
            "shared-memory segment, which between processes on one host loses such messages (best effort) or "
            "delays them about 3 s (reliable): start the image publisher with "
            f"FASTRTPS_DEFAULT_PROFILES_FILE={profile} (docs/node.md)")
