# Fig. 6 (5v5Dcen): five dogs v five sheep whose goal is the zone's centre, approach 1 (the paper reports a deadlock with the sheep stopped outside).
# Arena experiment of the paper, in an area the size of its 14 ft x 7 ft arena (4.27 m x 2.13 m,
# centred on the origin), with Khepera IV unicycles (near-identity map, wheel limit 0.8 m/s).
# The paper gives no coordinates. These were chosen before any result was seen, so that without
# dogs the sheep breach (tests/core/test_closed_loop.py checks that); what the controllers then do is
# reported, not tuned for.
name: arena_one_to_one_5v5_goal_in_zone
description: "Arena: approach 1, 5 dogs v 5 sheep, goal at the zone's centre (paper: deadlock outside)"
controller: one_to_one
duration: 40.0
dt: 0.05
snapshots: [0, 12, 25, 40]   # the time stamps of the paper's figure
gains: {k_S: 0.5, k_G: 1.0, k_D: 0.1, R_S: 0.4}
barrier: {r: 0.1, p1: auto, p2: auto}
goal: [0.0, 0.0]
zones:
  - {center: [0.0, 0.0], radius: 0.6}
sheep:
  - {name: sheep_0, position: [1.5, 0.8]}
  - {name: sheep_1, position: [1.7, 0.4]}
  - {name: sheep_2, position: [1.8, 0.0]}
  - {name: sheep_3, position: [1.7, -0.4]}
  - {name: sheep_4, position: [1.5, -0.8]}
dogs:
  - {name: dog_0, position: [1.15, 0.6], heading: 3.1416}
  - {name: dog_1, position: [1.3, 0.3], heading: 3.1416}
  - {name: dog_2, position: [1.4, 0.0], heading: 3.1416}
  - {name: dog_3, position: [1.3, -0.3], heading: 3.1416}
  - {name: dog_4, position: [1.15, -0.6], heading: 3.1416}
robot: {kinematics: unicycle, max_speed: null, lookahead: 0.05, sheep_max_speed: 0.15}   # sheep robots at 0.15 m/s
