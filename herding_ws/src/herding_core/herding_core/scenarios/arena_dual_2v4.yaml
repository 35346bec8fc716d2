# Fig. 8 (2v4Dist): two dogs v four sheep, approach 2 (Algorithm 1), the case of Fig. 3 with the distributed algorithm.
# Arena experiment of the paper, in an area the size of its 14 ft x 7 ft arena (4.27 m x 2.13 m,
# centred on the origin), with Khepera IV unicycles (near-identity map, wheel limit 0.8 m/s).
# The paper gives no coordinates. These were chosen before any result was seen, so that without
# dogs the sheep breach (tests/core/test_closed_loop.py checks that); what the controllers then do is
# reported, not tuned for.
name: arena_dual_2v4
description: "Arena: approach 2, 2 dogs v 4 sheep, goal beyond the zone"
controller: dual_subgradient
duration: 30.0
dt: 0.05
snapshots: [0, 4, 15, 30]   # the time stamps of the paper's figure
gains: {k_S: 0.5, k_G: 1.0, k_D: 0.1, R_S: 0.4}
barrier: {r: 0.1, p1: auto, p2: auto}
goal: [-1.9, 0.0]
zones:
  - {center: [0.0, 0.0], radius: 0.6}
sheep:
  - {name: sheep_0, position: [1.4, 0.7]}
  - {name: sheep_1, position: [1.6, 0.25]}
  - {name: sheep_2, position: [1.6, -0.25]}
  - {name: sheep_3, position: [1.4, -0.7]}
dogs:
  - {name: dog_0, position: [1.0, 0.45], heading: 3.1416}
  - {name: dog_1, position: [1.0, -0.45], heading: 3.1416}
robot: {kinematics: unicycle, max_speed: null, lookahead: 0.05, sheep_max_speed: 0.15}   # sheep robots at 0.15 m/s
