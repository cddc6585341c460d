"""Gymnasium environments: ``RoboFish/TargetReaching-v0``, ``RoboFish/ObstacleAvoidance-v0``,
``RoboFish/StationKeeping-v0`` (registered on import), plus the batched ``RoboFishVectorEnv``.
"""

import gymnasium as gym

from .fish_env import (ObstacleAvoidanceEnv, RoboFishEnv, RoboFishVectorEnv, StationKeepingEnv,
                       TargetReachingEnv)

ENV_IDS = {
    "target": "RoboFish/TargetReaching-v0",
    "obstacle": "RoboFish/ObstacleAvoidance-v0",
    "station": "RoboFish/StationKeeping-v0",
}


def register_envs() -> None:
    for cls, env_id in ((TargetReachingEnv, ENV_IDS["target"]), (ObstacleAvoidanceEnv, ENV_IDS["obstacle"]),
                        (StationKeepingEnv, ENV_IDS["station"])):
        if env_id not in gym.registry:
            # the 30 s limit lives in the task itself (truncated at episode_time), so no TimeLimit wrapper
            gym.register(id=env_id, entry_point=f"{cls.__module__}:{cls.__name__}")


register_envs()

__all__ = ["ENV_IDS", "RoboFishEnv", "RoboFishVectorEnv", "TargetReachingEnv", "ObstacleAvoidanceEnv",
           "StationKeepingEnv", "register_envs"]
