"""The ROS wiring every node of the herding stack stands on, the dog side and the sim side alike.

The rclpy layer: ``qos`` (every topic's QoS), ``params`` and ``param_spec`` (parameter tables and
their declaration), ``subscriptions``, ``writers`` (who writes what), ``lean_executor`` and
``node_runtime`` (a node process from start to a clean end). Wire code without rclpy: ``topics``
(every topic's name), ``cdr`` (the stack's messages as bytes), ``frames`` (mocap poses into
frames) and ``process_env``. It imports nothing from herding_control or herding_sim.
"""
