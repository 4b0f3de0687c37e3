# A full local hardware run on loopback (hardware/README.md): the robot and
# the two scanners are emulators behind their TCP bridges, the SSM side runs
# the same tracker, robot circles and controller as the simulation, and every
# message crosses LCM. Scene times (people's start_time) count from the epoch
# the launcher sets once the SSM has recorded its background and released
# the robot.
name: loopback
description: "Emulated robot and scanners over TCP bridges and LCM (static ISO 13855 SSM)"
duration: 20.0
lcm_buses:
  default:
    lcm_url: "udpm://239.255.76.67:7667?ttl=0"
robot: !LcmRobot {}
tracker: !LaserTracker
  scans: !LcmScans {}
  tracker:
    # Real scanners are not synchronised with the SSM's clock: a tracker that
    # ticks only at the scan rate can find two scans of one scanner between
    # two ticks (and process only the newer one). Tick at 100 Hz; the tracker
    # counts a silent scanner in ticks of scan_period, so it stays a time.
    scan_period: 0.01
  # The occlusion detector needs a fresh picture once per scan period (26.7 ms
  # at 37.5 Hz), not every tracker tick; the timing budget books the difference.
  occlusion_period: 0.0266667
ssm:
  robot_margin_in_separation: false  # §9's S = 2.15 m
people:
  - id: 1
    kind: mannequin
    start_time: 1.0
    waypoints: [[0.0, 3.4], [0.0, 1.6], [0.0, 3.4]]
    speeds: [1.5, 1.5]
    dwells: [1.5, 0.0]
    acceleration: 2.0
