# Laser-tracker evaluation (ssm-track-eval): a walker crosses the cell west to
# east along y = -1.0 m at 1.0 m/s, south of the columns. Each column hides
# the south-west (column A, for scanner A at (-2.5, 0.35)) or south-east
# (column B, for scanner B at (2.5, 0.35)) wedge of the cell from its own
# scanner: beams from -90° to about -53° of scanner A hit column A at 0.2 m.
# Along y = -1.0 the walker is therefore seen by scanner B only for
# x < -1.5, by both for -1.5 < x < 1.5 and by scanner A only for x > 1.5.
name: track_column_occlusion
description: "Laser tracker: a walker partly occluded by a column from one scanner"
duration: 8.5
# People appear and vanish at |x| = 3.5 m, so the tracker regions are the
# 6 m square these paths were designed for (a person who vanishes inside the
# monitored region leaves a coasting track: false positives for up to 1 s).
tracker: !LaserTracker
  tracker: {monitored_region: [-3.0, 3.0, -3.0, 3.0], protected_region: [-2.0, 2.0, -2.0, 2.0]}
# The floor is that square too, open on every edge (people come and go at |x| = 3.5 m);
# its blind area is the columns' shadows, which the tracker's evaluation does not mind.
floor:
  vertices: [[-3.0, -1.25], [3.0, -1.25], [3.0, 3.0], [-3.0, 3.0]]
  edges: []
  blind_area_reason: "a tracking evaluation: the robot is not its subject"
people:
  - id: 1
    kind: walker
    start_time: 0.5
    leave_at_end: true
    waypoints: [[-3.5, -1.0], [3.5, -1.0]]
    speeds: [1.0]
    dwells: [0.0]
