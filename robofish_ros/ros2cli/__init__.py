"""A `ros2` command stand-in for pip-installed ROS 2 (no ros2cli): see docs/ros2cli.md."""
