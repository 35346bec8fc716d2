"""The dog side of the herding stack: the dog's controller and the unicycle bridge as rclpy nodes.

``dog_node``, ``unicycle_bridge`` and ``compose`` are the nodes, ``dog_params`` their parameters;
``multiplier_exchange`` moves approach 2's multipliers over /herding/dual, and ``step``,
``nominals`` and ``herd_start`` are a dog's per-frame bookkeeping. The ROS wiring they stand on is
herding_ros's; the mathematics is herding_core's.
"""
