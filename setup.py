"""ament_python package that also installs with pip (``pip install -e .[ros,learn,dev]``)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "robofish_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    # the shipped policies (builtin:NAME) and their training logs travel inside the package
    package_data={package_name: ["policies/*.safetensors", "policies/*.safetensors.json", "policies/logs/*.csv"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.json")),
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
        # policy weights: no pickle, a file can carry no code
        "safetensors>=0.4",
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
            "ros-jazzy-trajectory-msgs",
            "ros-jazzy-diagnostic-msgs",
            "ros-jazzy-std-srvs",
            "rosbags>=0.10",
            # crash-safe bag writing (chunks survive SIGKILL) and an independent reader for tests
            "mcap>=1.1",
            "mcap-ros2-support>=0.5",
            "psutil>=5.9",
            # the live view (--foxglove): the Foxglove WebSocket server, as foxglove_bridge serves ROS 2 topics
            "foxglove-sdk>=0.30",
        ],
        # Pinned: the CPU wheel; an unpinned torch pulls a multi-GB CUDA build.
        "learn": ["torch==2.13.0"],
        # robofish sweep --backend ray (sweeps beyond one machine); the local backend needs nothing more
        "ray": ["ray>=2.9"],
        "dev": ["pytest>=7", "pytest-timeout>=2.2", "pytest-xdist>=3.5", "stable-baselines3>=2.3", "import-linter>=2.0", "ruff>=0.5",
                "mutmut>=2.4,<3", "hypothesis>=6",
                # a Foxglove WebSocket client: the live view's tests and bench graph --foxglove
                "websockets>=12"],  # SB3: the training-speed reference (bench train --sb3)
    },
    zip_safe=False,
    maintainer="robofish_ros developers",
    maintainer_email="robofish@example.com",
    description="Two-joint robotic fish, lamprey CPG, TD3 modulation: batched model, tasks, learning, ROS 2 nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "robofish = robofish_ros.cli:main",
            # the node graph: one process per node (ros2 run robofish_ros NAME)
            "fish_dynamics = robofish_ros.nodes.fish_dynamics:main",
            "cpg = robofish_ros.nodes.cpg:main",
            "range_sensor = robofish_ros.nodes.range_sensor:main",
            "current_source = robofish_ros.nodes.current_source:main",
            "policy = robofish_ros.nodes.policy:main",
            "episode_manager = robofish_ros.nodes.episode_manager:main",
            "recorder = robofish_ros.nodes.recorder:main",
            "foxglove_bridge = robofish_ros.nodes.foxglove_bridge:main",
            # plant in the loop: the graph's side of a real fish, and the project's model standing in for one
            "plant_interface = robofish_ros.nodes.plant_interface:main",
            "fish_plant = robofish_ros.nodes.fish_plant:main",
            # ros2cli stand-in where the real one is not installed (it defers to ros2cli when present)
            "ros2 = robofish_ros.ros2cli.main:main",
        ],
    },
)
