# Underactuated: two dogs v four sheep, centralized QP, goal beyond the zone (no feasibility guarantee: the paper's own caveat).
# The paper gives no coordinates. These were chosen (at the scale of the paper's arena) before any
# closed-loop test existed, so that without dogs the sheep walk into the zone on their way to the
# goal; tests/core/test_closed_loop.py checks that, and reports what the controllers then do.
name: underactuated_2v4
description: "2 dogs v 4 sheep, centralized QP, goal beyond the zone (expected to breach)"
controller: centralized
duration: 15.0
dt: 0.05
gains: {k_S: 0.5, k_G: 1.0, k_D: 0.1, R_S: 0.4}
barrier: {r: 0.1, p1: auto, p2: auto}
goal: [-1.5, 0.0]
zones:
  - {center: [0.0, 0.0], radius: 0.6}
sheep:
  - {name: sheep_0, position: [1.5, 0.6]}
  - {name: sheep_1, position: [1.7, 0.1]}
  - {name: sheep_2, position: [1.6, -0.4]}
  - {name: sheep_3, position: [1.4, -0.9]}
dogs:
  - {name: dog_0, position: [1.2, 0.9], heading: 0.0}
  - {name: dog_1, position: [1.2, -1.1], heading: 0.0}
robot: {kinematics: single_integrator, max_speed: null}
