"""launch/stereo.launch.py: its arguments, and the real `ros2 launch lrcr_ros stereo.launch.py` (Jazzy launch and
launch_ros from ../shared/ros2-python) on a colcon install: the node it starts answers a stereo pair over DDS
under the arguments' names and namespaces, SIGINT stops it, and bad arguments stop the launch before any node
starts. Tests that need ../shared/ros2-python skip, saying why, where it is absent or does not import.
"""
from __future__ import annotations

import ast
import json
import os
import py_compile
import subprocess
from contextlib import closing
from pathlib import Path

import pytest

from ros2_cli import SHARED_ROS2, Ros2Process, colcon_install, require_ros2_tools, sourced_env, started_pids
from ros_harness import PYTHON, Tester, assert_disparity_reply, motorcycle_pair, write_params

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "stereo.launch.py"
# stereo_image_proc's launch arguments and ours, with the defaults docs/node.md and the README document
DEFAULTS = {"namespace": "", "left_namespace": "left", "right_namespace": "right", "node_name": "stereo_node",
            "launch_point_cloud": "false"}
ARGUMENTS = {*DEFAULTS, "params_file"}
REMAPPED = {"left/image_rect", "left/camera_info", "right/image_rect", "right/camera_info", "left/image_raw",
            "right/image_raw"}
ARGS_DOMAIN_ID = 50
SIGINT_DOMAIN_ID = 51
BAD_ARGS_DOMAIN_ID = 52
H, W = 96, 128
LAUNCH_TIMEOUT = 60.0  # s for a launch that must fail to exit, or an interrupted one to finish


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == name]


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / "stereo.launch.pyc"), doraise=True)


def test_launch_file_declares_arguments_and_remaps_inputs():
    tree = ast.parse(LAUNCH_FILE.read_text())
    declared = {c.args[0].value for c in _calls(tree, "DeclareLaunchArgument")}
    assert ARGUMENTS <= declared
    stereo = next(c for c in _calls(tree, "Node")
                  if any(k.arg == "executable" and getattr(k.value, "value", None) == "stereo_node"
                         for k in c.keywords))
    remaps = next(k.value for k in stereo.keywords if k.arg == "remappings")
    sources = {t.elts[0].value for t in remaps.elts}
    assert REMAPPED <= sources
    assert any(k.arg == "parameters" for k in stereo.keywords)


def test_launch_description_arguments_and_defaults(tmp_path):
    """generate_launch_description() under the real launch packages: every argument with its default."""
    require_ros2_tools()
    script = (
        "import importlib.util, json, sys\n"
        "from launch import LaunchContext\n"
        "from launch.actions import DeclareLaunchArgument\n"
        "from launch.utilities import perform_substitutions\n"
        "spec = importlib.util.spec_from_file_location('stereo_launch', sys.argv[1])\n"
        "module = importlib.util.module_from_spec(spec); spec.loader.exec_module(module)\n"
        "ctx = LaunchContext()\n"
        "print(json.dumps({e.name: perform_substitutions(ctx, e.default_value)\n"
        "                  for e in module.generate_launch_description().entities\n"
        "                  if isinstance(e, DeclareLaunchArgument)}))\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(SHARED_ROS2),
                                                                   os.environ.get("PYTHONPATH")])))
    done = subprocess.run([PYTHON, "-c", script, str(LAUNCH_FILE)], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    defaults = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(defaults) == ARGUMENTS
    assert {k: defaults[k] for k in DEFAULTS} == DEFAULTS
    params = Path(defaults["params_file"])
    assert params.parts[-2:] == ("config", "stereo_node.yaml") and params.is_file(), params


# -- ros2 launch on a colcon install ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    require_ros2_tools()
    return colcon_install(tmp_path_factory.mktemp("launch_ws"))


@pytest.fixture(scope="module")
def fake_stereo_image_proc(tmp_path_factory) -> tuple[Path, Path]:
    """An ament prefix holding a stand-in ``stereo_image_proc`` point_cloud_node (it writes its arguments, one a
    line, to a file and sleeps): (prefix, arguments file)."""
    prefix = tmp_path_factory.mktemp("stereo_image_proc")
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / "stereo_image_proc"
    marker.parent.mkdir(parents=True)
    marker.touch()
    args_file = prefix / "point_cloud_node.args"
    exe = prefix / "lib" / "stereo_image_proc" / "point_cloud_node"
    exe.parent.mkdir(parents=True)
    exe.write_text(f"#!/bin/sh\nprintf '%s\\n' \"$@\" > '{args_file}'\nexec sleep 300\n")
    exe.chmod(0o755)
    return prefix, args_file


def _launch_env(workspace: Path, domain_id: int, *prefixes: Path) -> dict[str, str]:
    env = sourced_env(workspace, domain_id, with_ros2=True)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([*map(str, prefixes), env["AMENT_PREFIX_PATH"]])
    return env


def _tiny_params(folder: Path, tiny: Path, **extra: object) -> Path:
    return write_params(folder, {"model": str(tiny), "threads": 1, "diagnostics_period": 0.2, **extra})


def _launch(args: list[str], env: dict[str, str], folder: Path) -> Ros2Process:
    return Ros2Process(["launch", "lrcr_ros", "stereo.launch.py", *args], env, folder, "ros2_launch")


@pytest.mark.colcon
def test_launch_arguments_name_the_node_and_its_topics(workspace, fake_stereo_image_proc, tmp_path, tiny, pipe):
    """namespace, node_name, params_file, left/right_namespace and launch_point_cloud:=true all take effect."""
    prefix, pc_args = fake_stereo_image_proc
    params = _tiny_params(tmp_path, tiny, publish={"right": True})
    args = ["namespace:=cam", "node_name:=depth_node", f"params_file:={params}", "left_namespace:=cam_l",
            "right_namespace:=cam_r", "launch_point_cloud:=true"]
    with closing(Tester(ARGS_DOMAIN_ID, namespace="/cam")) as tester, \
            _launch(args, _launch_env(workspace, ARGS_DOMAIN_ID, prefix), tmp_path) as launch:
        from sensor_msgs.msg import CameraInfo, Image
        from stereo_msgs.msg import DisparityImage

        # the tester publishes where the node must listen: /cam/cam_l/..., /cam/cam_r/...
        tester.pubs = {"left_image": tester.node.create_publisher(Image, "cam_l/image_rect", 10),
                       "right_image": tester.node.create_publisher(Image, "cam_r/image_rect", 10),
                       "left_info": tester.node.create_publisher(CameraInfo, "cam_l/camera_info", 10),
                       "right_info": tester.node.create_publisher(CameraInfo, "cam_r/camera_info", 10)}
        right: list = []
        tester.node.create_subscription(DisparityImage, "cam_r/disparity", right.append, 10)
        tester.wait_ready(launch)
        assert ("depth_node", "/cam") in tester.node.get_node_names_and_namespaces()

        pair = motorcycle_pair(H, W)
        expected = pipe(*pair, channel_order="rgb")
        stamp_ns = tester.send(pair, 500)
        assert_disparity_reply(tester.reply_to(stamp_ns, timeout=60), expected.disparity)  # /cam/disparity
        tester.wait_for(lambda: right, 30, "/cam/cam_r/disparity")
        assert right[0].header.stamp.sec == 500

        pids = started_pids(launch.log())
        assert {"stereo_node-1", "point_cloud_node-2"} <= set(pids), launch.log()
        tester.wait_for(lambda: pc_args.exists() and pc_args.read_text(), 10, "point_cloud_node started")
        argv = pc_args.read_text().splitlines()
        for remap in ("__node:=point_cloud_node", "__ns:=/cam", "left/camera_info:=cam_l/camera_info",
                      "right/camera_info:=cam_r/camera_info", "left/image_rect_color:=cam_l/image_rect_color"):
            assert remap in argv, argv
        assert launch.alive()


@pytest.mark.colcon
def test_sigint_to_ros2_launch_stops_the_node(workspace, tmp_path, tiny, pipe):
    """Default names and topics answer a pair; SIGINT to `ros2 launch` alone stops the node cleanly, none left."""
    with closing(Tester(SIGINT_DOMAIN_ID)) as tester, \
            _launch([f"params_file:={_tiny_params(tmp_path, tiny)}"], _launch_env(workspace, SIGINT_DOMAIN_ID),
                    tmp_path) as launch:
        tester.wait_ready(launch)
        assert ("stereo_node", "/") in tester.node.get_node_names_and_namespaces()
        pair = motorcycle_pair(H, W)
        assert_disparity_reply(tester.reply_to(tester.send(pair, 600), timeout=60),
                               pipe(*pair, channel_order="rgb").disparity)
        node_pid = started_pids(launch.log())["stereo_node-1"]

        launch.interrupt()  # the launch process only: it must pass the shutdown on to the node
        assert launch.wait(LAUNCH_TIMEOUT) == 0, launch.log()
        assert launch.leftovers() == [], "processes left after SIGINT to ros2 launch"
        log = launch.log()
        assert f"process has finished cleanly [pid {node_pid}]" in log, log  # on SIGINT, not SIGTERM / SIGKILL


@pytest.mark.colcon
@pytest.mark.parametrize("case", ["missing_params", "params_directory", "no_stereo_image_proc",
                                  "no_point_cloud_node", "bad_switch"])
def test_bad_arguments_stop_the_launch_before_any_node_starts(case, workspace, tmp_path, tiny):
    """Each bad argument: `ros2 launch` exits 1 with an error naming it and what to do; nothing was started."""
    params = _tiny_params(tmp_path, tiny)
    prefixes: list[Path] = []
    if case == "missing_params":
        missing = tmp_path / "nonexistent.yaml"
        args, expected = [f"params_file:={missing}"], f"params_file:={missing} does not exist"
    elif case == "params_directory":
        args, expected = [f"params_file:={tmp_path}"], f"params_file:={tmp_path} is a directory"
    elif case == "no_stereo_image_proc":
        args = [f"params_file:={params}", "launch_point_cloud:=true"]
        expected = "needs the package 'stereo_image_proc', which is not found"
    elif case == "no_point_cloud_node":  # the package is there, its point_cloud_node is not
        prefix = tmp_path / "prefix"
        marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / "stereo_image_proc"
        marker.parent.mkdir(parents=True)
        marker.touch()
        prefixes.append(prefix)
        args = [f"params_file:={params}", "launch_point_cloud:=true"]
        expected = f"needs {prefix}/lib/stereo_image_proc/point_cloud_node, which is not an executable file"
    else:
        args, expected = [f"params_file:={params}", "launch_point_cloud:=maybe"], "launch_point_cloud:=maybe"
    with _launch(args, _launch_env(workspace, BAD_ARGS_DOMAIN_ID, *prefixes), tmp_path) as launch:
        assert launch.wait(LAUNCH_TIMEOUT) == 1, launch.log()
        log = launch.log()
        error = next((line for line in log.splitlines() if "[ERROR] [launch]" in line), "")
        assert expected in error, log
        if "launch_point_cloud" in args[-1]:
            assert "launch_point_cloud:=false" in error or "launch_point_cloud at false" in error, error
        assert "process started" not in log, log
        assert launch.leftovers(settle=0) == []
