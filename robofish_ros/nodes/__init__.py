"""rclpy nodes: thin wrappers over robofish_ros.core and robofish_ros.control (see docs/graph.md)."""
