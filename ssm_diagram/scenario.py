"""The scenario: one dataclass tree describing a whole SSM run.

A scenario is loaded with ``pydrake.common.yaml.yaml_load_typed`` from a file,
then from override text, on top of the embedded defaults (which are NISTIR 7851
§9's static ISO 13855 trial). Devices are chosen per device by YAML tag
(ssm_diagram.scenario_devices), e.g. ``tracker: !OracleTracker {...}``.
This module and ssm_diagram.scenario_devices are data only: they import no builder.
"""

import dataclasses as dc
from pathlib import Path
import types
import typing

from pydrake.common.yaml import yaml_dump_typed, yaml_load_data, yaml_load_typed
from pydrake.multibody.parsing import ModelDirective, ModelDirectives
import yaml

import robot_models
from ssm_diagram.scenario_devices import (
    LaserTracker,
    LcmBusParams,
    LcmRobot,
    SimRobot,
    check_model_url,
    check_package_xml,
    default_lcm_buses,
)
from ssm_diagram.timing import cap_path_seconds
from systems.config_checks import (
    Checks,
    Validation,
    boolean,
    in_range,
    non_negative,
    positive,
)
from systems.occlusion.floor import ENTRANCE, WALL, Floor
from systems.robot.circles import RobotTrackingParams
from systems.robot.interface_params import RobotInterfaceParams
from systems.ssm.params import SsmControllerParams
from systems.tracking.oracle import OracleTracker
from systems.world.people import PersonConfig

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
HARDWARE_SCENARIO_DIR = Path(__file__).resolve().parents[1] / "hardware" / "scenarios"
SCENARIO_DIRS = (SCENARIO_DIR, HARDWARE_SCENARIO_DIR)
"""Where shipped scenario names are looked up, in order: simulated, then hardware."""

MAX_DOCUMENT_BYTES = 1 << 20
"""A scenario document (file or override text) larger than this is refused unread."""
MAX_DOCUMENT_NODES = 100_000
"""A document with more YAML nodes than this once its aliases are expanded is refused."""


def _static_trial_people() -> list[PersonConfig]:
    # The mannequin is pushed along y at x = 0 from 5 m toward the rail to
    # y = 1.6 m (0.95 m from the TCP's line, inside the contact threshold) and
    # back: four approach events (§7, §9).
    return [
        PersonConfig(
            id=1,
            kind="mannequin",
            start_time=2.0,
            waypoints=[[0.0, 5.0], [0.0, 1.6], [0.0, 5.0]],
            speeds=[1.0, 1.0],
            dwells=[1.5, 2.0],
            acceleration=1.5,
            repeat=4,
        )
    ]


def _nominal_interface() -> RobotInterfaceParams:
    arm = [robot_models.NOMINAL_ARM_POSITIONS[name] for name in robot_models.JOINT_NAMES[1:]]
    return RobotInterfaceParams(nominal_arm_positions=arm)


def _guarded_floor() -> Floor:
    # The NIST cell's floor (Floor()'s, open on every edge) with the strip behind each rail
    # column walled off from 0.4 m behind the column (x = +-3.05 m) to the floor's edge, for
    # |y| <= 0.5 m: the wedge that each column hides from the scanner across the cell is then
    # closed (docs/occluded_space.md). Every other edge is an entrance.
    e, w = ENTRANCE, WALL
    return Floor(
        vertices=[
            [-4.5, -1.25],
            [4.5, -1.25],
            [4.5, -0.5],
            [3.05, -0.5],
            [3.05, 0.5],
            [4.5, 0.5],
            [4.5, 4.5],
            [-4.5, 4.5],
            [-4.5, 0.5],
            [-3.05, 0.5],
            [-3.05, -0.5],
            [-4.5, -0.5],
        ],
        edges=[e, e, w, w, w, e, e, e, w, w, w, e],
        blind_area_reason="the wedges behind the rail columns, closed by the walls behind them",
    )


def _section9_ssm() -> SsmControllerParams:
    # §9 prints S = 2.15 m, which is eq. (1) with C = C_H (see SsmControllerParams).
    return SsmControllerParams(robot_margin_in_separation=False)


@dc.dataclass
class Verdict:
    """How a trial is judged: the robot must not move below the contact threshold (else fail),
    and the run must test that (else inconclusive; experiments.trial.events: trial_verdict)."""

    # A robot point slower than this counts as at rest (m/s).
    moving_speed: float = 0.02
    # Approach events whose edges are less than this apart are one event (s).
    merge_gap: float = 0.5
    # A run with a stop issued in more than this share of its samples is inconclusive: it shows
    # the controller stopping the robot, hardly the robot moving near people. 0.9 sits above
    # every shipped trial that completes a task cycle (the §9 trial has a stop issued in 52 % of
    # its samples, NIST's dynamic trials up to 61 %, standing_in_path_2p0, a person standing in
    # the robot's path, 72 %) and below a robot held all along, as with a scanner moved without
    # its registration (100 %).
    max_stop_issued_fraction: float = 0.9

    CHECKS: typing.ClassVar[Checks] = (
        positive("moving_speed"),
        non_negative("merge_gap"),
        in_range("max_stop_issued_fraction", low=0.0, high=1.0),
    )

    def validate(self, where: str = "verdict") -> None:
        """Raises ValueError naming the offending field."""
        Validation(self, where).finish()


@dc.dataclass
class Visualization:
    """Meshcat settings."""

    # How often the SSM display publishes to Meshcat (Hz).
    publish_rate_hz: float = 30.0
    # Whether the display draws the human circles (inner and outer radii).
    show_human_circles: bool = True
    # Whether the display draws the robot circles (inner and outer radii).
    show_robot_circles: bool = True

    CHECKS: typing.ClassVar[Checks] = (
        positive("publish_rate_hz"),
        boolean("show_human_circles", "show_robot_circles"),
    )

    def validate(self, where: str = "visualization") -> None:
        """Raises ValueError naming the offending field."""
        Validation(self, where).finish()


def _directives_text(directives) -> str:
    return yaml_dump_typed(ModelDirectives(directives=list(directives)))


@dc.dataclass
class Scenario:
    """Everything one SSM run needs. Defaults: the §9 static ISO 13855 trial."""

    # The scenario's name, as summaries and plots show it.
    name: str = "static_iso13855"
    # One line saying what the scenario is.
    description: str = "NISTIR 7851 §9 static ISO 13855 trial (K_H = 2.0 m/s, S = 2.15 m)"
    # How long the run is simulated (s).
    duration: float = 50.0
    # The cell as Drake model directives (add_model, add_weld, add_frame, ...; Drake's
    # examples/hardware_sim format): the robot, the workcell and every other model, welded
    # where they stand. Default: the NIST cell (robot_models/nist_cell.dmd.yaml). Model files
    # are package://ssm_models/ URLs, package:// URLs of package_xml's packages, or local
    # files (file://...); nothing is downloaded.
    directives: list[ModelDirective] = dc.field(default_factory=robot_models.nist_cell_directives)
    # The package.xml files of the packages the directives name besides ssm_models.
    package_xml: list[str] = dc.field(default_factory=list)
    # The MultibodyPlant's discrete time step (s).
    plant_time_step: float = 0.004
    # Transport delays are realised as discrete delay lines at this resolution (s).
    delay_resolution: float = 0.004
    # The latency of the command link from the SSM controller to the robot interface (s).
    command_link_latency: float = 0.02
    # The rate at which the exported signals are logged (Hz).
    log_rate_hz: float = 100.0
    # The robot, by YAML tag: !SimRobot (simulated) or !LcmRobot (on the LCM bus).
    robot: SimRobot | LcmRobot = dc.field(default_factory=SimRobot)
    # The LCM buses by name, for the devices on LCM.
    lcm_buses: dict[str, LcmBusParams] = dc.field(default_factory=default_lcm_buses)
    # The robot-tracking task: the robot circles of §4 (systems.robot.circles).
    robot_tracking: RobotTrackingParams = dc.field(default_factory=RobotTrackingParams)
    # The robot SSM interface of §6 and its motion task (systems.robot.interface_params).
    interface: RobotInterfaceParams = dc.field(default_factory=_nominal_interface)
    # The SSM controller of §5 (systems.ssm.params).
    ssm: SsmControllerParams = dc.field(default_factory=_section9_ssm)
    # The human tracker, by YAML tag: !LaserTracker (the scanners and the tracker of §3) or
    # !OracleTracker (ground truth).
    tracker: OracleTracker | LaserTracker = dc.field(default_factory=LaserTracker)
    # The floor people can reach: its polygon, and which edges are walls, fences or entrances
    # (systems.occlusion.floor; docs/occluded_space.md). The §9 cell's is walled behind the
    # rail columns; ``floor: {edges: []}`` makes every edge an entrance (the open cell).
    floor: Floor = dc.field(default_factory=_guarded_floor)
    # The people in the cell and their paths (systems.world.people).
    people: list[PersonConfig] = dc.field(default_factory=_static_trial_people)
    # How the trial is judged.
    verdict: Verdict = dc.field(default_factory=Verdict)
    # The Meshcat display's settings.
    visualization: Visualization = dc.field(default_factory=Visualization)

    def __eq__(self, other) -> bool:
        # Drake's ModelDirective has no ==: the directives compare as the YAML they dump to.
        if type(other) is not type(self):
            return NotImplemented
        return _directives_text(self.directives) == _directives_text(other.directives) and all(
            getattr(self, f.name) == getattr(other, f.name)
            for f in dc.fields(self)
            if f.name != "directives"
        )

    CHECKS: typing.ClassVar[Checks] = (
        non_negative("duration", "command_link_latency"),
        positive("plant_time_step", "delay_resolution", "log_rate_hz"),
    )

    def validate(self, where: str = "scenario") -> None:
        """Raises ValueError naming the offending field (e.g. ``scenario.ssm.reaction_time``)."""
        v = Validation(self, where)
        v.collect("package_xml", lambda path: check_package_xml(self.package_xml, path))
        for k, directive in enumerate(self.directives):
            if directive.add_model is not None:
                v.collect(
                    f"directives[{k}].add_model.file",
                    lambda path, file=directive.add_model.file: check_model_url(
                        file, path, self.package_xml
                    ),
                )
        names = [d.add_model.name for d in self.directives if d.add_model is not None]
        if self.robot.model not in names:
            v.fail(
                "robot.model",
                f"the name of a model the directives add (one of {names})",
                value=self.robot.model,
            )
        parts = (
            "robot",
            "robot_tracking",
            "interface",
            "ssm",
            "tracker",
            "floor",
            "verdict",
            "visualization",
        )
        for name in parts:
            v.include(name)
        for name, bus in self.lcm_buses.items():
            v.include(f"lcm_buses.{name}", bus)
        if v.ok("ssm", "interface"):
            # The reachable speed of eq. (1) would underestimate how fast the robot gets.
            v.require(
                self.ssm.robot_acceleration >= self.interface.acceleration,
                "ssm.robot_acceleration",
                f">= {where}.interface.acceleration ({self.interface.acceleration!r} m/s^2)",
                value=self.ssm.robot_acceleration,
                why="below it, the reachable speed underestimates how fast the robot gets",
            )
        window = getattr(self.ssm.strategy, "cap_window", None)
        if window is not None and v.ok():
            # A cap sent within the path may still be in force: the stop test must cover it.
            path = cap_path_seconds(self)
            v.require(
                window >= path,
                "ssm.strategy.cap_window",
                f">= the speed cap's path, {path:.3f} s",
                value=window,
                why="command link, interface poll and the robot position path; "
                "ssm_diagram.timing: cap_path_seconds",
            )
        seen = set()
        for index, person in enumerate(self.people):
            v.include(f"people[{index}]", person)
            v.require(
                person.id not in seen,
                f"people[{index}].id",
                "unique among the people",
                value=person.id,
            )
            seen.add(person.id)
            if v.ok("floor"):
                crossing = self.floor.crossing_segments(person.waypoints)
                v.require(
                    not crossing,
                    f"people[{index}].waypoints",
                    "a path that crosses no wall or fence of the floor",
                    value=[person.waypoints[i : i + 2] for i in crossing],
                    why="nobody comes into the cell but through an entrance "
                    "(docs/occluded_space.md)",
                )
        if v.ok("tracker"):
            # More confirmed people than the tracked_objects port holds make the tracker
            # unhealthy, and the robot would stay stopped with all of them in the cell.
            laser = isinstance(self.tracker, LaserTracker)
            v.require(
                self.tracker.max_objects >= len(self.people),
                "tracker.tracker.max_objects" if laser else "tracker.max_objects",
                f">= the number of people ({len(self.people)})",
                value=self.tracker.max_objects,
                why="a tracker with more people than max_objects is unhealthy: the robot stops",
            )
        v.finish()


def resolve_scenario_path(name_or_file: str) -> Path:
    """A shipped scenario name (``static_iso13855``, ``loopback``) or a path to a YAML file."""
    path = Path(name_or_file)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.exists():
            raise FileNotFoundError(f"scenario file {path} does not exist")
        return path
    for folder in SCENARIO_DIRS:
        shipped = folder / f"{name_or_file}.yaml"
        if shipped.exists():
            return shipped
    raise FileNotFoundError(
        f"no scenario named {name_or_file!r}; shipped: "
        f"{', '.join(shipped_scenarios(hardware=True))}"
    )


def shipped_scenarios(*, hardware: bool = False) -> list[str]:
    """Names of the shipped simulated scenarios (with hardware=True, the hardware ones too)."""
    folders = SCENARIO_DIRS if hardware else (SCENARIO_DIR,)
    return sorted({p.stem for folder in folders for p in folder.glob("*.yaml")})


def quoted(value, limit: int = 60) -> str:
    """repr(value), cut to `limit` characters: error messages never quote a whole document."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_document(text: str, where: str) -> None:
    """Refuses a YAML document that is too big, malformed, or an alias bomb, before expanding it.

    The aliases are counted on the composed node graph, where each anchored
    node exists once, so the check itself never expands anything.
    """
    if len(text.encode()) > MAX_DOCUMENT_BYTES:
        raise ValueError(f"{where}: document larger than {MAX_DOCUMENT_BYTES} bytes")
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise ValueError(f"{where}: not valid YAML: {problem}{at}") from None
    sizes: dict[int, int] = {}

    def expanded(node) -> int:
        key = id(node)
        if key not in sizes:
            sizes[key] = MAX_DOCUMENT_NODES + 1  # a cycle counts as too big
            children = 0
            if isinstance(node, yaml.SequenceNode):
                children = sum(expanded(child) for child in node.value)
            elif isinstance(node, yaml.MappingNode):
                children = sum(expanded(k) + expanded(v) for k, v in node.value)
            sizes[key] = min(1 + children, MAX_DOCUMENT_NODES + 1)
        return sizes[key]

    if root is not None and expanded(root) > MAX_DOCUMENT_NODES:
        raise ValueError(
            f"{where}: more than {MAX_DOCUMENT_NODES} YAML nodes once its aliases are expanded"
        )


def check_fields(data, schema, where: str = "scenario") -> None:
    """Raises ValueError naming the full path of the first key the schema does not know."""
    if isinstance(data, dict) and dc.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        for key, value in data.items():
            if key == "_tag":
                continue
            if key not in hints:
                known = ", ".join(sorted(hints))
                raise ValueError(f"{where}.{key}: unknown field (known: {known})")
            check_fields(value, hints[key], f"{where}.{key}")
        return
    if dc.is_dataclass(schema):
        raise ValueError(
            f"{where}: expected a mapping of {schema.__name__} fields, not {quoted(data)}"
        )
    if schema in (float, int) and (isinstance(data, bool) or not isinstance(data, int | float)):
        raise ValueError(f"{where}: expected a number, not {quoted(data)}")
    if schema is bool and not isinstance(data, bool):
        raise ValueError(f"{where}: expected true or false, not {quoted(data)}")
    if schema is str and not isinstance(data, str):
        raise ValueError(f"{where}: expected a string, not {quoted(data)}")
    origin = typing.get_origin(schema)
    args = typing.get_args(schema)
    if origin in (types.UnionType, typing.Union) and isinstance(data, dict):
        tag = data.get("_tag", "")
        tag = tag if isinstance(tag, str) else ""
        for member in args:
            if getattr(member, "__name__", None) == tag.lstrip("!"):
                check_fields(data, member, where)
                return
        names = ", ".join(f"!{getattr(m, '__name__', m)}" for m in args)
        raise ValueError(f"{where}: needs one of the tags {names}, not {tag or 'no tag'!r}")
    if origin in (types.UnionType, typing.Union) and all(dc.is_dataclass(m) for m in args):
        raise ValueError(f"{where}: expected a tagged mapping, not {quoted(data)}")
    if origin is list and not isinstance(data, list):
        raise ValueError(f"{where}: expected a list, not {quoted(data)}")
    if origin is dict and not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping, not {quoted(data)}")
    if origin is list and isinstance(data, list) and args:
        for index, item in enumerate(data):
            check_fields(item, args[0], f"{where}[{index}]")
    if origin is dict and isinstance(data, dict) and len(args) == 2:
        for key, item in data.items():
            check_fields(item, args[1], f"{where}.{key}")


def _device_union(schema) -> tuple | None:
    """The member types of a union of device dataclasses (None for any other type)."""
    if typing.get_origin(schema) not in (types.UnionType, typing.Union):
        return None
    members = tuple(m for m in typing.get_args(schema) if m is not type(None))
    return members if members and all(dc.is_dataclass(m) for m in members) else None


def tag_devices(data, schema, current=None):
    """Gives every device mapping in data (as yaml_load_data reads it) its ``_tag``.

    A mapping where the schema is a union of device types and that carries no tag takes the
    tag of the device it will be loaded over (``current``, from the defaults or the scenario
    so far), so an untagged override merges into that device. Returns data, changed in place.
    """
    members = _device_union(schema)
    if members is not None and isinstance(data, dict):
        if "_tag" not in data and type(current) in members:
            data["_tag"] = "!" + type(current).__name__
        member = next((m for m in members if "!" + m.__name__ == data.get("_tag")), None)
        if member is not None:
            tag_devices(data, member, current if type(current) is member else None)
        return data
    if dc.is_dataclass(schema) and isinstance(data, dict):
        hints = typing.get_type_hints(schema)
        for key, value in data.items():
            if key in hints:
                tag_devices(value, hints[key], getattr(current, key, None))
        return data
    args = typing.get_args(schema)
    if typing.get_origin(schema) is list and isinstance(data, list) and args:
        known = current if isinstance(current, list) else []
        for index, value in enumerate(data):
            tag_devices(value, args[0], known[index] if index < len(known) else None)
    elif typing.get_origin(schema) is dict and isinstance(data, dict) and len(args) == 2:
        known = current if isinstance(current, dict) else {}
        for key, value in data.items():
            tag_devices(value, args[1], known.get(key))
    return data


class _TaggedDumper(yaml.SafeDumper):
    """Writes yaml_load_data's ``_tag`` keys back as YAML tags."""

    def represent_dict(self, data):
        tag = data.get("_tag")
        if isinstance(tag, str) and len(tag) > 1 and tag.startswith("!"):
            return self.represent_mapping(tag, {k: v for k, v in data.items() if k != "_tag"})
        return super().represent_dict(data)  # any other _tag is an ordinary (unknown) key


_TaggedDumper.add_representer(dict, _TaggedDumper.represent_dict)


def tagged_yaml(data) -> str:
    """YAML text of data as yaml_load_data reads it, with its ``_tag`` keys as tags."""
    return yaml.dump(data, Dumper=_TaggedDumper, sort_keys=False, allow_unicode=True, width=100)


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML with every device tag, so that the text loads back to the same
    scenario (``ssm-trial --print-config``)."""
    data = yaml_load_data(yaml_dump_typed(scenario))
    return tagged_yaml(tag_devices(data, Scenario, scenario))


def _load_over(text: str, defaults: Scenario, where: str) -> Scenario:
    """yaml_load_typed of text over defaults, untagged device mappings merged into the device
    they override."""
    check_document(text, where)
    data = yaml_load_data(text)
    if not isinstance(data, dict):
        raise TypeError(f"{where}: expected a YAML mapping, not {quoted(data)}")
    tag_devices(data, Scenario, defaults)
    check_fields(data, Scenario)
    return yaml_load_typed(
        schema=Scenario, data=tagged_yaml(data), defaults=defaults, retain_map_defaults=True
    )


def load_scenario(name_or_file: str | None = None, overrides: str | None = None) -> Scenario:
    """Loads the defaults, then a scenario file, then YAML override text; validates.

    Raises ValueError naming the field (``scenario.ssm.reaction_tme: unknown
    field``) for any bad document, and FileNotFoundError for a scenario that
    does not exist.
    """
    scenario = Scenario()
    source = "(defaults)"
    try:
        if name_or_file is not None:
            path = resolve_scenario_path(name_or_file)
            source = str(path)
            scenario = _load_over(path.read_text(), scenario, f"scenario file {path}")
        if overrides:
            source = "overrides"
            scenario = _load_over(overrides, scenario, "overrides")
    except (RuntimeError, TypeError, ValueError) as error:
        message = str(error)
        if message.startswith(("scenario", "overrides")):
            raise ValueError(message) from None
        # yaml_load_typed names the type but not always the field; our own
        # check_fields has already named unknown keys with their full path.
        first = message.splitlines()[0] if message else type(error).__name__
        raise ValueError(f"scenario {source}: {first[:300]}") from None
    scenario.validate()
    return scenario
