"""rclpy nodes: thin wrappers over robofish_ros.core and robofish_ros.control (see docs/graph.md).

The one list of the graph's nodes: the supervisor (apps/stack.py), the episode manager's
``nodes`` default, setup.py's entry points and config/graph.yaml are checked against it
(test/test_config_cli.py).
"""

# every node of one fish that steps the model and acknowledges each episode start
STEPPING_NODES = ("fish_dynamics", "cpg", "current_source", "range_sensor", "policy")
# the graph: one recorder and one episode manager, the stepping nodes of each fish
GRAPH_NODES = ("recorder", *STEPPING_NODES, "episode_manager")
# beside the graph on request: the live view (run_stack.py --foxglove)
VIEWER_NODES = ("foxglove_bridge",)

# wall seconds a finished node waits for its readers' acknowledgements: longer than Fast DDS's
# heartbeat period (3 s), after which a dropped sample is resent (common.GraphNode.wait_until_acknowledged);
# the supervisor (apps/stack.py) gives the nodes that long to leave after the run
ACK_WAIT_S = 5.0
