#!/usr/bin/env python3
"""Run the protocol's episodes through the ROS 2 node graph (see --help); the README's main job."""

import sys

from robofish_ros.apps.run_stack import main

if __name__ == "__main__":
    sys.exit(main())
