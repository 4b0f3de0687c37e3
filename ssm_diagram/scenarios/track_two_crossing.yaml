# Laser-tracker evaluation (ssm-track-eval): two walkers whose paths cross at
# right angles at (0, 0.8). Walker 1 crosses west to east along y = 0.8 m;
# walker 2 comes in from the north along x = 0, crosses walker 1's path 1.0 s
# ahead of it (closest approach of the centres ~0.7 m), turns west along
# y = -0.6 m and leaves through x = -3 (west of x = -1.6 that leg is in the
# shadow of column A for scanner A; scanner B sees it). Both enter outside the
# monitored region after the background recording at t = 0.
name: track_two_crossing
description: "Laser tracker: two walkers whose paths cross (closest approach ~0.7 m)"
duration: 9.5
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
    start_time: 0.75
    leave_at_end: true
    waypoints: [[-3.5, 0.8], [3.5, 0.8]]
    speeds: [1.0]
    dwells: [0.0]
  - id: 2
    kind: walker
    start_time: 0.55
    leave_at_end: true
    waypoints: [[0.0, 3.5], [0.0, -0.6], [-3.5, -0.6]]
    speeds: [1.0, 1.0]
    dwells: [0.0, 0.0]
    stride_length: 0.65
