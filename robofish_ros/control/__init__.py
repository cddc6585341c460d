"""Control layer: policies that act on a task's observations, without torch, rclpy or gymnasium.

    from robofish_ros.control import load_policy, default_policy_spec
    pol = load_policy("builtin:td3-target")        # or "pid", or a path to NAME.safetensors
    pol.reset(n); actions = pol.act(obs, info)     # (n, obs_dim) float32 -> (n, act_dim) float64 in [-1, 1]

Contents: the policy interface (:mod:`.policy`), the float32 numpy actor (``NetPolicy``), the
PID-CPG baseline (:mod:`.pid`), ``builtin:NAME`` resolution (:mod:`.loading`) and the policy file
format, safetensors + JSON sidecar (:mod:`.policy_file`). Training (torch) sits above, in
``robofish_ros.learning``; both evaluation and the ROS policy node load policies from here.
"""

from ..files.atomic import json_safe
from .loading import BUILTINS, POLICY_DIR, default_policy_spec, load_net, load_policy, resolve_path
from .pid import PIDCPGPolicy, PIDConfig, PIDPolicy
from .policy import NetPolicy, Policy
from .policy_file import PolicyFileError

__all__ = ["BUILTINS", "POLICY_DIR", "NetPolicy", "PIDCPGPolicy", "PIDConfig", "PIDPolicy", "Policy",
           "PolicyFileError", "default_policy_spec", "json_safe", "load_net", "load_policy", "resolve_path"]
