"""Every command line refuses bad input the same way: one ``error:`` line on stderr, exit status
2, no traceback (experiments.cli, hardware.command_line).

Each CLI that takes a scenario is given a bad scenario name, an unknown field, a value out of
range, bad YAML, a YAML alias bomb and a missing file; the others their own bad inputs (a
missing key file or table, a bad address, a bad count). The calls are in-process (main(argv)); one bomb runs in a subprocess,
as a user would run it.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

from experiments.calibration import command as calibrate
from experiments.campaign import command as safety_campaign
from experiments.live import device_emulators, fault_reactions, latency_bench, replay
from experiments.live import hardware as ssm_side
from experiments.live import run as hardware_run
from experiments.reaction_time import command as reaction_time
from experiments.tracking import command as track_eval
from experiments.trial import command as trial
from hardware import auth, robot_bridge, scanner_bridge
import robot_models
from tests.helpers.cell import directives_override, nist_directives

ROOT = Path(__file__).resolve().parents[2]


def alias_bomb(levels: int = 9) -> str:
    """A small YAML document (~450 bytes) whose aliases expand to 9**levels nodes."""
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    lines.append(f"ssm: *a{levels - 1}")
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def bomb_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bomb") / "bomb.yaml"
    path.write_text(alias_bomb())
    return path


# name -> (main, the arguments before the scenario's, whether it takes --scenario)
SCENARIO_CLIS = {
    "ssm-trial": (trial.main, ["--no-recording"], True),
    "ssm-track-eval": (track_eval.main, ["--scenario", "track_mannequin"], True),
    "ssm-replay": (replay.main, ["missing.lcm"], True),
    "ssm-hardware": (ssm_side.main, [], True),
    "device-emulators": (device_emulators.main, ["robot"], True),
    "hardware_run": (hardware_run.main, ["--host-network"], True),
    "latency_bench": (latency_bench.main, [], True),
    "fault_reactions": (fault_reactions.main, ["--host-network"], True),
    "ssm-reaction-time --mode sim": (reaction_time.main, ["--mode", "sim"], False),
}
CASES = {
    "bad scenario name": (["--scenario", "no_such_scenario"], "no scenario named"),
    "unknown field": (
        ["--set", "{ssm: {reaction_tme: 1}}"],
        "scenario.ssm.reaction_tme: unknown field",
    ),
    "bad YAML": (["--set", "{ssm: [1, 2"], "overrides: not valid YAML"),
    "non-mapping value": (["--set", "{ssm: 5}"], "scenario.ssm: expected a mapping"),
    "value out of range": (
        ["--set", "{interface: {poll_period: -0.01}}"],
        "error: scenario.interface.poll_period must be > 0, not -0.01",
    ),
    "YAML bomb": (["--scenario", "BOMB"], "aliases are expanded"),
    "missing file": (["--scenario", "/no/such/scenario.yaml"], "does not exist"),
}


def _one_error_line(capsys, status: int, where: str) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2, captured
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: ") and where in lines[0], lines
    assert "Traceback" not in captured.err + captured.out
    return lines[0]


def _applicable(name: str, case: str) -> bool:
    # A tool without --scenario gets the --set cases, and the bomb as --set text.
    takes_scenario = SCENARIO_CLIS[name][2]
    return takes_scenario or "--scenario" not in CASES[case][0] or case == "YAML bomb"


@pytest.mark.parametrize(
    ("name", "case"),
    [(name, case) for name in SCENARIO_CLIS for case in CASES if _applicable(name, case)],
)
def test_scenario_errors_are_one_line_and_exit_2(name, case, capsys, bomb_file):
    main, before, takes_scenario = SCENARIO_CLIS[name]
    argv, where = CASES[case]
    if "--scenario" in argv and not takes_scenario:
        argv, where = ["--set", bomb_file.read_text()], "overrides: more than"
    argv = [str(bomb_file) if a == "BOMB" else a for a in argv]
    _one_error_line(capsys, main(before + argv), where)


def test_a_yaml_bomb_is_refused_in_one_line_from_the_shell(bomb_file):
    """As a user runs it: the process ends quickly (the timeout is only a backstop) with one
    short error line, instead of expanding the document."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [sys.executable, "-m", "experiments.trial", "--scenario", str(bomb_file)],
        capture_output=True,
        text=True,
        timeout=600,  # a backstop against a document that expands: never a busy machine
        env=env,
        cwd=ROOT,
        check=False,
    )
    assert done.returncode == 2, done
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and len(lines[0]) < 700, lines
    assert "aliases are expanded" in lines[0] and done.stdout == ""


OTHER_CASES = {
    "ssm-calibrate: no frames": (calibrate.main, ["scanners", "--frames", "0"], "--frames"),
    "ssm-calibrate: bad subcommand": (calibrate.main, ["tube"], "invalid choice"),
    "ssm-calibrate: --out is a file": (
        calibrate.main,
        ["robot", "--out", "MISSING_FILE"],
        "not a directory",
    ),
    "ssm-campaign: no trials": (safety_campaign.main, ["--count", "0"], "--count"),
    "ssm-campaign: bad tracker": (safety_campaign.main, ["--tracker", "sonar"], "--tracker"),
    "ssm-reaction-time: missing table": (
        reaction_time.main,
        ["--table1-csv", "/no/such/table1.csv"],
        "does not exist",
    ),
    "ssm-reaction-time: not a table": (
        reaction_time.main,
        ["--table1-csv", "MISSING_FILE"],
        "not a Table 1 CSV",
    ),
    "ssm-reaction-time: bad speeds": (
        reaction_time.main,
        ["--mode", "sim", "--speeds", "a,b"],
        "--speeds",
    ),
    "ssm-replay: not a log": (replay.main, ["MISSING_FILE"], "holds no LCM events"),
    "robot-bridge: bad address": (
        robot_bridge.main,
        ["--robot", "nowhere", "--no-auth"],
        "--robot: expected HOST:PORT",
    ),
    "robot-bridge: missing key file": (
        robot_bridge.main,
        ["--robot", ":2000", "--key-file", "/no/such.key"],
        "--key-file",
    ),
    "robot-bridge: no authentication choice": (
        robot_bridge.main,
        ["--robot", ":2000"],
        "--no-auth",
    ),
    "robot-bridge: bad joint limits": (
        robot_bridge.main,
        ["--robot", ":2000", "--no-auth", "--joint-limits=-2.1:2.1,3:-3"],
        "--joint-limits: joint 1",
    ),
    "scanner-bridge: bad scanner": (
        scanner_bridge.main,
        ["--scanner", "a=host"],
        "--scanner: expected NAME=HOST:PORT",
    ),
    "scanner-bridge: no scanner": (scanner_bridge.main, [], "--scanner"),
    "scanner-bridge: no authentication choice": (
        scanner_bridge.main,
        ["--scanner", "a=:2112"],
        "--no-auth",
    ),
    "scanner-bridge: missing key file": (
        scanner_bridge.main,
        ["--scanner", "a=:2112", "--key-file", "/no/such.key"],
        "--key-file",
    ),
    "fault_reactions: no repetition": (
        fault_reactions.main,
        ["--host-network", "--repeat", "0"],
        "--repeat",
    ),
    "fault_reactions: bad fault": (fault_reactions.main, ["--fault", "flood"], "--fault"),
}


@pytest.mark.parametrize("case", OTHER_CASES)
def test_other_usage_errors_are_one_line_and_exit_2(case, capsys, tmp_path):
    main, argv, where = OTHER_CASES[case]
    a_file = tmp_path / "a_file"
    a_file.write_text("not,a\ntable\n")
    argv = [str(a_file) if a == "MISSING_FILE" else a for a in argv]
    _one_error_line(capsys, main(argv), where)


@pytest.mark.parametrize(
    "main",
    [
        trial.main,
        track_eval.main,
        calibrate.main,
        replay.main,
        reaction_time.main,
        ssm_side.main,
        safety_campaign.main,
        robot_bridge.main,
        scanner_bridge.main,
    ],
)
def test_help_shows_defaults(main, capsys):
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    assert "--verbose" in text and "--quiet" in text
    assert "usage: calibrate" not in text


def test_help_lists_the_shipped_scenarios(capsys):
    assert trial.main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: static_iso13855)" in text
    assert "shipped simulated scenarios:" in text and "hidden_approach" in text
    assert "loopback" not in text  # a hardware scenario: ssm-hardware's help lists it


def test_verbose_shows_the_traceback(capsys):
    assert trial.main(["--verbose", "--scenario", "no_such_scenario"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("error: ")


def test_a_robot_model_that_lacks_frames_is_one_line_naming_all_of_them(tmp_path, capsys):
    """A model problem is a usage error (exit 2), every missing name in one line."""
    urdf = (robot_models.PACKAGE_DIR / "testbed_robot.urdf").read_text()
    bad = tmp_path / "renamed.urdf"
    bad.write_text(urdf.replace('"tool"', '"tool_x"').replace('"elbow_point"', '"elbow_x"'))
    code = trial.main(
        [
            "--set",
            directives_override({"testbed_robot": f"file://{bad}"}),
            "--duration",
            "0.1",
            "--no-recording",
            "--quiet",
            "--out",
            str(tmp_path / "out"),
        ]
    )
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("error: scenario.robot.model:"), lines
    assert "'tool'" in lines[0] and "'elbow_point'" in lines[0]
    assert "internal error" not in lines[0]


def test_a_missing_key_file_is_a_usage_error(tmp_path, capsys):
    """The command key is missing; the sensing keys exist."""
    missing = tmp_path / "no.key"
    status, scans = tmp_path / "status.key", tmp_path / "scans.key"
    auth.generate_key(status)
    auth.generate_key(scans)
    overrides = (
        f"{{lcm_buses: {{default: {{lcm_url: 'memq://'}}}}, robot: {{key_file: '{missing}',"
        f" status_key_file: '{status}'}}, tracker: {{scans: {{key_file: '{scans}'}}}}}}"
    )
    code = trial.main(
        [
            "--scenario",
            "loopback",
            "--set",
            overrides,
            "--duration",
            "0.1",
            "--quiet",
            "--out",
            str(tmp_path / "out"),
        ]
    )
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("error: scenario.robot.key_file:"), lines


BAD_WELD = {"add_weld": {"parent": "world", "child": "testbed_robot::x"}}
NO_FRAME = "error: scenario.directives: GetFrameByName(): There is no Frame named 'x'"
NOT_WELDED = (
    "error: scenario.directives must weld the robot model 'testbed_robot' to the cell by one "
    "add_weld, not 0"
)


@pytest.mark.parametrize(
    ("directives", "says"),
    [
        ([nist_directives()[0], BAD_WELD, *nist_directives()[2:]], NO_FRAME),
        ([nist_directives()[0], *nist_directives()[2:]], NOT_WELDED),
    ],
)
def test_directives_the_parser_cannot_process_are_one_line(directives, says, tmp_path, capsys):
    """A weld to a frame that does not exist, or a robot welded nowhere: exit 2, one line."""
    argv = ["--set", json.dumps({"directives": directives}), "--duration", "0.1"]
    argv += ["--no-recording", "--quiet", "--out", str(tmp_path)]
    assert trial.main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(says), lines
