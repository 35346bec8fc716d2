# Fig. 5 (4v4Dcen): four dogs defend two zones from four sheep, approach 1, goal at the far left.
# Arena experiment of the paper, in an area the size of its 14 ft x 7 ft arena (4.27 m x 2.13 m,
# centred on the origin), with Khepera IV unicycles (near-identity map, wheel limit 0.8 m/s).
# The paper gives no coordinates. These were chosen before any result was seen, so that without
# dogs the sheep breach (tests/core/test_closed_loop.py checks that); what the controllers then do is
# reported, not tuned for.
name: arena_one_to_one_4v4_two_zones
description: "Arena: approach 1, 4 dogs v 4 sheep, two zones, goal at the far left"
controller: one_to_one
duration: 20.0
dt: 0.05
snapshots: [0, 6, 12, 20]   # the time stamps of the paper's figure
gains: {k_S: 0.5, k_G: 1.0, k_D: 0.1, R_S: 0.4}
barrier: {r: 0.1, p1: auto, p2: auto}
goal: [-2.0, 0.0]
zones:
  - {center: [-0.3, 0.5], radius: 0.4}
  - {center: [0.6, -0.45], radius: 0.4}
sheep:
  - {name: sheep_0, position: [1.7, 0.8]}
  - {name: sheep_1, position: [1.8, 0.3]}
  - {name: sheep_2, position: [1.8, -0.2]}
  - {name: sheep_3, position: [1.7, -0.7]}
dogs:
  - {name: dog_0, position: [1.35, 0.75], heading: 3.1416}
  - {name: dog_1, position: [1.45, 0.25], heading: 3.1416}
  - {name: dog_2, position: [1.45, -0.25], heading: 3.1416}
  - {name: dog_3, position: [1.35, -0.75], heading: 3.1416}
robot: {kinematics: unicycle, max_speed: null, lookahead: 0.05, sheep_max_speed: 0.15}   # sheep robots at 0.15 m/s
