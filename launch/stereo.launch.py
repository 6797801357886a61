"""Launch lrcr_ros stereo_node (and optionally stereo_image_proc's point_cloud_node) for one stereo camera.

Arguments and remappings follow stereo_image_proc's stereo_image_proc.launch.py:

    ros2 launch lrcr_ros stereo.launch.py namespace:=stereo left_namespace:=left right_namespace:=right
    ros2 launch lrcr_ros stereo.launch.py params_file:=/path/to/stereo_node.yaml launch_point_cloud:=true

The node reads <namespace>/<left_namespace>/image_rect (image_raw with its rectify parameter; image_transport's
.../image_rect/compressed with image_transport: compressed), .../camera_info (and the right ones) and publishes
<namespace>/disparity, <namespace>/attention, ... With launch_point_cloud:=true, stereo_image_proc's
point_cloud_node turns <namespace>/disparity into <namespace>/points2 (it must be installed).

The arguments are checked before any node starts: a params_file that is not a file, a launch_point_cloud that
is not true/false, or launch_point_cloud:=true without stereo_image_proc's point_cloud_node installed stop the
launch with an error naming the problem, so no node is left running on defaults or without its partner.
"""
from __future__ import annotations

import os

from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node, PushRosNamespace

POINT_CLOUD_PACKAGE = "stereo_image_proc"
POINT_CLOUD_EXECUTABLE = "point_cloud_node"


class LaunchArgumentError(RuntimeError):
    """A launch argument that cannot work; raised before any node starts (ros2 launch prints it, exits 1)."""


def _default_params_file() -> str:
    """The installed share/lrcr_ros/config/stereo_node.yaml (the source tree's where not installed)."""
    try:
        return os.path.join(get_package_share_directory("lrcr_ros"), "config", "stereo_node.yaml")
    except Exception:  # noqa: BLE001 - not installed (e.g. described from the source tree)
        return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config",
                            "stereo_node.yaml")


def _checked_params_file(path: str) -> str:
    """``path`` if it is a readable file, else :class:`LaunchArgumentError` naming it."""
    if not os.path.isfile(path):
        what = "is a directory" if os.path.isdir(path) else "does not exist"
        where = "" if os.path.isabs(path) else f" (relative to {os.getcwd()})"
        raise LaunchArgumentError(
            f"params_file:={path} {what}{where}: pass an existing stereo_node parameters file "
            "(config/stereo_node.yaml is the template), or leave params_file out for the installed "
            f"{_default_params_file()}")
    if not os.access(path, os.R_OK):
        raise LaunchArgumentError(f"params_file:={path} is not readable by this user: check its permissions")
    return path


def _check_point_cloud_node() -> None:
    """:class:`LaunchArgumentError` unless stereo_image_proc's point_cloud_node is installed (where launch_ros
    would look for it: ``<package prefix>/lib/stereo_image_proc/point_cloud_node``)."""
    fix = ("install it (apt install ros-jazzy-stereo-image-proc, then source its setup file) or leave "
           "launch_point_cloud at false (stereo_node publishes points2 itself with publish.points2: true)")
    try:
        prefix = get_package_prefix(POINT_CLOUD_PACKAGE)
    except PackageNotFoundError:
        raise LaunchArgumentError(
            f"launch_point_cloud:=true needs the package '{POINT_CLOUD_PACKAGE}', which is not found in "
            f"AMENT_PREFIX_PATH ({os.environ.get('AMENT_PREFIX_PATH', '')}): {fix}") from None
    executable = os.path.join(prefix, "lib", POINT_CLOUD_PACKAGE, POINT_CLOUD_EXECUTABLE)
    if not (os.path.isfile(executable) and os.access(executable, os.X_OK)):
        raise LaunchArgumentError(
            f"launch_point_cloud:=true needs {executable}, which is not an executable file "
            f"('{POINT_CLOUD_PACKAGE}' is installed at {prefix} without it): {fix}")


def _checked_switch(name: str, value: str) -> bool:
    """A true/false launch argument (also 1/0, any case), else :class:`LaunchArgumentError` naming it."""
    if value.strip().lower() in ("true", "1"):
        return True
    if value.strip().lower() in ("false", "0"):
        return False
    raise LaunchArgumentError(f"{name}:={value} is not a switch: pass {name}:=true or {name}:=false")


def _nodes(context: LaunchContext) -> list:
    """Check the arguments, then the node group (stereo_node, and point_cloud_node if asked for)."""
    params_file = _checked_params_file(LaunchConfiguration("params_file").perform(context))
    point_cloud = _checked_switch("launch_point_cloud", LaunchConfiguration("launch_point_cloud").perform(context))
    if point_cloud:
        _check_point_cloud_node()
    left_ns = LaunchConfiguration("left_namespace")
    right_ns = LaunchConfiguration("right_namespace")
    stereo_node = Node(
        package="lrcr_ros",
        executable="stereo_node",
        name=LaunchConfiguration("node_name"),
        output="screen",
        parameters=[params_file],
        remappings=[
            ("left/image_rect", [left_ns, "/image_rect"]),
            ("left/image_raw", [left_ns, "/image_raw"]),  # the inputs with rectify: true
            ("left/camera_info", [left_ns, "/camera_info"]),
            ("right/image_rect", [right_ns, "/image_rect"]),
            ("right/image_raw", [right_ns, "/image_raw"]),
            ("right/camera_info", [right_ns, "/camera_info"]),
            ("right/disparity", [right_ns, "/disparity"]),
            ("right/attention", [right_ns, "/attention"]),
        ],
    )
    nodes = [stereo_node]
    if point_cloud:
        nodes.append(Node(
            package=POINT_CLOUD_PACKAGE,
            executable=POINT_CLOUD_EXECUTABLE,
            name="point_cloud_node",
            output="screen",
            remappings=[
                ("left/camera_info", [left_ns, "/camera_info"]),
                ("right/camera_info", [right_ns, "/camera_info"]),
                ("left/image_rect_color", [left_ns, "/image_rect_color"]),
            ],
        ))
    return [GroupAction([PushRosNamespace(LaunchConfiguration("namespace")), *nodes])]


def generate_launch_description() -> LaunchDescription:
    """The arguments (stereo_image_proc's names and defaults) and the checked node group."""
    arguments = [
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the stereo camera"),
        DeclareLaunchArgument("left_namespace", default_value="left",
                              description="namespace (relative to 'namespace') of the left camera's topics"),
        DeclareLaunchArgument("right_namespace", default_value="right",
                              description="namespace (relative to 'namespace') of the right camera's topics"),
        DeclareLaunchArgument("params_file", default_value=_default_params_file(),
                              description="stereo_node parameters (config/stereo_node.yaml); must exist"),
        DeclareLaunchArgument("node_name", default_value="stereo_node", description="name of the stereo node"),
        DeclareLaunchArgument("launch_point_cloud", default_value="false",
                              description="also start stereo_image_proc's point_cloud_node on the disparity "
                                          "(true/false; true needs stereo_image_proc installed)"),
    ]
    return LaunchDescription([*arguments, OpaqueFunction(function=_nodes)])
