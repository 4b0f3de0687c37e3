# Regression (static §9 mode, S = 2.15 m): a person walks along the rail axis into the
# robot's path, stands in it for 15 s and walks out again.
name: standing_in_path_static
description: "Regression: a person stands in the robot's path for 15 s (static, 0.5 m/s)"
duration: 26.0
people:
  - id: 1
    kind: walker
    start_time: 2.0
    waypoints: [[5.0, 0.8], [1.6, 0.8], [5.0, 0.8]]
    speeds: [1.0, 1.0]
    dwells: [15.0, 0.0]
