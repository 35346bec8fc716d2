# The robust-mode twin of arena_centralized_3v5.yaml: the same arena, robots and starts, with the speed
# limits inside the controller (docs/RESULTS.md). Only what differs is written here.
base: arena_centralized_3v5.yaml
name: arena_robust_centralized_3v5
description: "Arena, robust mode: centralized, 3 dogs v 5 sheep, goal beyond the zone"
mode: robust
robot: {max_speed: 0.5}   # |u| <= 0.5 m/s keeps both Khepera wheels under 0.8 m/s
