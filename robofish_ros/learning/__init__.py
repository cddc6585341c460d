"""Learning layer (torch): TD3, DDPG and PPO agents, the training driver and the Pendulum-v1 check.

Agents are written to policy files (safetensors + sidecar) that :mod:`robofish_ros.control`
loads without torch; this layer imports core, envs and control, never evaluation (training's
periodic validation is passed in by the caller, see :func:`robofish_ros.learning.train.train`).
"""
