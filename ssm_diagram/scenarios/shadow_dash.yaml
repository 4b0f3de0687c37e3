# The open NIST cell (every floor edge an entrance): a person comes in at the east edge along
# column B's laser shadow, unseen, waits in the wedge at (2.9, -0.03), and then dashes out
# toward the robot at 2.0 m/s (4 m/s^2). The rail runs +-2 m at 2.0 m/s (S = 3.49 m). The wedge
# reaches the floor's edge, so the hidden set always holds it: its nearest point is a virtual
# human, and the robot is kept S away from it before the dash begins; once the person is seen,
# the robot is stopped before they reach the contact threshold.
name: shadow_dash
description: "Open NIST cell; a person hidden in column B's shadow dashes out at 2 m/s"
duration: 12.0
interface:
  rail_min: -2.0
  rail_max: 2.0
  programmed_speed: 2.0
floor:
  blind_area_reason: "the open cell's wedges behind the rail columns: the scenario's subject"
people:
  - id: 1
    kind: walker
    start_time: 0.5
    waypoints: [[4.8, -0.17], [2.9, -0.03], [1.0, 0.9]]
    speeds: [1.0, 2.0]
    dwells: [5.0, 0.0]
    acceleration: 4.0
    leg_spacing: 0.2
