"""The scenario: one dataclass family describing a whole SSM run.

A scenario is loaded with ``pydrake.common.yaml.yaml_load_typed`` from a file,
then from override text, on top of the embedded defaults (which are NISTIR 7851
§9's static ISO 13855 trial). Devices are chosen per device by YAML tag, e.g.
``tracker: !OracleTracker {...}``.
"""



import dataclasses as dc
import math
from pathlib import Path
import types
import typing

from pydrake.common.yaml import yaml_load_data, yaml_load_typed

import robot_models
from ssm_diagram.hardware import LcmBusParams, LcmRobot, default_lcm_buses
from ssm_diagram.laser_tracking import LaserTracker
from systems.oracle_tracker import OracleTracker
from systems.people import PersonConfig
from systems.robot_circles import RobotTrackingParams
from systems.robot_interface import RobotInterfaceParams
from systems.ssm_controller import SsmControllerParams

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"


@dc.dataclass
class SimRobot:
    """Scenario tag !SimRobot: the MultibodyPlant robot with a simulated controller.

    status_rate_hz and status_latency model §4's position reports (53 Hz in
    App. C) and their TCP/IP link. The joint servo is computed-torque PD
    (inverse dynamics of the robot) with bandwidth servo_bandwidth (rad/s) and
    damping ratio servo_damping on every joint.
    """

    model_url: str = robot_models.ROBOT_URL
    status_rate_hz: float = 53.0
    status_latency: float = 0.02
    servo_bandwidth: float = 80.0
    servo_damping: float = 1.0

    def validate(self, where: str = "robot") -> None:
        """Raises ValueError naming the offending field."""
        if self.status_rate_hz <= 0:
            raise ValueError(f"{where}.status_rate_hz: must be > 0")
        if self.status_latency < 0:
            raise ValueError(f"{where}.status_latency: must be >= 0")
        for name in ("servo_bandwidth", "servo_damping"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{where}.{name}: must be > 0")
        check_model_url(self.model_url, f"{where}.model_url")


def check_model_url(url: str, where: str) -> Path:
    """The file a model URL names; raises ValueError naming the field if it does not exist.

    Only our own package and plain files are accepted: drake_models would be
    downloaded from the internet at run time.
    """
    prefix = f"package://{robot_models.PACKAGE_NAME}/"
    if url.startswith(prefix):
        path = robot_models.PACKAGE_DIR / url[len(prefix):]
    elif url.startswith("file://"):
        path = Path(url[len("file://"):])
    elif "://" in url:
        raise ValueError(f"{where}: {url!r} is not in package {robot_models.PACKAGE_NAME} "
                         "(only local models are allowed; nothing is downloaded)")
    else:
        path = Path(url)
    if not path.is_file():
        raise ValueError(f"{where}: model {url!r} not found (looked for {path})")
    return path


def _static_trial_people() -> list[PersonConfig]:
    # The mannequin is pushed along y at x = 0 from 5 m toward the rail to
    # y = 1.6 m (0.95 m from the TCP's line, inside the contact threshold) and
    # back: four approach events (§7, §9).
    return [PersonConfig(
        id=1, kind="mannequin", start_time=2.0,
        waypoints=[[0.0, 5.0], [0.0, 1.6], [0.0, 5.0]],
        speeds=[1.0, 1.0], dwells=[1.5, 2.0], acceleration=1.5, repeat=4)]


def _nominal_interface() -> RobotInterfaceParams:
    arm = [robot_models.NOMINAL_ARM_POSITIONS[name] for name in robot_models.JOINT_NAMES[1:]]
    return RobotInterfaceParams(nominal_arm_positions=arm)


def _section9_ssm() -> SsmControllerParams:
    # §9 prints S = 2.15 m, which is eq. (1) with C = C_H (see SsmControllerParams).
    return SsmControllerParams(robot_margin_in_separation=False)


@dc.dataclass
class Verdict:
    """How a trial is judged: the robot must not move below the contact threshold."""

    moving_speed: float = 0.02  # m/s; slower than this counts as at rest
    merge_gap: float = 0.5

    def validate(self, where: str = "verdict") -> None:
        """Raises ValueError naming the offending field."""
        if not self.moving_speed > 0:
            raise ValueError(f"{where}.moving_speed: must be > 0")
        if not self.merge_gap >= 0:
            raise ValueError(f"{where}.merge_gap: must be >= 0")


@dc.dataclass
class Visualization:
    """Meshcat settings."""

    publish_rate_hz: float = 30.0
    show_human_circles: bool = True
    show_robot_circles: bool = True

    def validate(self, where: str = "visualization") -> None:
        """Raises ValueError naming the offending field."""
        if self.publish_rate_hz <= 0:
            raise ValueError(f"{where}.publish_rate_hz: must be > 0")


@dc.dataclass
class Scenario:
    """Everything one SSM run needs. Defaults: the §9 static ISO 13855 trial."""

    name: str = "static_iso13855"
    description: str = "NISTIR 7851 §9 static ISO 13855 trial (K_H = 2.0 m/s, S = 2.15 m)"
    duration: float = 50.0
    workcell_url: str = robot_models.WORKCELL_URL
    plant_time_step: float = 0.004
    # Transport delays are realised as discrete delay lines at this resolution.
    delay_resolution: float = 0.004
    command_link_latency: float = 0.02
    log_rate_hz: float = 100.0
    robot: SimRobot | LcmRobot = dc.field(default_factory=SimRobot)
    lcm_buses: dict[str, LcmBusParams] = dc.field(default_factory=default_lcm_buses)
    robot_tracking: RobotTrackingParams = dc.field(default_factory=RobotTrackingParams)
    interface: RobotInterfaceParams = dc.field(default_factory=_nominal_interface)
    ssm: SsmControllerParams = dc.field(default_factory=_section9_ssm)
    tracker: OracleTracker | LaserTracker = dc.field(default_factory=LaserTracker)
    people: list[PersonConfig] = dc.field(default_factory=_static_trial_people)
    verdict: Verdict = dc.field(default_factory=Verdict)
    visualization: Visualization = dc.field(default_factory=Visualization)

    def validate(self) -> None:
        """Raises ValueError naming the offending field (e.g. ``scenario.ssm.reaction_time``)."""
        if not (self.duration >= 0 and math.isfinite(self.duration)):
            raise ValueError("scenario.duration: must be finite and >= 0")
        for name in ("plant_time_step", "delay_resolution", "log_rate_hz"):
            if getattr(self, name) <= 0:
                raise ValueError(f"scenario.{name}: must be > 0")
        if self.command_link_latency < 0:
            raise ValueError("scenario.command_link_latency: must be >= 0")
        check_model_url(self.workcell_url, "scenario.workcell_url")
        for name in ("robot", "robot_tracking", "interface", "ssm", "tracker", "verdict",
                     "visualization"):
            _validate_field(getattr(self, name), f"scenario.{name}")
        ids = [p.id for p in self.people]
        if len(set(ids)) != len(ids):
            raise ValueError("scenario.people: ids must be unique")
        for index, person in enumerate(self.people):
            person.validate(f"scenario.people[{index}]")


def _validate_field(value, where: str) -> None:
    try:
        value.validate(where)
    except TypeError:
        # Parameter classes whose validate() takes no location prefix.
        try:
            value.validate()
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None


def resolve_scenario_path(name_or_file: str) -> Path:
    """A shipped scenario name (``static_iso13855``) or a path to a YAML file."""
    path = Path(name_or_file)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.exists():
            raise FileNotFoundError(f"scenario file {path} does not exist")
        return path
    shipped = SCENARIO_DIR / f"{name_or_file}.yaml"
    if not shipped.exists():
        names = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml")))
        raise FileNotFoundError(f"no scenario named {name_or_file!r}; shipped: {names}")
    return shipped


def shipped_scenarios() -> list[str]:
    """Names of the scenario files that ship with the project."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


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
    if schema in (float, int) and (isinstance(data, bool) or not isinstance(data, int | float)):
        raise ValueError(f"{where}: expected a number, not {data!r}")
    if schema is bool and not isinstance(data, bool):
        raise ValueError(f"{where}: expected true or false, not {data!r}")
    if schema is str and not isinstance(data, str):
        raise ValueError(f"{where}: expected a string, not {data!r}")
    origin = typing.get_origin(schema)
    args = typing.get_args(schema)
    if origin in (types.UnionType, typing.Union) and isinstance(data, dict):
        tag = data.get("_tag", "")
        for member in args:
            if getattr(member, "__name__", None) == tag.lstrip("!"):
                check_fields(data, member, where)
                return
        names = ", ".join(f"!{getattr(m, '__name__', m)}" for m in args)
        raise ValueError(f"{where}: needs one of the tags {names}, not {tag or 'no tag'!r}")
    if origin is list and isinstance(data, list) and args:
        for index, item in enumerate(data):
            check_fields(item, args[0], f"{where}[{index}]")


def load_scenario(name_or_file: str | None = None, overrides: str | None = None) -> Scenario:
    """Loads the defaults, then a scenario file, then YAML override text; validates."""
    scenario = Scenario()
    try:
        if name_or_file is not None:
            path = resolve_scenario_path(name_or_file)
            check_fields(yaml_load_data(path.read_text()), Scenario)
            scenario = yaml_load_typed(schema=Scenario, filename=str(path), defaults=scenario,
                                       retain_map_defaults=True)
        if overrides:
            check_fields(yaml_load_data(overrides), Scenario)
            scenario = yaml_load_typed(schema=Scenario, data=overrides, defaults=scenario,
                                       retain_map_defaults=True)
    except (RuntimeError, TypeError, ValueError) as error:
        if str(error).startswith("scenario."):
            raise
        # yaml_load_typed names the type but not always the field; our own
        # check_fields has already named unknown keys with their full path.
        raise ValueError(f"scenario {name_or_file or '(defaults)'}: {error}") from None
    scenario.validate()
    return scenario
