"""``python -m lrcr_ros <command>``: one entry point; each command is also a console script of the same name."""
from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable

# command -> (module, one-line help); modules expose add_arguments(parser) and run(args) -> int
COMMANDS: dict[str, tuple[str, str]] = {
    "predict": ("lrcr_ros.commands.predict", "disparity of one stereo pair (PFM / NPY / KITTI PNG)"),
    "benchmark": ("lrcr_ros.bench.benchmark", "latency and peak memory of each preset against StereoSGBM"),
    "evaluate": ("lrcr_ros.eval.evaluate", "the paper's Table 1 (variants x steps) with metrics and figures"),
    "train": ("lrcr_ros.train.train", "train the cost network or the LRCR (stage 1 / stage 2) from a YAML config"),
    "demo": ("lrcr_ros.commands.demo", "the sample bag through the live node: report and figures"),
    "stereo_node": ("lrcr_ros.ros.node", "the ROS 2 stereo node"),
    "make_bag": ("lrcr_ros.bag.make_bag", "build a rosbag2 from a dataset, image pairs, the sample or the generator"),
    "bag_eval": ("lrcr_ros.bag.bag_eval", "offline evaluation of a bag through the pipeline (no DDS)"),
    "bag_replay": ("lrcr_ros.bag.bag_replay", "play a bag into a live stereo_node over DDS and evaluate its output"),
}


def _load(command: str):
    module_name, _ = COMMANDS[command]
    return importlib.import_module(module_name)


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """Split ``argv`` into the command's own arguments and its ROS arguments.

    As rcl does: each ``--ros-args`` opens a block that runs to a lone ``--`` or the end. The ROS part keeps its
    ``--ros-args`` markers, ready for ``rclpy.init(args=[program, *ros_args])``.
    """
    own: list[str] = []
    ros: list[str] = []
    in_ros = False
    for arg in argv:
        if arg == "--ros-args":
            in_ros = True
            ros.append(arg)
        elif in_ros and arg == "--":
            in_ros = False
        elif in_ros:
            ros.append(arg)
        else:
            own.append(arg)
    return own, ros


def run_command(command: str, argv: list[str] | None = None) -> int:
    """Parse ``argv`` for one command and run it; bad input becomes one line on stderr and exit code 2."""
    from .errors import InputError
    from .runtime import configure_allocator

    module = _load(command)
    parser = argparse.ArgumentParser(prog=f"lrcr_ros {command}", description=COMMANDS[command][1])
    module.add_arguments(parser)
    own_argv, ros_argv = split_ros_args(list(sys.argv[1:] if argv is None else argv))
    args = parser.parse_args(own_argv)
    args.ros_args = ros_argv  # `--ros-args ...` blocks (ros2 run / ros2 launch), for rclpy.init
    try:
        configure_allocator()
        return int(module.run(args) or 0)
    except InputError as exc:
        print(f"lrcr_ros {command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lrcr_ros {command}: interrupted", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m lrcr_ros <command> [options]\n\ncommands:")
        for name, (_, help_text) in COMMANDS.items():
            print(f"  {name:<12} {help_text}")
        print("\n'python -m lrcr_ros <command> --help' lists a command's options.")
        return 0 if argv else 2
    if argv[0] not in COMMANDS:
        print(f"lrcr_ros: unknown command {argv[0]!r}; one of: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    return run_command(argv[0], argv[1:])


def entry_point(command: str) -> Callable[[], None]:
    """A console-script ``main`` for one command (``ros2 run lrcr_ros <command>``)."""

    def _main() -> None:
        sys.exit(run_command(command, sys.argv[1:]))

    return _main


predict_main = entry_point("predict")
benchmark_main = entry_point("benchmark")
evaluate_main = entry_point("evaluate")
train_main = entry_point("train")
demo_main = entry_point("demo")
stereo_node_main = entry_point("stereo_node")
make_bag_main = entry_point("make_bag")
bag_eval_main = entry_point("bag_eval")
bag_replay_main = entry_point("bag_replay")
