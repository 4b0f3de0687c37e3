# Regression, the resume case in static mode: the robot at 2.0 m/s (static K_R = 2.0 m/s) on
# a 4 m rail, a person walks head-on toward it and stands 15 s.
name: head_on_resume_static
description: "Regression: head-on approach, then standing, robot at 2.0 m/s (static)"
duration: 25.0
ssm:
  robot_speed: 2.0
interface: {programmed_speed: 2.0, rail_min: -2.0, rail_max: 2.0, start_position: -2.0}
tracker: !LaserTracker
  tracker: {monitored_region: [-6.0, 6.0, -4.0, 4.5], protected_region: [-5.5, 5.5, -3.0, 4.0]}
people:
  - id: 1
    kind: walker
    start_time: 0.3
    waypoints: [[4.5, 0.8], [2.6, 0.8], [4.5, 0.8]]
    speeds: [1.0, 1.0]
    dwells: [15.0, 0.0]
