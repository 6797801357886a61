"""colcon builds the package as a Jazzy workspace would; the installed stereo_node starts and answers a pair,
run directly and through the real `ros2 run` (../shared/ros2-python; that test skips, saying why, without it).

Select with ``-m colcon``. Needs ``.venv/bin/colcon`` (``make colcon`` installs colcon-common-extensions).
"""
from __future__ import annotations

import subprocess
from contextlib import closing
from pathlib import Path

import pytest

from ros2_cli import Ros2Process, colcon_install, require_ros2_tools, sourced_env
from ros_harness import REPO, Tester, assert_disparity_reply, motorcycle_pair, running_node, write_params

pytestmark = pytest.mark.colcon
DOMAIN_ID = 46
RUN_DOMAIN_ID = 47  # the ros2 run test's own domain: no diagnostics or endpoints left from the node above


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    return colcon_install(tmp_path_factory.mktemp("colcon_ws"))


@pytest.fixture(scope="module")
def installed_env(workspace) -> dict[str, str]:
    """The environment `source install/setup.bash` gives (PYTHONPATH, AMENT_PREFIX_PATH, PATH, ...)."""
    return sourced_env(workspace, DOMAIN_ID)


def test_install_layout(workspace):
    pkg = workspace / "lrcr_ros"
    for rel in ("lib/lrcr_ros/stereo_node", "lib/lrcr_ros/predict", "share/lrcr_ros/package.xml",
                "share/lrcr_ros/config/stereo_node.yaml", "share/lrcr_ros/config/dds/fastdds_large_images.xml",
                "share/lrcr_ros/launch/stereo.launch.py",
                "share/ament_index/resource_index/packages/lrcr_ros"):
        assert (pkg / rel).is_file(), rel
    presets = sorted(p.name for p in (pkg / "share/lrcr_ros/config/presets").glob("*.yaml"))
    assert presets == sorted(p.name for p in (REPO / "config" / "presets").glob("*.yaml")) and "default.yaml" in presets


def test_installed_package_is_imported_and_finds_its_config(workspace, installed_env, tmp_path):
    done = subprocess.run(
        [str(REPO / ".venv" / "bin" / "python"), "-c",
         "import lrcr_ros, lrcr_ros.presets as p; print(lrcr_ros.__file__); print(p.config_dir()); "
         "print(' '.join(p.preset_names())); "
         "from lrcr_ros.model.tower_inference import shipped_calibrations; print(len(shipped_calibrations()))"],
        cwd=tmp_path, env=installed_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    module_file, config, names, calibrations = done.stdout.strip().splitlines()
    assert int(calibrations) >= 1  # lrcr_ros/weights/int8_calibration.json is installed with the weights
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
        profile = workspace / "lrcr_ros/share/lrcr_ros/config/dds/fastdds_large_images.xml"
        if not any(k in installed_env for k in ("FASTRTPS_DEFAULT_PROFILES_FILE", "LRCR_ROS_FASTDDS_PROFILE")):
            assert f"transport: Fast DDS profile {profile.resolve()}" in node.log()  # the installed copy


def test_ros2_run_stereo_node_answers_a_pair_and_stops_on_ctrl_c(workspace, tmp_path, tiny, pipe):
    """`ros2 run lrcr_ros stereo_node` (the real ros2cli) finds the installed node; Ctrl-C stops both."""
    require_ros2_tools()
    env = sourced_env(workspace, RUN_DOMAIN_ID, with_ros2=True)
    params = write_params(tmp_path, {"model": str(tiny), "threads": 1, "diagnostics_period": 0.2})
    command = ["run", "lrcr_ros", "stereo_node", "--ros-args", "--params-file", str(params)]
    with closing(Tester(RUN_DOMAIN_ID)) as tester, Ros2Process(command, env, tmp_path, "ros2_run") as run:
        tester.wait_ready(run)
        installed = str(workspace / "lrcr_ros/lib/lrcr_ros/stereo_node")
        assert any(installed in p for p in run.leftovers(settle=0)), run.leftovers(settle=0)
        pair = motorcycle_pair(96, 128)
        msg = tester.reply_to(tester.send(pair, 400), timeout=60)
        assert_disparity_reply(msg, pipe(*pair, channel_order="rgb").disparity)
        run.interrupt(whole_group=True)  # what Ctrl-C in the terminal sends (ros2 run relies on it)
        assert run.wait(30) == 0, run.log()
        assert run.leftovers() == [], "processes left after Ctrl-C to ros2 run"
