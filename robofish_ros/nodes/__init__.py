"""rclpy nodes: thin wrappers over robofish_ros.core and robofish_ros.control (see docs/graph.md).

The one list of the graph's nodes: the supervisor (apps/stack.py), the episode manager's
``nodes`` default, setup.py's entry points and config/graph.yaml are checked against it
(test/test_config_cli.py).
"""

# every node of one fish that steps the model and acknowledges each episode start
STEPPING_NODES = ("fish_dynamics", "cpg", "current_source", "range_sensor", "policy")
# plant in the loop (run_stack.py --plant external, docs/hardware.md): the hardware side of a fish the
# graph does not simulate takes fish_dynamics' place; the fish itself is outside the graph
PLANT_NODES = {"sim": "fish_dynamics", "external": "plant_interface"}
# the graph: one recorder and one episode manager, the stepping nodes of each fish
GRAPH_NODES = ("recorder", *STEPPING_NODES, PLANT_NODES["external"], "episode_manager")
# outside the graph: the project's model behind a real fish's topics (robofish bench plant)
STAND_IN_NODES = ("fish_plant",)


def stepping_nodes(plant: str = "sim") -> tuple[str, ...]:
    """The stepping nodes of one fish whose plant is ``plant`` (a key of PLANT_NODES)."""
    return tuple(PLANT_NODES[plant] if n == PLANT_NODES["sim"] else n for n in STEPPING_NODES)
# beside the graph on request: the live view (run_stack.py --foxglove)
VIEWER_NODES = ("foxglove_bridge",)
# the nodes that only take from the loop, never pace it: they run until asked to stop and never end a run;
# in a composed stack each may run in a process of its own (run_stack.py --composed --apart NODE)
LISTENER_NODES = ("recorder", *VIEWER_NODES)

# wall seconds a finished node waits for its readers' acknowledgements: longer than Fast DDS's
# heartbeat period (3 s), after which a dropped sample is resent (common.GraphNode.wait_until_acknowledged);
# the supervisor (apps/stack.py) gives the nodes that long to leave after the run
ACK_WAIT_S = 5.0

# the line a composed process (nodes/composed.py, every node in one process) ends with when a node fails:
# ``composed: node KEY ...``; the supervisor (apps/stack.py) reads the node's name from it
COMPOSED_FAILURE_PREFIX = "composed: node "
