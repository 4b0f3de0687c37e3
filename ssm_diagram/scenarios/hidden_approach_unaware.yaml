# hidden_approach (see that file) with the SSM controller ignoring the
# occluded regions, as NISTIR 7851 did: nobody is tracked, so the robot runs
# to rail_max = 2.0 m and past the person hidden behind column B, 0.85 m from
# its base circle, inside the 1.15 m contact threshold: verdict fail.
name: hidden_approach_unaware
description: "A walker hidden behind column B; SSM without occlusion awareness"
duration: 8.0
ssm:
  occlusion_aware: false
interface:
  rail_max: 2.0
tracker: !LaserTracker
  tracker:
    monitored_region: [-4.5, 5.5, -4.0, 4.5]
    protected_region: [-3.5, 4.5, -3.0, 3.5]
floor:
  blind_area_reason: "the open cell's wedges behind the rail columns: the scenario's subject"
people:
  - id: 2
    kind: walker
    start_time: 0.5
    waypoints: [[4.8, -0.17], [2.85, -0.03]]
    speeds: [1.0]
    dwells: [0.0]
    leg_spacing: 0.2
