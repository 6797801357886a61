"""colcon builds the package as a Jazzy workspace would; the installed stereo_node starts and answers a pair.

Select with ``-m colcon``. Needs ``.venv/bin/colcon`` (``make colcon`` installs colcon-common-extensions).
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from ros_harness import REPO, assert_disparity_reply, motorcycle_pair, ros_env, running_node

pytestmark = pytest.mark.colcon
DOMAIN_ID = 46
COLCON = REPO / ".venv" / "bin" / "colcon"


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    if not COLCON.exists():
        pytest.skip(f"{COLCON} not found: run `make colcon` (pip-installs colcon-common-extensions into .venv)")
    ws = tmp_path_factory.mktemp("colcon_ws")
    cmd = [str(COLCON), "--log-base", str(ws / "log"), "build", "--base-paths", str(REPO),
           "--packages-select", "lrcr_ros", "--build-base", str(ws / "build"), "--install-base", str(ws / "install")]
    done = subprocess.run(cmd, cwd=ws, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"colcon build failed:\n{done.stdout}\n{done.stderr}"
    return ws / "install"


@pytest.fixture(scope="module")
def installed_env(workspace) -> dict[str, str]:
    """The environment `source install/setup.bash` gives (PYTHONPATH, AMENT_PREFIX_PATH, PATH, ...)."""
    done = subprocess.run(["bash", "-c", f"source '{workspace}/setup.bash' && env -0"], capture_output=True,
                          timeout=60, env=ros_env(DOMAIN_ID))
    assert done.returncode == 0, done.stderr.decode()
    env = dict(item.split("=", 1) for item in done.stdout.decode().split("\0") if "=" in item)
    assert str(workspace / "lrcr_ros") in env.get("AMENT_PREFIX_PATH", "")
    return env


def test_install_layout(workspace):
    pkg = workspace / "lrcr_ros"
    for rel in ("lib/lrcr_ros/stereo_node", "lib/lrcr_ros/predict", "share/lrcr_ros/package.xml",
                "share/lrcr_ros/config/stereo_node.yaml", "share/lrcr_ros/launch/stereo.launch.py",
                "share/ament_index/resource_index/packages/lrcr_ros"):
        assert (pkg / rel).is_file(), rel
    presets = sorted(p.name for p in (pkg / "share/lrcr_ros/config/presets").glob("*.yaml"))
    assert presets == sorted(p.name for p in (REPO / "config" / "presets").glob("*.yaml")) and "default.yaml" in presets


def test_installed_package_is_imported_and_finds_its_config(workspace, installed_env, tmp_path):
    done = subprocess.run(
        [str(REPO / ".venv" / "bin" / "python"), "-c",
         "import lrcr_ros, lrcr_ros.presets as p; print(lrcr_ros.__file__); print(p.config_dir()); "
         "print(' '.join(p.preset_names()))"],
        cwd=tmp_path, env=installed_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    module_file, config, names = done.stdout.strip().splitlines()
    assert module_file.startswith(str(workspace)), module_file  # the installed copy, not the source tree
    assert Path(config) == workspace / "lrcr_ros" / "share" / "lrcr_ros" / "config"
    assert "default" in names.split()


def test_installed_predict_runs(workspace, installed_env, tmp_path):
    done = subprocess.run([str(workspace / "lrcr_ros/lib/lrcr_ros/predict"), "--help"], cwd=tmp_path,
                          env=installed_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "usage" in done.stdout.lower()


def test_installed_stereo_node_answers_a_pair(workspace, installed_env, tmp_path, tiny, tester, pipe):
    params = {"model": str(tiny), "threads": 1, "diagnostics_period": 0.2}
    with running_node(tester, tmp_path, params, DOMAIN_ID,
                      command=[str(workspace / "lrcr_ros/lib/lrcr_ros/stereo_node")], env=installed_env) as node:
        pair = motorcycle_pair(96, 128)
        msg = tester.reply_to(tester.send(pair, 300), timeout=60)
        assert_disparity_reply(msg, pipe(*pair, channel_order="rgb").disparity)
        assert node.alive()
