# The pipeline of experiments/latency_bench.py: scan telegram into the
# scanner bridge → laser_scan_t → tracker → SSM controller → ssm_command_t →
# CMD out of the robot bridge. The person-present telegram must stop the
# robot on its own (confirm_hits: 1) and the cell must clear quickly
# (coast_timeout, resume_dwell), so that each sample takes a fraction of a
# second. The tracker ticks every 5 ms and the controller every 5 ms: the
# scan_period of the tracker is its tick, and the tracker counts a silent
# scanner in ticks of it, so scanner_timeout stays a time.
name: latency_bench
description: "Latency benchmark of the LCM hardware pipeline (experiments/latency_bench.py)"
duration: 3600.0
robot: !LcmRobot {}
tracker: !LaserTracker
  scans: !LcmScans {}
  tracker:
    scan_period: 0.005
    confirm_hits: 1
    coast_timeout: 0.15
    # The person of a sample stands at (0, 2.5): inside S, but outside this
    # region, so that the tracker may drop the track once the person is gone
    # (a track inside the protected region is held until an explicit clear).
    protected_region: [-2.0, 2.0, -2.0, 2.0]
  # The occlusion detector refreshes once per scan period (26.7 ms).
  occlusion_period: 0.0266667
ssm:
  robot_margin_in_separation: false
  resume_dwell: 0.0
  period: 0.005
people: []
