import os
import signal

import numpy as np
import pytest

# Nodes started by tests talk only on localhost, on a DDS domain of this session's own.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
if not os.environ.get("ROS_DOMAIN_ID"):  # claimed: a suite running beside this one never gets it (graph_domains)
    from graph_domains import fresh_domain

    os.environ["ROS_DOMAIN_ID"] = fresh_domain()
# The `ros2` stand-in's discovery patience: a loaded CI machine was seen to need over 3 s.
os.environ.setdefault("ROBOFISH_ROS2CLI_PATIENCE", "20")
# A suite started in the background of a non-interactive shell (`bash scripts/test.sh &`, nohup)
# inherits SIGINT *ignored* (POSIX does that to asynchronous commands), and so would every process
# it starts: the Ctrl-C tests (in process and of commands and nodes) would see no Ctrl-C at all.
# The commands rightly keep an inherited SIG_IGN; the tests need Ctrl-C delivered.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


# The modules whose tests start ROS nodes or talk DDS. `bash scripts/test.sh` runs the suite on two
# pytest-xdist workers with --dist loadgroup: those that run node graphs form one group, so they run
# one after another on one worker (one node graph at a time, as on a person's machine); those that
# start one or two nodes and never a graph (a recorder or `ros2 bag play` and a listener, the CDR
# readers' live check) form a second group, which the other worker takes between the CPU-bound rest (training, evaluation, the
# model's checks, a module at a time): the graph group alone was the last 7 minutes of the suite.
GRAPH_MODULES = {"test_graph", "test_graph_faults", "test_interop", "test_docs_commands", "test_foxglove",
                 "test_ros2cli", "test_links", "test_goals", "test_plant", "test_composed"}
BAG_MODULES = {"test_recorder", "test_rosbag2_compat", "test_bag_damage", "test_wire"}
ROS_MODULES = GRAPH_MODULES | BAG_MODULES


def pytest_collection_modifyitems(config, items):
    for item in items:  # every other module is a group of its own: its module fixtures are built once
        module = item.module.__name__.rpartition(".")[2]
        group = "ros" if module in GRAPH_MODULES else "ros-bags" if module in BAG_MODULES else module
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="session", autouse=True)
def warm_numba_cache():
    """Every kernel of the graph compiled (or loaded) once, here: a test that starts nodes then finds a
    warm cache whatever ran before it (CI starts from a fresh clone, with no cache at all). Each xdist
    worker loads them; scripts/test.sh compiles them once before the workers start, so the two do not
    compile the same kernels side by side."""
    from robofish_ros.control.warm import graph_kernels

    graph_kernels()
    if os.environ.get("PYTEST_XDIST_WORKER"):  # two workers on two cores: one torch thread each
        import torch

        torch.set_num_threads(1)


@pytest.fixture(scope="session")
def model():
    from robofish_ros.core.sim import FishModel

    return FishModel.from_config()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
