# The robust-mode twin of arena_centralized_2v4.yaml: the same arena, robots and starts, with the speed
# limits inside the controller (docs/RESULTS.md). Only what differs is written here.
base: arena_centralized_2v4.yaml
name: arena_robust_centralized_2v4
description: "Arena, robust mode: centralized, 2 dogs v 4 sheep, goal beyond the zone"
mode: robust
robot: {max_speed: 0.5}   # |u| <= 0.5 m/s keeps both Khepera wheels under 0.8 m/s
