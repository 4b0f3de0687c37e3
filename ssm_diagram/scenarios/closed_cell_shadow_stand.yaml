# The closed cell (closed_cell.yaml) with a person who walks in at the north entrance, down
# between column B and the east wall, and stands in the wedge that column B hides from scanner
# A (scanner B sees nothing east of x = 2.5 m), at (2.9, -0.03). The tracker loses them as they
# step in; the hidden set holds the wedge from then on, so the wedge's nearest point is a
# virtual human, and the occlusion-aware SSM keeps the robot S away from it: the base circle
# never comes within the contact threshold of the person, whom the robot would otherwise pass
# at 0.4 m at the rail's end (x = 2.0 m).
name: closed_cell_shadow_stand
description: "Closed NIST cell; a person walks into column B's laser shadow and stands there"
duration: 12.0
interface:
  rail_min: -2.0
  rail_max: 2.0
  programmed_speed: 1.5
floor:
  vertices: [[-3.05, -1.25], [3.05, -1.25], [3.05, 4.5], [-3.05, 4.5]]
  edges: [entrance, wall, entrance, wall]
  blind_area_reason: "the wedges behind the rail columns, closed by the walls behind them"
people:
  - id: 1
    kind: walker
    start_time: 0.5
    waypoints: [[2.9, 4.6], [2.9, 1.0], [2.9, -0.03]]
    speeds: [1.2, 0.6]
    dwells: [0.0, 0.0]
    leg_spacing: 0.2
