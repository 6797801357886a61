"""launch/stereo.launch.py compiles, declares stereo_image_proc's arguments, and describes cleanly where the
``launch`` packages exist (they are not installed in the .venv, so that part is skipped there)."""
from __future__ import annotations

import ast
import importlib.util
import py_compile
from pathlib import Path

import pytest

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "stereo.launch.py"
ARGUMENTS = {"namespace", "left_namespace", "right_namespace", "params_file", "node_name", "launch_point_cloud"}
REMAPPED = {"left/image_rect", "left/camera_info", "right/image_rect", "right/camera_info"}


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == name]


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / "stereo.launch.pyc"), doraise=True)


def test_launch_file_declares_arguments_and_remaps_inputs():
    tree = ast.parse(LAUNCH_FILE.read_text())
    declared = {c.args[0].value for c in _calls(tree, "DeclareLaunchArgument")}
    assert ARGUMENTS <= declared
    nodes = {next(k.value.value for k in c.keywords if k.arg == "executable"): c for c in _calls(tree, "Node")}
    stereo = nodes["stereo_node"]
    remaps = next(k.value for k in stereo.keywords if k.arg == "remappings")
    sources = {t.elts[0].value for t in remaps.elts}
    assert REMAPPED <= sources
    assert any(k.arg == "parameters" for k in stereo.keywords)


def test_generate_launch_description_where_launch_is_installed():
    if importlib.util.find_spec("launch") is None or importlib.util.find_spec("launch_ros") is None:
        pytest.skip("the ROS 'launch' / 'launch_ros' packages are not installed in this environment")
    spec = importlib.util.spec_from_file_location("stereo_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    from launch.actions import DeclareLaunchArgument

    description = module.generate_launch_description()
    names = {e.name for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    assert ARGUMENTS <= names
