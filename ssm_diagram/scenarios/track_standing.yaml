# Laser-tracker evaluation (ssm-track-eval): a walker comes in from the west
# along y = 1.2 m, stands still at (-0.8, 1.2) (inside the protected region)
# for 30 s, then walks out the way it came. §3: a person standing still must
# never become background.
name: track_standing
description: "Laser tracker: a person walks in, stands still for 30 s, walks out"
duration: 39.0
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
    waypoints: [[-3.5, 1.2], [-0.8, 1.2], [-3.5, 1.2]]
    speeds: [1.0, 1.0]
    dwells: [30.0, 0.0]
