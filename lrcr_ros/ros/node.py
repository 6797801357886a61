"""``stereo_node``: learned stereo disparity and LRCR attention as a ROS 2 node over :class:`StereoPipeline`.

Topics (relative, remappable) follow stereo_image_proc: ``left/image_rect``, ``right/image_rect``,
``left/camera_info``, ``right/camera_info`` in; ``disparity`` (stereo_msgs/DisparityImage), ``attention`` and
optionally ``right/disparity``, ``right/attention``, ``depth``, ``points2`` out; ``/diagnostics``. The node
class is :class:`lrcr_ros.ros.stereo_node.StereoNode`; this module is its command line (``--help`` imports
neither rclpy nor torch).

Run: ``python -m lrcr_ros stereo_node --ros-args --params-file config/stereo_node.yaml`` or
``ros2 run lrcr_ros stereo_node --ros-args ...``.
"""
from __future__ import annotations

import argparse
import re
import time

from ..errors import InputError

NODE_NAME = "stereo_node"


def _rcl_message(exc: BaseException) -> str:
    """An rcl error without its C source locations (", at /project/src/...c:123")."""
    return re.sub(r",? at /\S+?:\d+", "", str(exc)).strip()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = ("The ROS 2 stereo node: disparity (stereo_msgs/DisparityImage) and LRCR attention from "
                          "rectified stereo images. Configure it with ROS parameters: --ros-args --params-file "
                          "config/stereo_node.yaml -p model:=fast -r left/image_rect:=/cam/left/image_rect")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="exit after this many seconds (0: run until Ctrl-C / SIGTERM)")


def run(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from .fastdds_profile import apply_profile

    ros_args = list(getattr(args, "ros_args", []))
    profile = apply_profile()  # before the participant exists: it reads the profile once, when created
    try:
        rclpy.init(args=[NODE_NAME, *ros_args])
    except Exception as exc:  # noqa: BLE001 - rclpy's RCLError: a bad --ros-args block or params file
        raise InputError(f"bad ROS arguments ({' '.join(ros_args)}): {_rcl_message(exc)}") from None
    node = None
    try:
        from .stereo_node import StereoNode

        node = StereoNode()
        node.get_logger().info(f"transport: {profile.reason}")
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        deadline = time.monotonic() + args.duration if args.duration > 0 else None
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
