"""Tests of ssm_diagram.scenario: loading, defaults, and errors that name the field."""

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest
import yaml

from experiments.trial.command import contact_threshold, pause_threshold_static
import robot_models
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.scenario import (
    HARDWARE_SCENARIO_DIR,
    SCENARIO_DIR,
    Scenario,
    dump_scenario,
    load_scenario,
    resolve_scenario_path,
    shipped_scenarios,
)
from ssm_diagram.scenario_devices import LaserTracker, check_model_url
from systems.tracking.oracle import OracleTracker
from tests.helpers.cell import directives_override

SHIPPED = shipped_scenarios()


def test_the_four_trials_of_section_9_are_shipped():
    assert {"dynamic_0p5", "dynamic_1p0", "dynamic_2p0", "static_iso13855"} <= set(SHIPPED)
    assert SHIPPED == sorted(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_scenario_loads(name):
    scenario = load_scenario(name)
    assert isinstance(scenario, Scenario)
    assert scenario.name == name
    assert isinstance(scenario.tracker, OracleTracker | LaserTracker)
    assert scenario.people, "every shipped scenario has somebody in it"
    assert load_scenario(str(SCENARIO_DIR / f"{name}.yaml")) == scenario  # by path, too


@pytest.mark.parametrize("name", ["static_iso13855", "dynamic_0p5", "dynamic_1p0", "dynamic_2p0"])
def test_section9_trials_use_the_laser_tracker_and_the_mannequin(name):
    # The §9 trials run through the laser pipeline by default, as at NIST.
    scenario = load_scenario(name)
    assert isinstance(scenario.tracker, LaserTracker)
    assert [p.kind for p in scenario.people] == ["mannequin"]


@pytest.mark.parametrize(
    ("name", "speed"), [("dynamic_0p5", 0.5), ("dynamic_1p0", 1.0), ("dynamic_2p0", 2.0)]
)
def test_dynamic_scenarios_set_mode_and_speed(name, speed):
    scenario = load_scenario(name)
    assert scenario.ssm.mode == "dynamic"
    assert scenario.interface.programmed_speed == speed


@pytest.mark.parametrize(
    "scenario",
    [Scenario(), load_scenario(), load_scenario("static_iso13855")],
    ids=["dataclass", "defaults", "file"],
)
def test_section9_static_thresholds(scenario):
    assert scenario.ssm.mode == "static"
    assert pause_threshold_static(scenario) == pytest.approx(2.15, abs=1e-12)
    assert contact_threshold(scenario) == pytest.approx(1.15, abs=1e-12)


def test_the_static_file_spells_out_the_defaults():
    assert load_scenario("static_iso13855") == load_scenario()


def test_override_text_applies_on_top_of_a_file():
    scenario = load_scenario(
        "dynamic_1p0",
        "{ssm: {reaction_time: 0.5}, interface: {respond_delay: 0.05}, "
        "duration: 7.5, people: [{id: 3, waypoints: [[1, 4], [1, 2]], speeds: [0.5], "
        "dwells: [0.0]}]}",
    )
    assert scenario.duration == 7.5
    assert scenario.ssm.reaction_time == 0.5
    assert scenario.interface.respond_delay == 0.05
    # The file's values survive where the override says nothing ...
    assert scenario.name == "dynamic_1p0"
    assert scenario.ssm.mode == "dynamic"
    assert scenario.interface.programmed_speed == 1.0
    # ... and so do the embedded defaults under both.
    assert scenario.ssm.human_speed == 2.0
    assert scenario.interface.stop_deceleration == 5.0
    assert scenario.interface.nominal_arm_positions == Scenario().interface.nominal_arm_positions
    # A list is replaced as a whole.
    assert [p.id for p in scenario.people] == [3]
    assert scenario.people[0].waypoints == [[1.0, 4.0], [1.0, 2.0]]


def _error(overrides: str, name: str | None = "static_iso13855") -> str:
    with pytest.raises(ValueError) as info:
        load_scenario(name, overrides)
    return str(info.value)


@pytest.mark.parametrize(
    ("overrides", "path"),
    [
        ("{durations: 3}", "scenario.durations"),
        ("{ssm: {reaction_tme: 0.4}}", "scenario.ssm.reaction_tme"),
        ("{robot: !SimRobot {status_rate: 10}}", "scenario.robot.status_rate"),
        (
            "{people: [{id: 1, waypoints: [[0, 4], [0, 1]], speeds: [1], dwells: [0], hight: 2}]}",
            "scenario.people[0].hight",
        ),
        ("{people: [{id: 1}, {id: 2, knd: walker}]}", "scenario.people[1].knd"),
    ],
)
def test_unknown_keys_are_named_with_their_full_path(overrides, path):
    message = _error(overrides)
    assert f"{path}: unknown field" in message


def test_an_untagged_device_is_the_device_it_overrides():
    """An untagged device mapping merges into the device it is loaded over, so a field of
    another device type is an unknown field there; a tag switches the device."""
    message = _error("{tracker: {position_noise: 0.01}}")
    assert message.startswith("scenario.tracker.position_noise: unknown field"), message
    scenario = load_scenario(overrides="{tracker: !OracleTracker {rate_hz: 10.0}}")
    assert scenario.tracker == OracleTracker(rate_hz=10.0)
    message = _error("{tracker: !Tracker {}}")
    assert message.startswith("scenario.tracker: needs one of the tags !OracleTracker"), message


def test_unknown_keys_in_a_file_are_named(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\ninterface:\n  programmed_sped: 0.5\n")
    assert "scenario.interface.programmed_sped: unknown field" in _error(None, str(path))


TOO_MANY_PEOPLE = (
    "must be >= the number of people (2), not 1 "
    "(a tracker with more people than max_objects is unhealthy: the robot stops)"
)


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        ("{ssm: {reaction_time: -0.1}}", "scenario.ssm.reaction_time must be >= 0, not -0.1"),
        (
            "{interface: {respond_delay: -0.05}}",
            "scenario.interface.respond_delay must be >= 0, not -0.05",
        ),
        (
            "{interface: {poll_period: -0.01}}",
            "scenario.interface.poll_period must be > 0, not -0.01",
        ),
        ("{duration: -1.0}", "scenario.duration must be >= 0, not -1.0"),
        ("{duration: .inf}", "scenario.duration must be finite, not inf"),
        (
            "{command_link_latency: -0.02}",
            "scenario.command_link_latency must be >= 0, not -0.02",
        ),
        (
            "{robot: !SimRobot {status_latency: -0.01}}",
            "scenario.robot.status_latency must be >= 0, not -0.01",
        ),
        (
            "{tracker: !OracleTracker {latency: -0.01}}",
            "scenario.tracker.latency must be >= 0, not -0.01",
        ),
        (
            "{robot_tracking: {max_gap: 0.0}}",
            "scenario.robot_tracking.max_gap must be > 0, not 0.0",
        ),
        (
            "{robot_tracking: {radii: [0.25, 0.25, -0.1, 0.25]}}",
            "scenario.robot_tracking.radii[2] must be >= 0, not -0.1",
        ),
        (
            (
                "{people: [{id: 1, start_time: -2.0, waypoints: [[0, 4], [0, 1]], speeds: [1], "
                "dwells: [0]}]}"
            ),
            "scenario.people[0].start_time must be >= 0, not -2.0",
        ),
        (
            "{people: [{id: 1}, {id: 1}]}",
            "scenario.people[1].id must be unique among the people, not 1",
        ),
        (
            "{tracker: !LaserTracker {tracker: {max_objects: 1}}, people: [{id: 1}, {id: 2}]}",
            f"scenario.tracker.tracker.max_objects {TOO_MANY_PEOPLE}",
        ),
        (
            "{tracker: !OracleTracker {max_objects: 1}, people: [{id: 1}, {id: 2}]}",
            f"scenario.tracker.max_objects {TOO_MANY_PEOPLE}",
        ),
        (
            "{ssm: {mode: dynamic, strategy: !SpeedScaling {min_speed: 0}}}",
            "scenario.ssm.strategy.min_speed must be > 0, not 0.0",
        ),
    ],
)
def test_invalid_values_are_named_in_one_wording(overrides, expected):
    assert _error(overrides) == expected


def test_every_bad_field_is_named_at_once():
    message = _error(
        "{duration: -1.0, ssm: {mode: fast, human_speed: 0}, verdict: {merge_gap: -1}}"
    )
    assert message == (
        "scenario.duration must be >= 0, not -1.0; "
        "scenario.ssm.mode must be one of 'static', 'dynamic', not 'fast'; "
        "scenario.ssm.human_speed must be > 0, not 0.0; "
        "scenario.verdict.merge_gap must be >= 0, not -1.0"
    )


@pytest.mark.parametrize(
    ("files", "where"),
    [
        ({"testbed_robot": "package://ssm_models/no_such_robot.urdf"}, 0),
        ({"workcell": "package://ssm_models/no_such_cell.sdf"}, 2),
        ({"workcell": "/nonexistent/workcell.sdf"}, 2),
    ],
)
def test_missing_models_are_named(files, where):
    message = _error(directives_override(files))
    field = f"scenario.directives[{where}].add_model.file"
    assert message.startswith(f"{field} must be an existing model file, not "), message
    assert "(looked for " in message


def test_other_packages_are_rejected_without_any_download(monkeypatch):
    # With the network denied, any attempt to fetch drake_models would raise Drake's own
    # network error (a RuntimeError) rather than our ValueError naming the field.
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")
    url = "package://drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf"
    for name, where in (("testbed_robot", 0), ("workcell", 2)):
        message = _error(directives_override({name: url}))
        field = f"scenario.directives[{where}].add_model.file"
        assert message.startswith(f"{field} must be in package ssm_models, not "), message
        assert "nothing is downloaded" in message
    with pytest.raises(ValueError, match=r"^x must be a package:// or file:// URL or a path"):
        check_model_url("https://example.com/robot.urdf", "x")
    # The builder validates first, so it refuses the scenario before parsing anything.
    scenario = load_scenario()
    scenario.directives[0].add_model.file = url
    with pytest.raises(ValueError, match=r"scenario\.directives\[0\]\.add_model\.file"):
        make_ssm_diagram(scenario)


def test_local_model_urls_resolve(tmp_path):
    robot_file = robot_models.PACKAGE_DIR / "testbed_robot.urdf"
    assert check_model_url(robot_models.ROBOT_URL, "x") == robot_file
    assert check_model_url(f"file://{robot_file}", "x") == robot_file
    assert check_model_url(str(robot_file), "x") == robot_file
    url = f"file://{robot_file}"
    scenario = load_scenario(overrides=directives_override({"testbed_robot": url}))
    assert scenario.directives[0].add_model.file == url
    # A package of the user's own resolves through its package.xml.
    (tmp_path / "package.xml").write_text(
        '<?xml version="1.0"?><package format="2"><name>my_cell</name></package>'
    )
    (tmp_path / "robot.urdf").write_text(robot_file.read_text())
    assert check_model_url("package://my_cell/robot.urdf", "x", [str(tmp_path / "package.xml")])
    # Without its package.xml the package is unknown, and the error says what to add.
    message = _error(directives_override({"testbed_robot": "package://my_cell/robot.urdf"}))
    assert "must be in package ssm_models" in message and "scenario.package_xml" in message
    scenario = load_scenario(
        overrides=directives_override(
            {"testbed_robot": "package://my_cell/robot.urdf"},
            package_xml=[str(tmp_path / "package.xml")],
        )
    )
    assert make_ssm_diagram(scenario).kinematics is not None


def test_the_robot_must_be_a_model_the_directives_add():
    message = _error("{robot: !SimRobot {model: no_such_robot}}")
    assert message.startswith("scenario.robot.model must be the name of a model the directives add")
    assert "testbed_robot" in message and "workcell" in message


def test_unknown_scenario_names_list_the_shipped_ones(tmp_path):
    with pytest.raises(FileNotFoundError, match="static_iso13855"):
        resolve_scenario_path("no_such_scenario")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        resolve_scenario_path(str(tmp_path / "missing.yaml"))


# --- Hostile documents ------------------------------------------------------------------------


def _alias_bomb(levels: int = 9, width: int = 9) -> str:
    text = "a0: &a0 [" + ", ".join(['"x"'] * width) + "]\n"
    for level in range(1, levels):
        text += f"a{level}: &a{level} [" + ", ".join([f"*a{level - 1}"] * width) + "]\n"
    return text


def test_an_alias_bomb_is_refused_before_it_is_expanded():
    bomb = _alias_bomb()
    assert len(bomb) < 600
    with pytest.raises(ValueError, match="aliases are expanded") as error:
        load_scenario(None, bomb)
    assert len(str(error.value)) < 200


def test_an_oversized_document_is_refused_unread(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("# " + "x" * (2 << 20) + "\n")
    with pytest.raises(ValueError, match="larger than"):
        load_scenario(str(path))


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("[1, 2", "overrides: not valid YAML"),
        ("5", "overrides: expected a YAML mapping"),
        ("{ssm: 5}", "scenario.ssm: expected a mapping of SsmControllerParams"),
        ("{tracker: 5}", "scenario.tracker: expected a tagged mapping"),
        ("{people: 3}", "scenario.people: expected a list"),
        ("{lcm_buses: 1}", "scenario.lcm_buses: expected a mapping"),
        (
            "{tracker: !LaserTracker {registration: {a: {x: 1, yw: 0}}}}",
            "scenario.tracker.registration.a.yw: unknown field",
        ),
    ],
)
def test_malformed_overrides_name_the_field(text, where):
    with pytest.raises(ValueError) as error:
        load_scenario(None, text)
    assert str(error.value).startswith(where), str(error.value)


def test_error_messages_quote_values_short():
    with pytest.raises(ValueError) as error:
        load_scenario(None, "{ssm: {reaction_time: '" + "9" * 5000 + "'}}")
    assert len(str(error.value)) < 200 and "..." in str(error.value)


@settings(max_examples=300, deadline=None)
@given(
    st.recursive(
        st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=8),
        lambda children: (
            st.lists(children, max_size=3)
            | st.dictionaries(
                st.sampled_from(
                    [
                        "ssm",
                        "tracker",
                        "people",
                        "robot",
                        "interface",
                        "mode",
                        "reaction_time",
                        "duration",
                        "x",
                        "_tag",
                    ]
                ),
                children,
                max_size=3,
            )
        ),
        max_leaves=12,
    )
)
def test_any_override_document_is_accepted_or_refused_with_a_value_error(data):
    # Whatever the document, the loader either gives a valid scenario or one ValueError.
    text = yaml.safe_dump({"ssm": data} if not isinstance(data, dict) else data)
    try:
        scenario = load_scenario(None, text)
    except ValueError as error:
        assert str(error)
        return
    scenario.validate()


def test_a_non_string_tag_key_is_refused_with_the_field():
    with pytest.raises(ValueError, match=r"scenario\.tracker: needs one of the tags"):
        load_scenario(None, "{tracker: {_tag: null}}")


@pytest.mark.parametrize("name", shipped_scenarios(hardware=True))
def test_the_printed_config_loads_back_to_the_same_scenario(name, tmp_path, command_key_file):
    """ssm-trial --print-config writes every device tag; its output loads back unchanged."""
    overrides = None
    if (HARDWARE_SCENARIO_DIR / f"{name}.yaml").exists():
        overrides = f"{{robot: {{key_file: {command_key_file}}}}}"
    scenario = load_scenario(name, overrides)
    text = dump_scenario(scenario)
    assert "robot: !" in text and "tracker: !" in text and "strategy: !" in text
    path = tmp_path / "printed.yaml"
    path.write_text(text)
    again = load_scenario(str(path))
    assert again == scenario
    assert dump_scenario(again) == text


def test_an_untagged_override_merges_into_the_device_it_overrides():
    scenario = load_scenario(
        "static_iso13855",
        "{robot: {status_rate_hz: 40.0}, tracker: {occlusion: {enabled: false}},"
        " ssm: {strategy: {human_acceleration: 3.0}}}",
    )
    default = load_scenario("static_iso13855")
    assert type(scenario.robot) is type(default.robot) and scenario.robot.status_rate_hz == 40.0
    assert scenario.robot.model == default.robot.model
    assert type(scenario.tracker) is type(default.tracker)
    assert scenario.tracker.occlusion.enabled is False
    assert scenario.tracker.scans == default.tracker.scans
    assert type(scenario.ssm.strategy) is type(default.ssm.strategy)
    assert scenario.ssm.strategy.human_acceleration == 3.0
    assert scenario.ssm.strategy.reachable_set == default.ssm.strategy.reachable_set


def test_a_tagged_override_still_replaces_the_device():
    scenario = load_scenario("static_iso13855", "{tracker: !OracleTracker {position_noise: 0.0}}")
    assert type(scenario.tracker).__name__ == "OracleTracker"
