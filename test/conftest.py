import os
import random

import numpy as np
import pytest

# Nodes started by tests talk only on localhost, on a DDS domain of this session's own.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))
# The `ros2` stand-in's discovery patience: a loaded CI machine was seen to need over 3 s.
os.environ.setdefault("ROBOFISH_ROS2CLI_PATIENCE", "20")


@pytest.fixture(scope="session")
def model():
    from robofish_ros.core.sim import FishModel

    return FishModel.from_config()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
