# A person hidden behind a rail column must not reach the robot
# unseen (NISTIR 7851 §3, Fig. 4 and Appendix A: occluded regions are
# detected, here they are passed to the SSM controller).
#
# Geometry (checked by ray casting in tests/systems/ssm/test_occlusion.py): column B
# is the 0.3 m square at (2.5, 0). Scanner A at (-2.5, 0.35) cannot see the
# column's shadow beyond x = 2.65, between its rays of slope -0.103 (through
# the corner (2.35, -0.15)) and -0.039 (through (2.65, 0.15)); scanner B at
# (2.5, 0.35) faces -x with a 180° FOV and sees nothing at x > 2.5. A walker
# with legs 0.2 m apart walks along the shadow's centre line from
# (4.8, -0.17) to (2.85, -0.03) and stands there: neither scanner ever sees a
# leg (the nearest leg edge stays 7 mm inside the shadow), so the tracker
# never reports anybody.
#
# The rail runs to rail_max = 2.0 m (joint limit 2.1 m), where the base
# circle (2.0, 0) is 0.85 m from the hidden person, inside the 1.15 m contact
# threshold. The occlusion detector's protected polygon is derived from the floor
# (ssm_diagram.coverage): the floor within S of the rail's travel, which takes in
# the columns' shadows. The floor is the NIST cell's, open on every edge, so the
# shadows reach its edge and the hidden set (docs/occluded_space.md) always
# holds them: each is a virtual human at K_H = 2.0 m/s. The tracker's regions
# are extended so that they reach S beyond the robot.
#
# SSM mode: static (§9's ISO 13855 parameters, S = 2.15 m). A virtual human
# moves at the static K_H in either mode, and in static mode its S does not
# shrink when the robot stops, so the occlusion stop is one latched stop; in
# dynamic mode the stopped robot's smaller S would release it, and it would
# stop and go at the edge of the blind spot's reach.
#
# Expected: the occlusion-aware SSM stops the robot (reason OCCLUSION) near
# rail = 0.2 m, as soon as the base circle comes within S of column B's
# blind spot, and it stays stopped: no contact, the robot never comes within
# S of the hidden person. The verdict is inconclusive (the robot never moved
# with a person within S, and is stopped for 90 % of the run, in which it
# completes no cycle): the run shows the occlusion stop, not the robot working
# near a person. hidden_approach_unaware is the same cell with
# occlusion_aware off: the robot runs past the hidden person, verdict fail.
name: hidden_approach
description: "A walker hidden behind column B; occlusion-aware SSM"
duration: 8.0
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
