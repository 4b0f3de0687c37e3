"""Seeded random SSM scenarios for the safety campaign (experiments/safety_campaign.py).

Each scenario is the embedded defaults with a random cell situation on top:

* the mode: static (ISO 13855 K_H, either C = C_H as §9 prints or C = C_H + C_R) or dynamic
  (measured speeds, either C; brake terms at the measured speed);
* the robot speed, uniform in [0.5, 2.0] m/s, on a rail long enough to reach it (±1 m up to
  1 m/s, ±2 m above), from a random start position; the controller's cap is that speed;
* 1 to 3 people, each on one of four paths, at a speed up to K_H = 2.0 m/s, entering at a
  random time in the first half of the run:

  - ``straight``: from the edge of the cell straight to a point near the rail and out again;
  - ``crossing``: across the whole cell in front of the robot, at a random distance;
  - ``stop_and_stand``: in to a point near the rail, standing there 2 to 8 s, and out;
  - ``column_shadow``: from behind column A or B (x = ±2.5 m) along the rail line toward the
    robot, standing, and back: the approach the scanners at the column bases see worst.

The tracker is the oracle (ground truth with the laser pipeline's latency) unless the caller
asks for the laser tracker. The same seed always gives the same scenario.
"""

import dataclasses as dc

import numpy as np

from ssm_diagram.scenario import Scenario, load_scenario
from systems.oracle_tracker import OracleTracker
from systems.people import PersonConfig

PATH_KINDS = ("straight", "crossing", "stop_and_stand", "column_shadow")
MODES = ("static", "dynamic")
K_H = 2.0  # m/s, the ISO 13855 walking speed: no generated person is faster
ROBOT_SPEEDS = (0.5, 2.0)  # m/s
COLUMN_X = 2.5  # m, columns A and B carry the rail at x = ∓2.5 m, y = 0
MIN_PERSON_SPEED = 0.3  # m/s


@dc.dataclass
class GeneratedScenario:
    """A scenario and the random draws that made it (for the campaign's report)."""

    seed: int
    scenario: Scenario
    draws: dict


def _near_rail_point(rng: np.random.Generator, rail: float) -> list[float]:
    """A point the robot's circles can come close to: over the rail's span, in front of it."""
    return [float(rng.uniform(-rail - 0.5, rail + 0.5)), float(rng.uniform(0.2, 1.8))]


def _edge_point(rng: np.random.Generator) -> list[float]:
    """A point at the edge of the cell (4.3 to 5 m from the rail centre, in front of it)."""
    angle = rng.uniform(0.15 * np.pi, 0.85 * np.pi)
    radius = rng.uniform(4.3, 5.0)
    return [float(radius * np.cos(angle)), float(radius * np.sin(angle))]


def random_person(
    rng: np.random.Generator, person_id: int, rail: float, duration: float
) -> tuple[PersonConfig, dict]:
    """One person on a random path; returns (config, draws)."""
    kind = str(rng.choice(PATH_KINDS))
    speed = float(rng.uniform(MIN_PERSON_SPEED, K_H))
    start = float(rng.uniform(0.3, max(0.31, 0.5 * duration)))
    if kind == "straight":
        edge, near = _edge_point(rng), _near_rail_point(rng, rail)
        waypoints, dwells = [edge, near, edge], [float(rng.uniform(0.0, 1.0)), 0.0]
    elif kind == "crossing":
        y = float(rng.uniform(0.3, 3.0))
        side = 1.0 if rng.random() < 0.5 else -1.0
        waypoints, dwells = [[-4.8 * side, y], [4.8 * side, y]], [0.0]
    elif kind == "stop_and_stand":
        edge, near = _edge_point(rng), _near_rail_point(rng, rail)
        waypoints, dwells = [edge, near, edge], [float(rng.uniform(2.0, 8.0)), 0.0]
    else:  # column_shadow
        side = 1.0 if rng.random() < 0.5 else -1.0
        hidden = [side * 4.8, float(rng.uniform(-0.3, 0.3))]
        stand = [
            side * float(rng.uniform(COLUMN_X - 1.2, COLUMN_X + 0.35)),
            float(rng.uniform(0.35, 1.0)),
        ]
        waypoints, dwells = [hidden, stand, hidden], [float(rng.uniform(0.0, 4.0)), 0.0]
    segments = len(waypoints) - 1
    person = PersonConfig(
        id=person_id,
        kind="walker",
        start_time=start,
        leave_at_end=True,
        waypoints=waypoints,
        speeds=[speed] * segments,
        dwells=dwells,
    )
    return person, {
        "path": kind,
        "speed_mps": speed,
        "start_time_s": start,
        "waypoints": waypoints,
        "dwells_s": dwells,
    }


def generate(seed: int, duration: float = 12.0, tracker: str = "oracle") -> GeneratedScenario:
    """The scenario of one seed: mode, robot speed and rail, people (module docstring).

    tracker: "oracle" (ground truth with latency) or "laser" (the shipped laser pipeline, with
    tracker regions widened to the cell's 5 m edge).
    """
    if tracker not in ("oracle", "laser"):
        raise ValueError(f"tracker must be 'oracle' or 'laser', not {tracker!r}")
    if not duration > 0:
        raise ValueError(f"duration must be > 0, not {duration!r}")
    rng = np.random.default_rng(seed)
    mode = str(rng.choice(MODES))
    speed = float(rng.uniform(*ROBOT_SPEEDS))
    rail = 1.0 if speed <= 1.0 else 2.0
    start_position = float(rng.uniform(-rail, rail))
    margin_in_s = bool(rng.random() < 0.5)
    scenario = load_scenario(None)
    ssm = scenario.ssm
    ssm.mode = mode
    ssm.robot_margin_in_separation = margin_in_s
    if mode == "static":
        ssm.robot_speed = speed
    else:
        ssm.robot_speed = min(speed, 0.5)
        ssm.max_robot_speed = speed
        ssm.brake_speed = "measured"
    ssm.robot_acceleration = scenario.interface.acceleration
    interface = scenario.interface
    interface.programmed_speed = speed
    interface.rail_min, interface.rail_max = -rail, rail
    interface.start_position = start_position
    if tracker == "oracle":
        scenario.tracker = OracleTracker()
    else:
        scenario.tracker.tracker.monitored_region = [-5.5, 5.5, -4.0, 5.5]
        scenario.tracker.tracker.protected_region = [-5.0, 5.0, -3.0, 5.0]
    count = int(rng.integers(1, 4))
    people, person_draws = [], []
    for k in range(count):
        person, draws = random_person(rng, k + 1, rail, duration)
        people.append(person)
        person_draws.append(draws)
    scenario.people = people
    scenario.duration = float(duration)
    scenario.name = f"random_{seed}"
    scenario.description = f"random SSM scenario, seed {seed}"
    scenario.validate()
    draws = {
        "mode": mode,
        "robot_speed_mps": speed,
        "rail_half_length_m": rail,
        "start_position_m": start_position,
        "robot_margin_in_separation": margin_in_s,
        "tracker": tracker,
        "people": person_draws,
    }
    return GeneratedScenario(seed=seed, scenario=scenario, draws=draws)
