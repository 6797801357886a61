"""ament_python set-up of lrcr_ros: the Python package, its config, launch files and one executable a command."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "lrcr_ros"

# each command of `python -m lrcr_ros` is also an executable under lib/lrcr_ros (ros2 run lrcr_ros <command>)
COMMANDS = ["predict", "benchmark", "evaluate", "train", "demo", "stereo_node", "make_bag", "bag_eval", "bag_replay"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["weights/*.pt", "weights/*.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/presets", glob("config/presets/*.yaml")),
        (f"share/{PACKAGE}/config/dds", glob("config/dds/*.xml")),
        (f"share/{PACKAGE}/config/train", glob("config/train/*.yaml")),
        (f"share/{PACKAGE}/config/examples", glob("config/examples/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="lrcr_ros maintainers",
    maintainer_email="lrcr-ros@example.com",
    description="LRCR learned stereo depth for ROS 2: node, rosbag evaluation, training, benchmarks",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{c} = {PACKAGE}.cli:{c}_main" for c in COMMANDS]},
)
