"""The evaluation protocols live in the core (``robofish_ros.core.protocols``) so that the ROS
episode manager, which sits on the core and control layers only, draws the same scenarios."""

from ..core.protocols import PROTOCOLS, TASK_OF, Protocol, build

__all__ = ["PROTOCOLS", "TASK_OF", "Protocol", "build"]
