# The robust-mode twin of arena_one_to_one_4v4_two_zones.yaml: the same arena, robots and starts, with the speed
# limits inside the controller (docs/RESULTS.md). Only what differs is written here.
base: arena_one_to_one_4v4_two_zones.yaml
name: arena_robust_one_to_one_4v4_two_zones
description: "Arena, robust mode: approach 1, 4 dogs v 4 sheep, two zones, goal at the far left"
mode: robust
robot: {max_speed: 0.5}   # |u| <= 0.5 m/s keeps both Khepera wheels under 0.8 m/s
