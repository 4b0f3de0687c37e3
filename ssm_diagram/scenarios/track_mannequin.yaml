# Laser-tracker evaluation (ssm-track-eval): the §9 static ISO 13855 trial
# (the embedded defaults: the mannequin pushed along x = 0 from y = 5 m to
# y = 1.6 m and back, four times, from t = 2 s) seen through the two laser
# scanners and the §3 tracker instead of the oracle. The mannequin is inside
# the tracker's monitored region (|y| <= 3 m) only for y < 3 m; the
# evaluation ignores it outside (it is not expected to be tracked there).
name: track_mannequin
description: "Laser tracker: NISTIR 7851 §9 mannequin trial through the laser tracker"
tracker: !LaserTracker {}
