"""robofish_ros: a two-joint robotic fish driven by a lamprey CPG and modulated by deep RL.

Layers, lowest first (each imports only those below it; ``.importlinter`` holds the contracts):
``files`` (atomic writes, strict JSON, run-folder locking) -> ``core`` (ROS-free, batched model and tasks) -> ``envs`` (Gymnasium environments over the core)
-> ``control`` (policies without torch: the numpy actor, the PID, the policy file format) ->
``learning`` (torch agents, training) | ``evaluation`` (protocols, runner, statistics) -> ``bag``
-> ``nodes`` (the ROS 2 node graph) | ``ros2cli`` -> ``apps`` (the commands) -> ``cli``
(argument parsing).
"""

__version__ = "0.1.0"
