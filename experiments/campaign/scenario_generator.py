"""Seeded random SSM scenarios for the safety campaign (experiments.campaign.command).

Each scenario is the embedded defaults with a random cell situation on top, all drawn from
``numpy.random.default_rng(seed)``: the same seed always gives the same scenario, whatever the
strategy the campaign then applies (experiments.campaign.trials).

* the robot speed, uniform in [0.5, 2.0] m/s, its rail, start position and task (§9's
  back-and-forth or a pick-and-place cycle between two random stations);
* the controller's C: C = C_H + C_R or C = C_H (the §9 arithmetic); the mode and the strategy
  are the campaign's;
* 1 to 3 people of one path family (``straight_approach``, ``crossing``, ``passing_by``,
  ``pass_then_turn``, ``stop_and_stand``, ``column_shadow``, ``stand_then_step``, and the
  shadow families of experiments.campaign.shadow_families, which use the laser shadows the
  cell's scanners and obstacles leave), at speeds up to K_H = 2.0 m/s, except in a share
  ``outside_share`` of the trials, whose first person is faster (up to 2.8 m/s) and which are
  flagged ``outside_envelope``; everyone enters once the laser tracker's background has been
  recorded, and nobody's path crosses a wall or fence of the scenario's floor;
* the tracker: the oracle, with Gaussian position noise of up to 3 cm in half of the trials,
  or the laser tracker if the caller asks for it.

Design: docs/campaign.md (what each draw covers and why, family by family).
"""

import dataclasses as dc

import numpy as np

from experiments.campaign import shadow_families
from experiments.campaign.shadow_families import SHADOW_FAMILIES, FloorMismatchError
from ssm_diagram.models import cell_solids, scenario_models
from ssm_diagram.scenario import Scenario, load_scenario
from ssm_diagram.scenario_devices import LaserTracker
from systems.occlusion.floor import Floor
from systems.robot.interface_params import BackAndForth, PickAndPlace
from systems.ssm.strategies import Directional
from systems.tracking.oracle import OracleTracker
from systems.world.people import PersonConfig

FAMILIES = (
    "straight_approach",
    "crossing",
    "passing_by",
    "pass_then_turn",
    "stop_and_stand",
    "column_shadow",
    "stand_then_step",
    *SHADOW_FAMILIES,
)
TASKS = ("BackAndForth", "PickAndPlace")
K_H = 2.0  # m/s, the ISO 13855 walking speed: the design envelope's fastest person
OUTSIDE_SPEED_MAX = 2.8  # m/s, the fastest person of an outside-envelope trial
A_H = (
    Directional().human_acceleration
)  # m/s², the envelope's sharpest turn (what !Directional assumes)
OUTSIDE_ACCELERATION_MAX = 6.0  # m/s², the sharpest turn of an outside-envelope person
OUTSIDE_SHARE = 0.1  # the default share of trials with a person faster than K_H
ROBOT_SPEEDS = (0.5, 2.0)  # m/s
COLUMN_X = 2.5  # m, columns A and B carry the rail at x = ∓2.5 m, y = 0
MIN_PERSON_SPEED = 0.3  # m/s
MAX_TRACKER_NOISE = 0.03  # m, standard deviation of the oracle's position noise
NOISE_TO_Z_D = 3.0  # the controller's Z_d is this many noise standard deviations
LASER_MONITORED_REGION = (-5.5, 5.5, -4.0, 5.5)  # m, the laser tracker's, out to the cell edge
LASER_PROTECTED_REGION = (-5.0, 5.0, -3.0, 5.0)  # m, and the floor the people walk on
BACKGROUND_SLACK = 0.05  # s, between the background's last frame and the first person
MAX_FLOOR_DRAWS = 50  # draws of a person whose path crosses a wall before the family gives up


@dc.dataclass
class GeneratedScenario:
    """A scenario and the random draws that made it (for the campaign's table)."""

    seed: int
    scenario: Scenario
    family: str
    outside_envelope: bool
    draws: dict


def _near_rail_point(rng: np.random.Generator, rail: float) -> list[float]:
    """A point the robot's circles can come close to: over the rail's span, in front of it."""
    return [float(rng.uniform(-rail - 0.5, rail + 0.5)), float(rng.uniform(0.2, 1.8))]


def _edge_point(rng: np.random.Generator) -> list[float]:
    """A point at the edge of the cell (4.3 to 5 m from the rail centre, in front of it)."""
    angle = rng.uniform(0.15 * np.pi, 0.85 * np.pi)
    radius = rng.uniform(4.3, 5.0)
    return [float(radius * np.cos(angle)), float(radius * np.sin(angle))]


def _path(
    rng: np.random.Generator, family: str, rail: float, outside: bool = False
) -> tuple[list, list, float]:
    """(waypoints, dwells, acceleration) of one person of the family; outside: the
    outside-envelope person (turns up to OUTSIDE_ACCELERATION_MAX)."""
    side = 1.0 if rng.random() < 0.5 else -1.0
    acceleration = float(rng.uniform(1.5, 3.0))
    if family == "straight_approach":
        edge, near = _edge_point(rng), _near_rail_point(rng, rail)
        return [edge, near, edge], [float(rng.uniform(0.0, 1.0)), 0.0], acceleration
    if family == "crossing":
        x0, x1 = (float(rng.uniform(-rail - 0.5, rail + 0.5)) for _ in range(2))
        return [[x0, 4.8], [x1, -2.8]], [0.0], acceleration
    if family == "passing_by":
        y = float(rng.uniform(0.8, 3.0))
        return [[-4.8 * side, y], [4.8 * side, y]], [0.0], acceleration
    if family == "pass_then_turn":
        y = float(rng.uniform(1.5, 3.0))
        x_turn = float(rng.uniform(-rail, rail))
        near = [x_turn + side * float(rng.uniform(0.0, 0.5)), float(rng.uniform(0.2, 0.8))]
        waypoints = [[-4.8 * side, y], [x_turn, y], near, [4.8 * side, y]]
        dwells = [0.0, float(rng.uniform(0.0, 1.5)), 0.0]
        sharpest = OUTSIDE_ACCELERATION_MAX if outside else A_H
        return waypoints, dwells, float(rng.uniform(3.0, sharpest))
    if family == "stop_and_stand":
        edge, near = _edge_point(rng), _near_rail_point(rng, rail)
        return [edge, near, edge], [float(rng.uniform(2.0, 8.0)), 0.0], acceleration
    if family == "column_shadow":
        hidden = [side * 4.8, float(rng.uniform(-0.3, 0.3))]
        stand = [
            side * float(rng.uniform(COLUMN_X - 1.2, COLUMN_X + 0.35)),
            float(rng.uniform(0.35, 1.0)),
        ]
        return [hidden, stand, hidden], [float(rng.uniform(0.0, 4.0)), 0.0], acceleration
    if family == "stand_then_step":
        edge = _edge_point(rng)
        stand = [float(rng.uniform(-rail - 0.5, rail + 0.5)), float(rng.uniform(1.3, 2.6))]
        step = [stand[0] + float(rng.uniform(-0.5, 0.5)), float(rng.uniform(0.2, 0.8))]
        dwells = [float(rng.uniform(1.0, 6.0)), float(rng.uniform(0.0, 1.5)), 0.0]
        sharpest = OUTSIDE_ACCELERATION_MAX if outside else A_H
        return [edge, stand, step, edge], dwells, float(rng.uniform(3.0, sharpest))
    raise ValueError(f"family must be one of {FAMILIES}, not {family!r}")


def random_person(
    rng: np.random.Generator,
    person_id: int,
    family: str,
    rail: float,
    duration: float,
    outside: bool = False,
    earliest_start: float = 0.0,
) -> tuple[PersonConfig, dict]:
    """One person of the family; returns (config, draws). outside: faster than K_H;
    earliest_start: when the person may enter at the earliest (s)."""
    if outside:
        speed = float(rng.uniform(np.nextafter(K_H, np.inf), OUTSIDE_SPEED_MAX))
    else:
        speed = float(rng.uniform(MIN_PERSON_SPEED, K_H))
    start = float(rng.uniform(earliest_start, max(earliest_start + 0.01, 0.5 * duration)))
    waypoints, dwells, acceleration = _path(rng, family, rail, outside)
    person = PersonConfig(
        id=person_id,
        kind="walker",
        start_time=start,
        leave_at_end=True,
        waypoints=waypoints,
        speeds=[speed] * (len(waypoints) - 1),
        dwells=dwells,
        acceleration=acceleration,
    )
    return person, {
        "speed_mps": speed,
        "acceleration_mps2": acceleration,
        "start_time_s": start,
        "waypoints": waypoints,
        "dwells_s": dwells,
    }


def floor_person(
    rng: np.random.Generator,
    person_id: int,
    family: str,
    rail: float,
    duration: float,
    floor: Floor,
    outside: bool = False,
    earliest_start: float = 0.0,
) -> tuple[PersonConfig, dict]:
    """random_person, drawn again (up to MAX_FLOOR_DRAWS times) while its path crosses a wall
    or fence of `floor`; raises FloorMismatchError when no draw keeps off them. On a floor
    without walls the first draw is the person."""
    for _ in range(MAX_FLOOR_DRAWS):
        person, draws = random_person(
            rng, person_id, family, rail, duration, outside, earliest_start
        )
        if not floor.crossing_segments(person.waypoints):
            return person, draws
    raise FloorMismatchError(f"{family}: no path of {MAX_FLOOR_DRAWS} draws keeps off the walls")


def background_recorded(tracker: LaserTracker) -> float:
    """When the first person may enter (s): once the ``!LaserTracker``'s background has been
    recorded (LaserTracker.background_recorded_at), and BACKGROUND_SLACK."""
    return tracker.background_recorded_at() + BACKGROUND_SLACK


def shadow_context(
    tracker: LaserTracker,
    solids,
    rail: float,
    robot_speed: float,
    duration: float,
    floor: Floor,
) -> shadow_families.Context:
    """What the shadow families draw from: the shadows that the scanners of `tracker` see
    behind the cell's `solids` (ssm_diagram.models.cell_solids) on the laser
    tracker's floor (within the scenario's `floor`'s walls), the robot's rail and speed, and
    the design envelope."""
    return shadow_families.Context(
        cell=shadow_families.shadow_cell(tracker, solids, LASER_PROTECTED_REGION, floor),
        rail=rail,
        robot_speed=robot_speed,
        duration=float(duration),
        earliest_start=background_recorded(tracker),
        floor=floor,
        monitored=LASER_MONITORED_REGION,
        speed_max=K_H,
        acceleration_max=A_H,
        outside_speed_max=OUTSIDE_SPEED_MAX,
        outside_acceleration_max=OUTSIDE_ACCELERATION_MAX,
    )


def _task(rng: np.random.Generator, rail: float) -> tuple[BackAndForth | PickAndPlace, dict]:
    if rng.random() < 0.5:
        return BackAndForth(), {"task": "BackAndForth"}
    a = float(rng.uniform(-rail, -0.3 * rail))
    b = float(rng.uniform(0.3 * rail, rail))
    dwell = float(rng.uniform(0.5, 2.0))
    task = PickAndPlace(station_a=a, station_b=b, dwell=dwell)
    return task, {"task": "PickAndPlace", "station_a_m": a, "station_b_m": b, "dwell_s": dwell}


def _class_draws(rng: np.random.Generator, outside_share: float) -> tuple[str, bool]:
    """The first draws of every seed: its family and whether it lies outside the envelope."""
    return str(rng.choice(FAMILIES)), bool(rng.random() < outside_share)


def trial_class(seed: int, outside_share: float = OUTSIDE_SHARE) -> tuple[str, bool]:
    """(family, outside_envelope) of a seed, as generate() draws them, without the scenario."""
    return _class_draws(np.random.default_rng(seed), outside_share)


OPEN_CELL_REASON = "the campaign's open cell: its column shadows are part of what it tests"
# The families whose people reach the columns' shadows from beyond the columns: they run in the
# open cell, where those shadows reach the floor's edge (docs/campaign.md).
OPEN_CELL_FAMILIES = ("column_shadow", *SHADOW_FAMILIES)


def open_cell(floor: Floor) -> Floor:
    """`floor` with every edge an entrance (docs/occluded_space.md: open and closed cells)."""
    return dc.replace(floor, edges=[], blind_area_reason=OPEN_CELL_REASON)


def generate(
    seed: int,
    duration: float = 12.0,
    tracker: str = "oracle",
    *,
    outside_share: float = OUTSIDE_SHARE,
    family: str | None = None,
    invalid: bool = False,
    floor: Floor | None = None,
    base: str | None = None,
) -> GeneratedScenario:
    """The scenario of one seed (module docstring; docs/campaign.md).

    tracker: "oracle" (ground truth with latency and the drawn noise) or "laser" (the shipped
    laser pipeline, with tracker regions widened to the cell's 5 m edge). family: the family
    to draw from (default: drawn too). invalid: a test hook of the campaign's error path; the
    first person gets a negative speed, so the scenario's own validation refuses it here.
    floor: the scenario's floor (default the embedded cell's, walled behind the columns, or
    for OPEN_CELL_FAMILIES, whose people come into the columns' shadows from beyond them, that
    floor with every edge an entrance, `open_cell`); no person's
    path crosses its walls or fences, and a family that cannot keep off them raises
    FloorMismatchError (a ValueError). base: the scenario each trial starts from, a shipped
    name or a file (default: the embedded defaults, the NIST cell): its cell (directives,
    scanners, floor) and everything the draws do not set.
    """
    if tracker not in ("oracle", "laser"):
        raise ValueError(f"tracker must be 'oracle' or 'laser', not {tracker!r}")
    if not duration > 0:
        raise ValueError(f"duration must be > 0, not {duration!r}")
    if not 0.0 <= outside_share <= 1.0:
        raise ValueError(f"outside_share must be in [0, 1], not {outside_share!r}")
    if family is not None and family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, not {family!r}")
    rng = np.random.default_rng(seed)
    drawn_family, outside = _class_draws(rng, outside_share)
    family = drawn_family if family is None else family
    speed = float(rng.uniform(*ROBOT_SPEEDS))
    rail = 1.0 if speed <= 1.0 else 2.0
    start_position = float(rng.uniform(-rail, rail))
    margin_in_s = bool(rng.random() < 0.5)
    task, task_draws = _task(rng, rail)
    noise = float(rng.uniform(0.0, MAX_TRACKER_NOISE)) if rng.random() < 0.5 else 0.0
    scenario = load_scenario(base)
    cell_tracker = scenario.tracker  # the cell's scanners, whatever tracker the trial uses
    if floor is not None:
        scenario.floor = floor
    elif family in OPEN_CELL_FAMILIES:
        scenario.floor = open_cell(scenario.floor)
    earliest = background_recorded(cell_tracker)  # the same people with either tracker
    ssm = scenario.ssm
    ssm.robot_margin_in_separation = margin_in_s
    ssm.robot_speed = speed
    ssm.max_robot_speed = speed
    ssm.brake_speed = "measured"
    ssm.robot_acceleration = scenario.interface.acceleration
    interface = scenario.interface
    interface.programmed_speed = speed
    interface.rail_min, interface.rail_max = -rail, rail
    interface.start_position = start_position
    interface.task = task
    if tracker == "oracle":
        scenario.tracker = OracleTracker(position_noise=noise, seed=int(seed) % (1 << 31))
        ssm.sensor_uncertainty = NOISE_TO_Z_D * noise
    else:
        noise = 0.0
        scenario.tracker.tracker.monitored_region = list(LASER_MONITORED_REGION)
        scenario.tracker.tracker.protected_region = list(LASER_PROTECTED_REGION)
    count = int(rng.integers(1, 4))
    people, person_draws = [], []
    if family in SHADOW_FAMILIES:
        solids = cell_solids(scenario_models(scenario))
        context = shadow_context(cell_tracker, solids, rail, speed, duration, scenario.floor)
        drawn = shadow_families.shadow_people(rng, family, count, context, outside)
    else:
        drawn = [
            floor_person(
                rng, k + 1, family, rail, duration, scenario.floor, outside and k == 0, earliest
            )
            for k in range(count)
        ]
    for person, draws in drawn:
        people.append(person)
        person_draws.append(draws)
    if invalid:
        people[0].speeds[0] = -1.0
    scenario.people = people
    scenario.duration = float(duration)
    scenario.name = f"random_{seed}"
    scenario.description = f"random SSM scenario, seed {seed}, {family}"
    scenario.validate()
    draws = {
        "family": family,
        "outside_envelope": outside,
        "robot_speed_mps": speed,
        "rail_half_length_m": rail,
        "start_position_m": start_position,
        "robot_margin_in_separation": margin_in_s,
        **task_draws,
        "tracker": tracker,
        "tracker_noise_m": noise,
        "people": person_draws,
    }
    return GeneratedScenario(
        seed=seed, scenario=scenario, family=family, outside_envelope=outside, draws=draws
    )
