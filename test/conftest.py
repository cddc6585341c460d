import os
import random
import signal

import numpy as np
import pytest

# Nodes started by tests talk only on localhost, on a DDS domain of this session's own.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))
# The `ros2` stand-in's discovery patience: a loaded CI machine was seen to need over 3 s.
os.environ.setdefault("ROBOFISH_ROS2CLI_PATIENCE", "20")
# A suite started in the background of a non-interactive shell (`bash scripts/test.sh &`, nohup)
# inherits SIGINT *ignored* (POSIX does that to asynchronous commands), and so would every process
# it starts: the Ctrl-C tests (in process and of commands and nodes) would see no Ctrl-C at all.
# The commands rightly keep an inherited SIG_IGN; the tests need Ctrl-C delivered.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session", autouse=True)
def warm_numba_cache():
    """Every kernel of the graph compiled (or loaded) once, here: a test that starts nodes then finds a
    warm cache whatever ran before it (CI starts from a fresh clone, with no cache at all)."""
    from robofish_ros.control.warm import graph_kernels

    graph_kernels()


@pytest.fixture(scope="session")
def model():
    from robofish_ros.core.sim import FishModel

    return FishModel.from_config()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
