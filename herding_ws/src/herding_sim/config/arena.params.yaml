# Parameters for a real arena run, one file for every node:
#   ros2 run herding_control dog_node --ros-args --params-file arena.params.yaml \
#     -p scenario:=arena.yaml -p name:=dog_0
# The scenario file gives the shared problem (gains, zones, goal, bodies); these values override
# it per deployment. Each node reads the keys it declares and ignores the others.
/**:
  ros__parameters:
    # all nodes
    mocap_prefix: /vrpn_mocap   # vrpn_mocap: /vrpn_mocap/<tracker>/pose (vicon_receiver: see README)
    frame_sync: latest          # a mocap driver stamps each body itself: a frame is every body's latest pose
    # dog_node
    dual.round_timeout: 0.02    # s to wait for a neighbour's round of Algorithm 1 over Wi-Fi
    dual.K_max: 200             # rounds per control step at most
    # unicycle_bridge
    lookahead: 0.05             # m, near-identity map distance
    timeout: 0.3                # s without a setpoint before the robot is stopped
    max_wheel_speed: 0.4        # m/s of rim speed (the CMU lab ran its Kheperas at 0.4)
