# Laser-tracker evaluation (ssm-track-eval): one walker crosses the cell from
# west to east along y = 1.0 m at 1.2 m/s. It appears at x = -3.5 m (outside
# the tracker's monitored region, |x|, |y| <= 3 m, seen by scanner B only),
# enters the region at x = -3.0, is seen by both scanners across the middle
# and leaves through x = +3.0 (seen by scanner A only beyond x = 2.5).
# The background is recorded at t = 0 with the cell empty (the walker enters
# at t = 0.5 s).
name: track_walker_crossing
description: "Laser tracker: one walker crossing the cell along y = 1.0 m at 1.2 m/s"
duration: 7.5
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
    waypoints: [[-3.5, 1.0], [3.5, 1.0]]
    speeds: [1.2]
    dwells: [0.0]
