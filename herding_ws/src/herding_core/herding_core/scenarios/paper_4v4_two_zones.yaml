# Fig. 1(c) of the paper: four dogs defend two zones from four sheep, approach 1 (compositionality).
# The paper gives no coordinates. These were chosen (at the scale of the paper's arena) before any
# closed-loop test existed, so that without dogs the sheep walk into the zone on their way to the
# goal; tests/core/test_closed_loop.py checks that, and reports what the controllers then do.
name: paper_4v4_two_zones
description: "Fig. 1(c): 4 dogs v 4 sheep, two zones, approach 1"
controller: one_to_one
duration: 15.0
dt: 0.05
gains: {k_S: 0.5, k_G: 1.0, k_D: 0.1, R_S: 0.4}
barrier: {r: 0.1, p1: auto, p2: auto}
goal: [-2.5, 0.0]
zones:
  - {center: [0.0, 1.0], radius: 0.6}
  - {center: [0.0, -1.0], radius: 0.6}
sheep:
  - {name: sheep_0, position: [1.5, 1.3]}
  - {name: sheep_1, position: [1.6, 0.9]}
  - {name: sheep_2, position: [1.6, -0.9]}
  - {name: sheep_3, position: [1.5, -1.3]}
dogs:
  - {name: dog_0, position: [1.2, 1.6], heading: 0.0}
  - {name: dog_1, position: [1.3, 0.6], heading: 0.0}
  - {name: dog_2, position: [1.3, -0.6], heading: 0.0}
  - {name: dog_3, position: [1.2, -1.6], heading: 0.0}
robot: {kinematics: single_integrator, max_speed: null}
