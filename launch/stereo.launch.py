"""Launch lrcr_ros stereo_node (and optionally stereo_image_proc's point_cloud_node) for one stereo camera.

Arguments and remappings follow stereo_image_proc's stereo_image_proc.launch.py:

    ros2 launch lrcr_ros stereo.launch.py namespace:=stereo left_namespace:=left right_namespace:=right
    ros2 launch lrcr_ros stereo.launch.py params_file:=/path/to/stereo_node.yaml launch_point_cloud:=true

The node reads <namespace>/<left_namespace>/image_rect, .../camera_info (and the right ones) and publishes
<namespace>/disparity, <namespace>/attention, ... With launch_point_cloud:=true, stereo_image_proc's
point_cloud_node turns <namespace>/disparity into <namespace>/points2 (it must be installed).
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node, PushRosNamespace


def _default_params_file() -> str:
    try:
        return os.path.join(get_package_share_directory("lrcr_ros"), "config", "stereo_node.yaml")
    except Exception:  # noqa: BLE001 - not installed (e.g. described from the source tree)
        return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config",
                            "stereo_node.yaml")


def generate_launch_description() -> LaunchDescription:
    namespace = LaunchConfiguration("namespace")
    left_ns = LaunchConfiguration("left_namespace")
    right_ns = LaunchConfiguration("right_namespace")
    arguments = [
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the stereo camera"),
        DeclareLaunchArgument("left_namespace", default_value="left",
                              description="namespace (relative to 'namespace') of the left camera's topics"),
        DeclareLaunchArgument("right_namespace", default_value="right",
                              description="namespace (relative to 'namespace') of the right camera's topics"),
        DeclareLaunchArgument("params_file", default_value=_default_params_file(),
                              description="stereo_node parameters (config/stereo_node.yaml)"),
        DeclareLaunchArgument("node_name", default_value="stereo_node", description="name of the stereo node"),
        DeclareLaunchArgument("launch_point_cloud", default_value="false",
                              description="also start stereo_image_proc's point_cloud_node on the disparity"),
    ]
    stereo_node = Node(
        package="lrcr_ros",
        executable="stereo_node",
        name=LaunchConfiguration("node_name"),
        output="screen",
        parameters=[LaunchConfiguration("params_file")],
        remappings=[
            ("left/image_rect", [left_ns, "/image_rect"]),
            ("left/camera_info", [left_ns, "/camera_info"]),
            ("right/image_rect", [right_ns, "/image_rect"]),
            ("right/camera_info", [right_ns, "/camera_info"]),
            ("right/disparity", [right_ns, "/disparity"]),
            ("right/attention", [right_ns, "/attention"]),
        ],
    )
    point_cloud_node = Node(
        package="stereo_image_proc",
        executable="point_cloud_node",
        name="point_cloud_node",
        output="screen",
        condition=IfCondition(LaunchConfiguration("launch_point_cloud")),
        remappings=[
            ("left/camera_info", [left_ns, "/camera_info"]),
            ("right/camera_info", [right_ns, "/camera_info"]),
            ("left/image_rect_color", [left_ns, "/image_rect_color"]),
        ],
    )
    return LaunchDescription([*arguments,
                              GroupAction([PushRosNamespace(namespace), stereo_node, point_cloud_node])])
