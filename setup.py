"""ament_python package onejoc_ros: the pure-Python core, the rclpy nodes and the simulated plant."""
from glob import glob

from setuptools import find_packages, setup

package_name = "onejoc_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=["onejoc_ros", "onejoc_ros.*", "sim_bridge", "sim_bridge.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/config/parts", glob("config/parts/*.yaml")),
        ("share/" + package_name + "/config/recipes", glob("config/recipes/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="onejoc_ros maintainers",
    maintainer_email="maintainers@onejoc-ros.org",
    description="1JOC parts feeding: mechanics, planners, vision, nodes and a simulated plant.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            # command-line tools
            "onejoc-plan = onejoc_ros.cli:main",
            "onejoc-stack = onejoc_ros.stack.runner:main",
            "onejoc-feed = onejoc_ros.stack.feed:main",
            "onejoc-calibrate = onejoc_ros.calibrate_cli:main",
            "onejoc-campaign = onejoc_ros.execution.campaign:main",
            "onejoc-hw = onejoc_ros.hw_check:main",
            "onejoc-part = onejoc_ros.cad.cli:main",
            "onejoc-ros = onejoc_ros.introspect.cli:main",
            # nodes, started the `ros2 run onejoc_ros <executable>` way
            "vision_node = onejoc_ros.nodes.vision_node:main",
            "planner_node = onejoc_ros.nodes.planner_node:main",
            "executor_node = onejoc_ros.nodes.executor_node:main",
            "fence_driver_node = onejoc_ros.nodes.fence_driver_node:main",
            "recorder_node = onejoc_ros.nodes.recorder_node:main",
            "viz_node = onejoc_ros.nodes.viz_node:main",
            "foxglove_bridge_node = onejoc_ros.nodes.foxglove_bridge_node:main",
            # the simulated plant, its own process
            "sim_bridge = sim_bridge.bridge:main",
        ],
    },
)
