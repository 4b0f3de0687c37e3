"""The Meshcat browser check (experiments.browser.check) on a laser-tracker trial with three
scanners: each scanner is drawn, and the circles take the colour of the command shown. Kept apart
from test_browser_check so that the suite's workers run the two browser files side by side."""

from experiments.browser import check as browser_check
from tests.helpers.browser import needs_chromium, report

# The laser tracker with a third scanner, c, at the far side of the cell facing the robot, and a
# mannequin outside S (3.3 m from the TCP): the robot leaves its start-up stop, so the last
# frame of the recording shows the circles green (resume).
THREE_SCANNERS = (
    "{tracker: !LaserTracker {scanners: {c: {name: c, mount_x: -0.5, mount_y: 4.0, "
    "mount_z: 0.4, mount_yaw: -1.5707963, seed: 3}}, registration: {c: {x: -0.5, y: 4.0, "
    "yaw: -1.5707963}}}, people: [{id: 1, kind: mannequin, start_time: 0.4, "
    "waypoints: [[1.5, 3.6], [1.5, 3.6]], speeds: [0.5], dwells: [0.0]}]}"
)


@needs_chromium
def test_a_three_scanner_recording_that_ends_in_resume(tmp_path, capsys):
    """The recording's last frame has the robot moving: the circles are drawn green and count
    as circles; each of the three scanners is drawn. The same recording checked with --at at
    its start (the start-up stop, before the mannequin enters) shows the stop, and no legs."""
    args = ["--out", str(tmp_path), "--scenario", "static_iso13855", "--set", THREE_SCANNERS]
    assert browser_check.main([*args, "--duration", "2.5", "--quiet"]) == 0, capsys.readouterr()
    check = report(tmp_path)["recording"]
    assert check["notes"]["commands_shown"] == ["resume"]
    assert check["notes"]["circles_colour"] == "resume"
    for scanner in "abc":
        assert check["pixels"][f"scanner {scanner}"] >= browser_check.MIN_PIXELS["scanner"]
    recording = str(tmp_path / "recording.html")
    at_start = tmp_path / "at_start"
    assert (
        browser_check.main(["--out", str(at_start), "--recording", recording, "--at", "0.2"]) == 1
    )
    start = report(at_start)["recording"]
    assert [f.split(":")[0] for f in start["failures"]] == ["legs"], start
    assert start["notes"]["commands_shown"] == ["stop"] and start["notes"]["frame_s"] == 0.2
    # Only the robot's circles then, whose small outer discs lie on the inner ones: their
    # colour is not judged.
    assert start["notes"]["circles_colour"] is None
    assert sorted(k for k in start["pixels"] if k.startswith("scanner")) == [
        "scanner a",
        "scanner b",
        "scanner c",
    ]


def test_the_checked_trial_puts_the_mannequin_after_the_background():
    oracle = browser_check.check_scenario("static_iso13855_oracle")
    assert [(p.start_time, p.waypoints[0]) for p in oracle.people] == [(0.0, [0.0, 2.5])]
    laser = browser_check.check_scenario("static_iso13855")
    params = laser.tracker.tracker
    assert laser.people[0].start_time > (params.background_frames + 2) * params.scan_period
    # --set people replace the check's.
    assert browser_check.check_scenario("static_iso13855", THREE_SCANNERS).people[0].waypoints[
        0
    ] == [1.5, 3.6]
