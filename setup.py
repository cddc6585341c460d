"""ament_python package that also installs with pip (``pip install -e .[ros,learn,dev]``)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "robofish_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    # the shipped policies (builtin:NAME) and their training logs travel inside the package
    package_data={package_name: ["policies/*.pt", "policies/*.pt.json", "policies/logs/*.csv"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    python_requires=">=3.10",
    install_requires=[
        "numpy>=1.26",
        "scipy>=1.11",
        "numba>=0.60",
        "pyyaml>=6",
        "gymnasium>=1.0",
        "matplotlib>=3.7",
        "tqdm>=4.60",
    ],
    extras_require={
        # ROS 2 Jazzy from PyPI wheels; on a real Jazzy install these come from apt instead.
        "ros": [
            "ros-jazzy-rclpy[fastrtps]",
            "ros-jazzy-std-msgs",
            "ros-jazzy-geometry-msgs",
            "ros-jazzy-sensor-msgs",
            "ros-jazzy-nav-msgs",
            "ros-jazzy-visualization-msgs",
            "ros-jazzy-rosgraph-msgs",
            "rosbags>=0.10",
        ],
        # Pinned: the CPU wheel; an unpinned torch pulls a multi-GB CUDA build.
        "learn": ["torch==2.13.0"],
        "dev": ["pytest>=7", "stable-baselines3>=2.3"],  # SB3: the training-speed reference (bench train --sb3)
    },
    zip_safe=False,
    maintainer="robofish_ros developers",
    maintainer_email="robofish@example.com",
    description="Two-joint robotic fish, lamprey CPG, TD3 modulation: batched model, tasks, learning, ROS 2 nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "robofish = robofish_ros.cli:main",
        ],
    },
)
