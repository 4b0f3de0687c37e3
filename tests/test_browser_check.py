"""The Meshcat page in a real browser (experiments/browser_check.py): headless Chromium draws the
robot, the SSM circles and the legs of a trial's recording.html, the legs at their size.

Skipped, with the reason, when no Chromium binary is installed (`apt-get install chromium`;
.ci/run installs it when it can).
"""

import pytest

from experiments import browser_check

CHROMIUM = browser_check.find_chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium binary (apt-get install chromium, or set $CHROMIUM)"
)


def test_recording_shows_the_robot_circles_and_legs(tmp_path, capsys):
    assert browser_check.main(["--out", str(tmp_path), "--quiet"]) == 0, capsys.readouterr()
    check = browser_check.check_screenshot(tmp_path / "screenshot.png")
    assert check.ok, check.failures
    assert check.pixels["legs"] < browser_check.MAX_LEG_PIXELS


def test_the_check_fails_when_the_legs_are_not_drawn(tmp_path, capsys):
    """Negative control: the same trial without the mannequin has circles for the robot only and
    no legs, and the check says so."""
    assert browser_check.main(["--out", str(tmp_path), "--nobody", "--quiet"]) == 0
    check = browser_check.check_screenshot(tmp_path / "screenshot.png")
    assert not check.ok
    assert [f.split(":")[0] for f in check.failures] == ["legs"], check.failures
