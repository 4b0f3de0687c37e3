# Regression (dynamic mode, robot at 2.0 m/s): a person walks along the rail axis into the
# robot's path, stands in it for 15 s and walks out again. The robot must come to rest
# outside the contact threshold C_H + C_R and must not resume toward the standing person:
# S is at least the contact floor, C_H + C_R + the robot's stopping distance, and the
# reachable set of the person charges them for starting toward the robot.
name: standing_in_path_2p0
description: "Regression: a person stands in the robot's path for 15 s (dynamic, 2.0 m/s)"
duration: 26.0
ssm:
  robot_margin_in_separation: false  # the §9 arithmetic, C = C_H
  mode: dynamic
  robot_speed: 0.5
  brake_speed: programmed
  max_robot_speed: 2.0
interface:
  programmed_speed: 2.0
tracker: !LaserTracker
  tracker: {monitored_region: [-4.5, 4.5, -4.0, 4.5], protected_region: [-4.0, 4.0, -3.0, 4.0]}
people:
  - id: 1
    kind: walker
    start_time: 2.0
    waypoints: [[5.0, 0.8], [1.6, 0.8], [5.0, 0.8]]
    speeds: [1.0, 1.0]
    dwells: [15.0, 0.0]
