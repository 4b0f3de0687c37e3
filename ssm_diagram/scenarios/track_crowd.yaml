# Laser-tracker evaluation (ssm-track-eval): a crowd. Ten walkers cross the cell
# at the same time in ten lanes 0.6 m apart (y = -2.7 ... 2.7 m), in alternate
# directions at 0.8-1.1 m/s, so that every walker passes its neighbours
# shoulder to shoulder: the nearest legs of two neighbours are about as close as
# a walker's own two legs. All ten are inside the monitored region from about
# t = 1.8 s to 6.8 s. They appear and vanish at |x| = 3.5 m, outside it.
name: track_crowd
description: "Laser tracker: ten walkers in lanes 0.6 m apart, passing shoulder to shoulder"
duration: 7.0
# People appear and vanish at |x| = 3.5 m, so the tracker regions are the
# 6 m square these paths were designed for.
tracker: !LaserTracker
  tracker: {monitored_region: [-3.0, 3.0, -3.0, 3.0], protected_region: [-2.0, 2.0, -2.0, 2.0]}
people:
  - {id: 1, kind: walker, start_time: 0.50, leave_at_end: true,
     waypoints: [[-3.5, -2.7], [3.5, -2.7]], speeds: [0.9], dwells: [0.0]}
  - {id: 2, kind: walker, start_time: 0.55, leave_at_end: true,
     waypoints: [[3.5, -2.1], [-3.5, -2.1]], speeds: [1.0], dwells: [0.0]}
  - {id: 3, kind: walker, start_time: 0.60, leave_at_end: true,
     waypoints: [[-3.5, -1.5], [3.5, -1.5]], speeds: [0.8], dwells: [0.0]}
  - {id: 4, kind: walker, start_time: 0.65, leave_at_end: true,
     waypoints: [[3.5, -0.9], [-3.5, -0.9]], speeds: [1.1], dwells: [0.0]}
  - {id: 5, kind: walker, start_time: 0.70, leave_at_end: true,
     waypoints: [[-3.5, -0.3], [3.5, -0.3]], speeds: [0.95], dwells: [0.0]}
  - {id: 6, kind: walker, start_time: 0.75, leave_at_end: true,
     waypoints: [[3.5, 0.3], [-3.5, 0.3]], speeds: [0.85], dwells: [0.0]}
  - {id: 7, kind: walker, start_time: 0.80, leave_at_end: true,
     waypoints: [[-3.5, 0.9], [3.5, 0.9]], speeds: [1.05], dwells: [0.0]}
  - {id: 8, kind: walker, start_time: 0.85, leave_at_end: true,
     waypoints: [[3.5, 1.5], [-3.5, 1.5]], speeds: [0.9], dwells: [0.0]}
  - {id: 9, kind: walker, start_time: 0.90, leave_at_end: true,
     waypoints: [[-3.5, 2.1], [3.5, 2.1]], speeds: [1.0], dwells: [0.0]}
  - {id: 10, kind: walker, start_time: 0.95, leave_at_end: true,
     waypoints: [[3.5, 2.7], [-3.5, 2.7]], speeds: [0.8], dwells: [0.0]}
