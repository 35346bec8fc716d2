"""Dog controllers for non-cooperative herding.

The modules other than the ``*_node``/``*_bridge`` ones are the ROS-free core: plain numpy
(and proxsuite), importable and testable without rclpy or DDS.
"""
