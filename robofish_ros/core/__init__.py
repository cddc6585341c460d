"""ROS-free core: the batched fish model (dynamics, CPG, currents, obstacles, sensor) and tasks.

Nothing here imports rclpy; training, evaluation and the ROS nodes all call these functions.
"""
