"""robofish_ros: a two-joint robotic fish driven by a lamprey CPG and modulated by deep RL.

Layers: ``robofish_ros.core`` (ROS-free, batched model and tasks), ``robofish_ros.envs``
(Gymnasium environments over the core), the learning and node layers on top.
"""

__version__ = "0.1.0"
