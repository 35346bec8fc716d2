# The robust-mode twin of arena_one_to_one_5v5_goal_in_zone.yaml: the same arena, robots and starts, with the speed
# limits inside the controller (docs/RESULTS.md). Only what differs is written here.
base: arena_one_to_one_5v5_goal_in_zone.yaml
name: arena_robust_one_to_one_5v5_goal_in_zone
description: "Arena, robust mode: approach 1, 5 dogs v 5 sheep, goal at the zone's centre (paper: deadlock outside)"
mode: robust
robot: {max_speed: 0.5}   # |u| <= 0.5 m/s keeps both Khepera wheels under 0.8 m/s
