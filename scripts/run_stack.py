#!/usr/bin/env python3
"""Run the protocol's episodes through the ROS 2 node graph (see --help); the README's main job."""

import os
import sys

from robofish_ros.apps.run_stack import main

if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # no finalisers: the supervisor's ROS participant is never torn down in-process (Fast DDS can deadlock
    # there: apps/stack.py, EventListener.close); every node, the bag and the outputs are done by now
    os._exit(code)
