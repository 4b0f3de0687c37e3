# Regression, the resume case (dynamic mode): the robot cruises at 2.0 m/s on a 4 m rail, a
# person walks head-on toward it and stands 15 s. After the first stop the robot, at rest,
# must not resume toward the standing person unless the separation holds at the speed it can
# reach within T_R + T_B (about 1.6 m/s from rest at 2 m/s²), and every RESUME carries the
# 2.0 m/s cap that the robot interface enforces.
name: head_on_resume_2p0
description: "Regression: head-on approach, then standing, robot cruising at 2.0 m/s (dynamic)"
duration: 25.0
ssm:
  robot_margin_in_separation: false  # the §9 arithmetic, C = C_H
  mode: dynamic
  robot_speed: 0.5
  brake_speed: programmed
  max_robot_speed: 2.0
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
