"""The dog side of the herding stack: rclpy nodes and their wire code.

``dog_node``, ``unicycle_bridge`` and ``compose`` are the nodes; ``params`` and ``param_table``
declare their parameters, ``qos``, ``topics``, ``wiring`` and ``lifecycle`` are the rclpy layer,
and ``cdr``, ``frames`` and ``process`` are wire code without rclpy. The mathematics is
herding_core's.
"""
