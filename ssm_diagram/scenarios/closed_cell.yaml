# The NIST cell with the rail columns' laser shadows closed (the scenarios' default floor,
# docs/occluded_space.md): the strip behind each column walled off from 0.4 m behind it
# (x = +-3.05 m) for |y| <= 0.5 m, every other edge an entrance. Each column still hides a wedge from
# scanner A or B between its back and the wall, but nobody can reach it unseen: the hidden set
# never enters it, so it costs nothing. Nobody comes within reach (a mannequin stands at
# (0, 4.3), beyond S of the robot): the robot serves the whole rail, +-2 m at 1.5 m/s
# (S = 2.86 m), with the laser tracker's occlusion-aware SSM.
name: closed_cell
description: "NIST cell with walls behind the columns, nobody within reach, rail +-2 m at 1.5 m/s"
duration: 16.0
ssm:
  robot_speed: 1.5  # static K_R: the programmed speed
interface:
  rail_min: -2.0
  rail_max: 2.0
  programmed_speed: 1.5
people:
  - {id: 1, kind: mannequin, start_time: 0.5, waypoints: [[0.0, 4.3], [0.0, 4.3]], speeds: [0.5], dwells: [0.0]}
