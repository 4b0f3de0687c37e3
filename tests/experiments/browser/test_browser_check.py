"""The Meshcat page in a real browser (experiments.browser.check): headless Chromium, driven by
Playwright, draws the robot, the SSM circles in the command's colour, the legs at their size
and the legend, in a trial's recording.html and on a live page opened mid-run, and each
scanner of a laser-tracker trial with three scanners (test_browser_three_scanners).

The browser tests are skipped, with the reason, when no Chromium binary is installed
(`apt-get install chromium`; .ci/run installs it when it can). The tests of what the Meshcat
server sends a page that connects mid-run need no browser: they read it with the check's own
websocket client.
"""

from pydrake.geometry import Meshcat, MeshcatParams
import pytest

from experiments.browser import check as browser_check
from experiments.browser.meshcat_replay import replayed_scene
from ssm_diagram.builder import make_ssm_diagram
from systems.display.ssm import LEG_HEIGHT
from tests.helpers.browser import needs_chromium, report

ROBOT_CIRCLES = [f"robot/{i}" for i in range(4)]


@needs_chromium
def test_recording_and_live_page_show_the_robot_circles_legs_and_legend(tmp_path, capsys):
    assert browser_check.main(["--out", str(tmp_path), "--live", "--quiet"]) == 0, (
        capsys.readouterr()
    )
    checks = report(tmp_path)
    for name in ("recording", "live"):
        check = checks[name]
        assert check["ok"], (name, check["failures"])
        pixels = check["pixels"]
        assert 0 < pixels["legs"] < browser_check.MAX_LEG_PIXELS
        assert pixels["legend"] >= browser_check.MIN_PIXELS["legend"]
        assert check["notes"]["circles_colour"] == "stop"
        assert (tmp_path / check["screenshot"]).is_file()
    notes = checks["live"]["notes"]
    # The page was opened mid-run and the trial went on while it loaded.
    assert notes["opened_at_sim_s"] == 1.0
    assert notes["checked_at_sim_s"] > notes["opened_at_sim_s"]
    assert sorted(notes["replay"]["legs"]) == ["legs/0", "legs/1"]
    assert notes["replay"]["legend"] is True


@needs_chromium
def test_the_check_fails_when_the_legs_are_not_drawn(tmp_path, capsys):
    """Negative control: the same trial without the mannequin has circles for the robot only and
    no legs, on the recording and on the live page, and the check says so."""
    assert browser_check.main(["--out", str(tmp_path), "--nobody", "--live", "--quiet"]) == 1, (
        capsys.readouterr()
    )
    for name, check in report(tmp_path).items():
        assert not check["ok"]
        assert [f.split(":")[0] for f in check["failures"]] == ["legs"], (name, check)
        assert check["pixels"]["legs"] == 0


def replay_at(overrides: str | None, t: float, *, nobody: bool = False) -> dict:
    """What a page connecting at simulated time t of the check's trial is sent."""
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    scenario = browser_check.check_scenario("static_iso13855_oracle", overrides, nobody=nobody)
    ssm = make_ssm_diagram(scenario, meshcat)
    simulator = ssm.create_simulator(record=True)
    simulator.AdvanceTo(t)
    meshcat.Flush()
    return browser_check.replay_summary(*replayed_scene(meshcat.web_url()))


def test_a_page_opened_mid_run_is_sent_the_legs_circles_lamp_and_legend():
    replay = replay_at(None, 1.0)
    assert sorted(replay["legs"]) == ["legs/0", "legs/1"]
    for x, y, z in replay["legs"].values():  # the mannequin's legs, at (0, 2.5) +- 0.15 m
        assert abs(x) < 0.05 and abs(y - 2.5) < 0.3 and z == pytest.approx(LEG_HEIGHT / 2)
    assert all(scale == [1.0, 1.0, 1.0] for scale in replay["leg_scales"].values())
    assert replay["robot_circles"] == dict.fromkeys(ROBOT_CIRCLES, "stop")
    assert replay["human_circles"] == {"humans/0": "stop"}
    assert replay["lamps"] == ["lamp/0"]  # red
    assert replay["legend"] is True


def test_a_page_opened_later_is_sent_the_changed_state():
    """Nobody in the cell: the robot leaves its start-up stop; a page opened after that gets
    the circles' new colour and the green lamp, and no legs or human circles (the hidden pool
    objects are not drawn). With --nobody's held stop it stays red."""
    assert replay_at("{people: []}", 0.5)["robot_circles"] == dict.fromkeys(ROBOT_CIRCLES, "stop")
    replay = replay_at("{people: []}", 2.0)
    assert replay["robot_circles"] == dict.fromkeys(ROBOT_CIRCLES, "resume")
    assert replay["lamps"] == ["lamp/2"]
    assert replay["legs"] == {} and replay["human_circles"] == {}
    held = replay_at(None, 2.0, nobody=True)
    assert held["robot_circles"] == dict.fromkeys(ROBOT_CIRCLES, "stop") and held["legs"] == {}
