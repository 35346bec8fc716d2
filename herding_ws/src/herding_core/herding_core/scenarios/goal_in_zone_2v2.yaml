# Adversarial sheep: their goal is the centre of the zone. Two dogs v two sheep; run with each controller in the tests.
# The paper gives no coordinates. These were chosen (at the scale of the paper's arena) before any
# closed-loop test existed, so that without dogs the sheep walk into the zone on their way to the
# goal; tests/core/test_closed_loop.py checks that, and reports what the controllers then do.
name: goal_in_zone_2v2
description: "2 dogs v 2 sheep whose goal is the zone's centre, centralized QP"
controller: centralized
duration: 15.0
dt: 0.05
gains: {k_S: 0.5, k_G: 1.0, k_D: 0.1, R_S: 0.4}
barrier: {r: 0.1, p1: auto, p2: auto}
goal: [0.0, 0.0]
zones:
  - {center: [0.0, 0.0], radius: 0.6}
sheep:
  - {name: sheep_0, position: [1.5, 0.3]}
  - {name: sheep_1, position: [1.6, -0.4]}
dogs:
  - {name: dog_0, position: [1.2, 0.8], heading: 0.0}
  - {name: dog_1, position: [1.3, -0.9], heading: 0.0}
robot: {kinematics: single_integrator, max_speed: null}
