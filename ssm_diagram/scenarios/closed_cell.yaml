# The NIST cell with the rail columns' laser shadows closed (docs/occluded_space.md): a wall
# 0.4 m behind each column (the floor's east and west edges at x = +-3.05 m), the entrances on
# the north and south edges, which the scanners watch. Each column still hides a wedge from
# scanner A or B between its back and the wall, but nobody can reach it unseen: the hidden set
# never enters it, so it costs nothing. Nobody in the cell: the robot serves the whole rail,
# +-2 m at 1.5 m/s (S = 2.86 m), with the laser tracker's occlusion-aware SSM.
name: closed_cell
description: "NIST cell with walls behind the columns, nobody in it, rail +-2 m at 1.5 m/s"
duration: 12.0
interface:
  rail_min: -2.0
  rail_max: 2.0
  programmed_speed: 1.5
floor:
  vertices: [[-3.05, -1.25], [3.05, -1.25], [3.05, 4.5], [-3.05, 4.5]]
  edges: [entrance, wall, entrance, wall]
  blind_area_reason: "the wedges behind the rail columns, closed by the walls behind them"
people: []
