# Fig. 1(b) of the paper: three dogs v three sheep, approach 1.
# The paper gives no coordinates. These were chosen (at the scale of the paper's arena) before any
# closed-loop test existed, so that without dogs the sheep walk into the zone on their way to the
# goal; tests/core/test_closed_loop.py checks that, and reports what the controllers then do.
name: paper_3v3
description: "Fig. 1(b): 3 dogs v 3 sheep, approach 1, goal beyond the zone "
controller: one_to_one
duration: 15.0
dt: 0.05
gains: {k_S: 0.5, k_G: 1.0, k_D: 0.1, R_S: 0.4}
barrier: {r: 0.1, p1: auto, p2: auto}
goal: [-1.5, 0.0]
zones:
  - {center: [0.0, 0.0], radius: 0.6}
sheep:
  - {name: sheep_0, position: [1.5, 0.6]}
  - {name: sheep_1, position: [1.6, 0.0]}
  - {name: sheep_2, position: [1.5, -0.6]}
dogs:
  - {name: dog_0, position: [1.2, 0.9], heading: 0.0}
  - {name: dog_1, position: [1.3, 0.3], heading: 0.0}
  - {name: dog_2, position: [1.2, -0.9], heading: 0.0}
robot: {kinematics: single_integrator, max_speed: null}
