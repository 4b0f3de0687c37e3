"""The campaign's shadow families: people who use the cell's static laser shadows.

The shadows come from the scenario's own geometry (experiments.campaign.shadows on the
``!LaserTracker``'s simulated scanners' backgrounds against the cell's obstacles, within the
walls of the scenario's floor), found once per geometry and kept. No path that crosses a wall
or fence of the floor is kept (FloorMismatchError when no draw keeps off them). A person is hidden when both of their legs, as the simulated people place them
(systems.world.people), are hidden from every scanner. Each family draws a path around one
shadow cast by an obstacle and keeps the first draw that hides the person where the family
says (at most MAX_ATTEMPTS draws, then the best one); the times at which the person is hidden
are in the draws (``hidden_s``), checked on the simulated path every HIDDEN_DT:

* ``shadow_stand``: in from the edge, across the shadow's long axis into it, standing there
  long enough for the robot to run its whole rail, and out;
* ``shadow_dash``: appears hidden in the shadow (after the background is recorded), waits, then
  dashes out toward the robot's nearer rail end at up to K_H and a_h, a pause, and out;
* ``shadow_walk_through``: walks across the shadow from one side to the other, hidden while
  inside it;
* ``shadow_swap``: two people start hidden at two spots of one shadow and swap places, one
  along the shadow, the other around it through the open floor, then both leave;
* ``shadow_from_outside``: walks in from beyond the tracker's monitored region along a shadow
  that runs out of the cell, so that no scanner sees them on the way, stands, then steps toward
  the robot and leaves.

Design: docs/campaign.md (the shadow families).
"""

import dataclasses as dc
import math

import numpy as np

from experiments.campaign import shadows as sh
from ssm_diagram.coverage import scanner_backgrounds
from systems.occlusion.floor import Floor
from systems.world.cell_obstacles import footprints
from systems.world.people import PathTrajectory, PersonConfig, leg_positions

SHADOW_FAMILIES = (
    "shadow_stand",
    "shadow_dash",
    "shadow_walk_through",
    "shadow_swap",
    "shadow_from_outside",
)
SPACING = 0.05  # m, the shadow finder's grid
MIN_SHADOW_AREA = 0.05  # m², the least shadow (at a leg's clearance) a family uses
HIDDEN_DT = 0.02  # s, the step at which a path's hidden times are checked
MAX_ATTEMPTS = 40  # draws per person before the best one is kept
FACE_STEP = 1e-3  # m, the step that turns a person who appears standing to face a direction
OUTSIDE_MARGIN = 0.5  # m, how far beyond the monitored region shadow_from_outside starts
MIN_WALK_HIDDEN = 0.1  # s, the least hidden time of a walk through a shadow
MIN_SPEED = 0.8  # m/s, the slowest walker (their paths are long and must fit in the run)
LATEST_HIDING = 0.6  # the share of the run by which a family's hiding must have begun


@dc.dataclass(frozen=True)
class ShadowRegion:
    """One shadow and where in it a person fits (m, in R)."""

    shadow: sh.Shadow
    axis: np.ndarray  # the unit direction of its long axis, away from the obstacle casting it
    normal: np.ndarray  # the axis turned +90°
    standing: np.ndarray  # (N, 2) where a person facing across the axis, legs together, hides
    walking: np.ndarray  # (M, 2) where a walker along the axis hides whatever their stride


@dc.dataclass(frozen=True)
class ShadowCell:
    """The shadows of one cell geometry that can hide a person's legs."""

    views: tuple  # the scanners: (origin, increasing bearings, background ranges, max range)
    obstacles: tuple[np.ndarray, ...]  # the obstacles' polygons (K, 2) in the scan plane
    region: tuple[float, float, float, float]  # x_min, x_max, y_min, y_max (m, in R)
    leg_radius: float  # m
    regions: tuple[ShadowRegion, ...]  # cast by an obstacle, at least MIN_SHADOW_AREA


def _legs_hidden(cell_parts, points: np.ndarray, offsets) -> np.ndarray:
    """(N,) whether legs at points ± each offset are all hidden."""
    views, obstacles, radius = cell_parts
    legs = np.concatenate([points + sign * o for o in offsets for sign in (1.0, -1.0)])
    ok = sh.hidden_discs(legs, radius, views, obstacles)
    return np.all(ok.reshape(-1, len(points)), axis=0)


def _region(shadow: sh.Shadow, obstacles, cell_parts) -> ShadowRegion:
    points = shadow.points
    _, _, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    source = obstacles[shadow.obstacle].mean(axis=0)
    axis = vt[0] if vt[0] @ (points.mean(axis=0) - source) >= 0 else -vt[0]
    normal = _perpendicular(axis)
    person = PersonConfig()
    half = 0.5 * person.leg_spacing
    swing = 0.25 * person.stride_length  # the walker's largest fore-and-aft leg offset
    standing = _legs_hidden(cell_parts, points, [half * axis])
    walking = _legs_hidden(
        cell_parts, points, [half * normal + s * axis for s in (-swing, 0.0, swing)]
    )
    return ShadowRegion(shadow, axis, normal, points[standing], points[walking])


@dc.dataclass(frozen=True)
class Context:
    """What a shadow family needs of the trial drawn so far (all SI)."""

    cell: ShadowCell
    rail: float  # m, the rail's half length
    robot_speed: float  # m/s
    duration: float  # s
    earliest_start: float  # s, when the background has been recorded
    floor: Floor  # the scenario's: no path crosses its walls or fences
    monitored: tuple[float, float, float, float]  # the tracker's monitored region
    speed_max: float  # m/s, the envelope's fastest person (K_H)
    acceleration_max: float  # m/s², the envelope's sharpest change of speed (a_h)
    outside_speed_max: float  # m/s, an outside-envelope person's fastest
    outside_acceleration_max: float  # m/s², and sharpest


class FloorMismatchError(ValueError):
    """A family's people cannot be drawn on the scenario's floor (their paths would cross a
    wall or a fence)."""


_CELLS: dict[bytes, ShadowCell] = {}  # the cells found so far, by their geometry
MAX_CELLS = 8


def _key(*arrays) -> bytes:
    return b"|".join(np.asarray(a, float).tobytes() + repr(np.shape(a)).encode() for a in arrays)


def _cell(views, obstacles, region, floor_polygon, leg_radius: float) -> ShadowCell:
    found = sh.find_shadows(
        views, obstacles, region, SPACING, clearance=leg_radius, floor=floor_polygon
    )
    usable = [s for s in found if s.obstacle is not None and s.area >= MIN_SHADOW_AREA]
    parts = (views, obstacles, float(leg_radius))
    regions = tuple(_region(s, obstacles, parts) for s in usable)
    return ShadowCell(views, obstacles, region, float(leg_radius), regions)


def shadow_cell(
    tracker, solids, region, floor: Floor | None = None, leg_radius: float | None = None
) -> ShadowCell:
    """The person-sized shadows of the cell of a ``!LaserTracker`` with simulated scans within
    region (x_min, x_max, y_min, y_max): its scanners' backgrounds against the cell's obstacles
    (ssm_diagram.coverage.scanner_backgrounds) against the cell's `solids`
    (ssm_diagram.models.cell_solids), whose footprints in the scan planes are the obstacles.
    floor: the scenario's; with walls or fences, only floor inside them (and region within its
    bounds) holds shadows, since nobody reaches the far side of a wall. leg_radius: the
    people's (default PersonConfig's)."""
    views = scanner_backgrounds(tracker, solids)
    if views is None:
        raise ValueError("the shadow families need a !LaserTracker with !SimScans")
    views = tuple(views)
    obstacles = tuple(polygon for _, polygon in footprints(solids, tracker.scanners.values()))
    radius = PersonConfig().leg_radius if leg_radius is None else float(leg_radius)
    region = tuple(map(float, region))
    polygon = None
    if floor is not None and floor.barriers():
        polygon = floor.polygon()
        lo, hi = polygon.min(axis=0), polygon.max(axis=0)
        region = (
            max(region[0], float(lo[0])),
            min(region[1], float(hi[0])),
            max(region[2], float(lo[1])),
            min(region[3], float(hi[1])),
        )
    key = _key(
        *(part for view in views for part in (view[0], view[1], view[2], [view[3]])),
        *obstacles,
        region,
        [] if polygon is None else polygon,
        [radius],
    )
    if key not in _CELLS:
        if len(_CELLS) >= MAX_CELLS:
            _CELLS.pop(next(iter(_CELLS)))
        _CELLS[key] = _cell(views, obstacles, region, polygon, radius)
    return _CELLS[key]


def hidden_mask(config: PersonConfig, cell: ShadowCell, times) -> np.ndarray:
    """(T,) whether the person is present at each time with both legs hidden from every
    scanner of the cell."""
    path = PathTrajectory(config)
    legs, present = [], []
    for t in times:
        p, _, distance, heading = path.evaluate(float(t))
        legs.append(leg_positions(config, p, distance, heading))
        present.append(t >= config.start_time and not (config.leave_at_end and t > path.end_time))
    hidden = sh.hidden_discs(
        np.concatenate(legs), config.leg_radius, cell.views, cell.obstacles
    ).reshape(-1, 2)
    return np.all(hidden, axis=1) & np.array(present)


def sample_times(config: PersonConfig) -> np.ndarray:
    """The times at which hidden_mask checks a person's path (start to end, every HIDDEN_DT)."""
    end = PathTrajectory(config).end_time
    return config.start_time + HIDDEN_DT * np.arange(int((end - config.start_time) / HIDDEN_DT) + 1)


def intervals(times: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """The [first, last] sample times of each run of True in mask."""
    mask = np.asarray(mask, bool)
    change = np.flatnonzero(np.diff(np.concatenate(([False], mask, [False])).astype(int)))
    return [
        [float(times[a]), float(times[b - 1])]
        for a, b in zip(change[::2], change[1::2], strict=True)
    ]


def _perpendicular(v: np.ndarray) -> np.ndarray:
    return np.array([-v[1], v[0]])


def _inside(point, region, margin: float = 0.0) -> bool:
    x_min, x_max, y_min, y_max = region
    return (
        x_min + margin <= point[0] <= x_max - margin
        and y_min + margin <= point[1] <= y_max - margin
    )


def _clip(point, region, margin: float = 0.2) -> list[float]:
    x_min, x_max, y_min, y_max = region
    return [
        float(np.clip(point[0], x_min + margin, x_max - margin)),
        float(np.clip(point[1], y_min + margin, y_max - margin)),
    ]


def _side_point(rng, spot, normal, floor, toward=None) -> tuple[list[float], np.ndarray]:
    """A point 1 to 2 m from spot across the shadow (on the side of `toward` if given, else
    either, and on the floor), whose distance from spot makes a walker's legs meet there (a
    whole number of strides)."""
    stride = PersonConfig().stride_length
    sign = 1.0 if rng.random() < 0.5 else -1.0
    if toward is not None:
        sign = 1.0 if normal @ (np.asarray(toward) - spot) >= 0 else -1.0
    if not _inside(spot + sign * 1.5 * normal, floor, 0.2):
        sign = -sign
    length = stride * round(float(rng.uniform(1.0, 2.0)) / stride)
    return [float(v) for v in spot + sign * length * normal], sign * normal


def _edge_point(rng, near, floor) -> list[float]:
    """A point at the floor's edge on the side of `near` (the way in and out)."""
    x_min, x_max, _, y_max = floor
    x = (x_max if near[0] >= 0 else x_min) - float(rng.uniform(0.2, 0.7)) * np.sign(near[0] or 1)
    return [float(x), float(rng.uniform(0.5, 0.6 * y_max))]


def _robot_target(rng, rail: float, near) -> list[float]:
    """A point in front of the rail at the robot's end nearer `near`."""
    end = math.copysign(rail, near[0] if near[0] else 1.0)
    return [float(end * rng.uniform(0.5, 1.0)), float(rng.uniform(0.2, 0.8))]


def _snap_to_stride(start, end) -> list[float]:
    """end moved along start->end so that the distance is a whole number of strides (>= 1)."""
    stride = PersonConfig().stride_length
    start, end = np.asarray(start, float), np.asarray(end, float)
    d = end - start
    length = float(np.hypot(*d))
    steps = max(1, round(length / stride))
    return [float(v) for v in start + d * (steps * stride / length)]


def _pick_region(rng, cell: ShadowCell, need: str, edge_only: bool = False) -> ShadowRegion:
    """A shadow with room for a person (`need`: "standing" or "walking"), by area."""
    choices = [
        r
        for r in cell.regions
        if len(getattr(r, need)) and (r.shadow.reaches_edge or not edge_only)
    ] or list(cell.regions)
    weights = np.array([r.shadow.area for r in choices])
    return choices[int(rng.choice(len(choices), p=weights / weights.sum()))]


def _one(rng, spots: np.ndarray) -> np.ndarray:
    return spots[int(rng.integers(len(spots)))]


def _near_rail(spots: np.ndarray, rail: float, share: float = 0.3) -> np.ndarray:
    """The share of spots nearest the robot's rail (the segment y = 0, |x| <= rail)."""
    d = np.hypot(spots[:, 0] - np.clip(spots[:, 0], -rail, rail), spots[:, 1])
    keep = max(1, int(share * len(spots)))
    return spots[np.argsort(d)[:keep]]


def _motion(rng, ctx: Context, outside: bool, fast: bool) -> tuple[float, float]:
    """(acceleration, dash speed): a dash is at 1.5 m/s up to K_H and 3 m/s² up to a_h, or
    beyond them for the outside-envelope person; other moves at 1.5 to 3 m/s²."""
    if not fast:
        return float(rng.uniform(1.5, 3.0)), 0.0
    top = ctx.outside_acceleration_max if outside else ctx.acceleration_max
    acceleration = float(rng.uniform(3.0, top))
    if outside:
        return acceleration, float(
            rng.uniform(np.nextafter(ctx.speed_max, np.inf), ctx.outside_speed_max)
        )
    return acceleration, float(rng.uniform(1.5, ctx.speed_max))


def _draw(rng, family: str, ctx: Context, speed: float, outside: bool):
    """One candidate: (waypoints, speeds, dwells, acceleration, the times it must be hidden)."""
    cell = ctx.cell
    outer = family == "shadow_from_outside"
    region = _pick_region(rng, cell, "walking" if outer else "standing", edge_only=outer)
    axis, normal = region.axis, region.normal
    spots = region.standing if len(region.standing) else region.shadow.points
    cycle = 4.0 * ctx.rail / ctx.robot_speed + 1.0  # s, one round trip of the rail
    if family == "shadow_stand":
        spot = _one(rng, _near_rail(spots, ctx.rail, 0.1))
        edge = _edge_point(rng, spot, cell.region)
        side, _ = _side_point(rng, spot, normal, cell.region, toward=edge)
        edge = _snap_to_stride(side, edge)
        acceleration, _ = _motion(rng, ctx, outside, fast=False)
        waypoints = [edge, side, [float(v) for v in spot], side, edge]
        dwell = float(rng.uniform(1.0, 1.5)) * cycle
        return waypoints, [speed] * 4, [0.0, dwell, 0.0, 0.0], acceleration, ("dwell", 1)
    if family == "shadow_dash":
        spot = _one(rng, _near_rail(spots, ctx.rail, 0.5))
        facing = normal if rng.random() < 0.5 else -normal
        first = [float(v) for v in spot - FACE_STEP * facing]
        target = _robot_target(rng, ctx.rail, spot)
        edge = _edge_point(rng, spot, cell.region)
        acceleration, dash = _motion(rng, ctx, outside, fast=True)
        wait = float(rng.uniform(0.5, max(0.6, 0.4 * ctx.duration)))
        waypoints = [first, [float(v) for v in spot], target, edge]
        dwells = [wait, float(rng.uniform(0.0, 1.0)), 0.0]
        return waypoints, [speed, dash, speed], dwells, acceleration, ("dwell", 0)
    if family == "shadow_walk_through":
        spot = _one(rng, region.shadow.points)
        angle = float(rng.uniform(np.radians(20.0), np.radians(90.0)))
        angle *= 1.0 if rng.random() < 0.5 else -1.0
        direction = math.cos(angle) * axis + math.sin(angle) * normal
        reach = float(rng.uniform(1.0, 2.5))
        a = _clip(spot - reach * direction, cell.region)
        b = _clip(spot + reach * direction, cell.region)
        edge = _edge_point(rng, b, cell.region)
        acceleration, _ = _motion(rng, ctx, outside, fast=False)
        return [a, b, edge], [speed] * 2, [0.0, 0.0], acceleration, ("any", MIN_WALK_HIDDEN)
    if family == "shadow_from_outside":
        spot = _one(rng, region.walking if len(region.walking) else spots)
        x_min, x_max, _, _ = ctx.monitored
        beyond = (x_max if axis[0] >= 0 else x_min) + math.copysign(OUTSIDE_MARGIN, axis[0])
        reach = (beyond - spot[0]) / axis[0] if abs(axis[0]) > 1e-6 else 3.0
        entry = [float(v) for v in spot + reach * axis]
        stand = _snap_to_stride(entry, spot)
        target = _robot_target(rng, ctx.rail, spot)
        acceleration, dash = _motion(rng, ctx, outside, fast=True)
        dwells = [float(rng.uniform(1.0, 5.0)), float(rng.uniform(0.0, 1.0)), 0.0]
        waypoints = [entry, stand, target, _edge_point(rng, spot, cell.region)]
        return waypoints, [speed, dash, speed], dwells, acceleration, ("until_dwell_end", 0)
    raise ValueError(f"family must be one of {SHADOW_FAMILIES}, not {family!r}")


def _required(config: PersonConfig, requirement, times: np.ndarray) -> np.ndarray:
    """(T,) the times the family hides the person: ("dwell", k) the dwell at waypoints[k+1];
    ("until_dwell_end", k) from the start to that dwell's end; ("any", s) none, but at least
    s seconds in all (scored apart)."""
    kind, value = requirement
    if kind == "any":
        return np.zeros(len(times), bool)
    segments = PathTrajectory(config).segments
    t0, *_, t_move, dwell, _ = segments[value]
    begin = t0 + t_move if kind == "dwell" else config.start_time
    return (times >= begin + 1e-9) & (times <= t0 + t_move + dwell - 1e-9)


def _evaluate(person_id: int, start: float, path, requirement, ctx: Context, attempt: int):
    """(config, draws, score) of one candidate path (waypoints, speeds, dwells, acceleration);
    score >= 0 when the person is hidden where the requirement says."""
    waypoints, speeds, dwells, acceleration = path
    config = PersonConfig(
        id=person_id,
        kind="walker",
        start_time=start,
        leave_at_end=True,
        waypoints=waypoints,
        speeds=speeds,
        dwells=dwells,
        acceleration=acceleration,
    )
    times = sample_times(config)
    mask = hidden_mask(config, ctx.cell, times)
    required = _required(config, requirement, times)
    late = LATEST_HIDING * ctx.duration
    if ctx.floor.crossing_segments(waypoints):  # through a wall: never kept
        score = -math.inf
    elif requirement[0] == "any":
        score = float(np.sum(mask & (times <= ctx.duration)) * HIDDEN_DT) - requirement[1]
    elif required.any() and times[required][0] <= late:
        score = -float(np.sum(required & ~mask)) * HIDDEN_DT
    else:  # hiding too late for the run: the earlier the better
        score = -1e3 - float(times[required][0] if required.any() else times[-1])
    draws = {
        "speed_mps": max(speeds),
        "acceleration_mps2": acceleration,
        "start_time_s": start,
        "waypoints": waypoints,
        "speeds_mps": speeds,
        "dwells_s": dwells,
        "hidden_s": intervals(times, mask),
        "must_hide_s": intervals(times, required),
        "attempts": attempt + 1,
    }
    return config, draws, score


def _person(rng, person_id: int, family: str, ctx: Context, speed: float, outside: bool, start):
    """(config, draws, score) of the first candidate that hides the person as required (else
    the best of MAX_ATTEMPTS)."""
    best = None
    for attempt in range(MAX_ATTEMPTS):
        *path, requirement = _draw(rng, family, ctx, speed, outside)
        candidate = _evaluate(person_id, start, path, requirement, ctx, attempt)
        if best is None or candidate[2] > best[2]:
            best = candidate
        if candidate[2] >= 0:
            break
    if best[2] == -math.inf:
        raise FloorMismatchError(f"{family}: no path of {MAX_ATTEMPTS} draws keeps off the walls")
    return best


def shadow_people(
    rng: np.random.Generator, family: str, count: int, ctx: Context, outside: bool
) -> list[tuple[PersonConfig, dict]]:
    """The people of a shadow family: count of them (shadow_swap: a pair); outside: the
    first person is the outside-envelope one (faster than K_H)."""
    if family not in SHADOW_FAMILIES:
        raise ValueError(f"family must be one of {SHADOW_FAMILIES}, not {family!r}")
    if family == "shadow_swap":
        return _swap(rng, ctx, outside)
    people = []
    for k in range(count):
        speed = _speed(rng, ctx, outside and k == 0)
        start = float(
            rng.uniform(ctx.earliest_start, max(ctx.earliest_start + 0.01, 0.5 * ctx.duration))
        )
        config, draws, _ = _person(rng, k + 1, family, ctx, speed, outside and k == 0, start)
        people.append((config, draws))
    return people


def _speed(rng, ctx: Context, outside: bool) -> float:
    if outside:
        return float(rng.uniform(np.nextafter(ctx.speed_max, np.inf), ctx.outside_speed_max))
    return float(rng.uniform(MIN_SPEED, ctx.speed_max))


def _swap_draw(rng, ctx: Context, speeds, start: float):
    """Two people's waypoints and dwells: hidden at two spots of one shadow, then swapping."""
    cell = ctx.cell
    region = _pick_region(rng, cell, "standing")
    axis, normal = region.axis, region.normal
    spots = region.standing if len(region.standing) >= 2 else region.shadow.points
    order = np.argsort(spots @ axis)
    near = spots[order[int(rng.integers(max(1, len(order) // 3)))]]
    far = spots[order[len(order) - 1 - int(rng.integers(max(1, len(order) // 3)))]]
    facing = normal if rng.random() < 0.5 else -normal
    wait = float(rng.uniform(0.5, max(0.6, 0.3 * ctx.duration)))
    around, _ = _side_point(rng, 0.5 * (near + far), normal, cell.region)
    stay = float(rng.uniform(0.5, 3.0))
    first = [
        [float(v) for v in near - FACE_STEP * facing],
        [float(v) for v in near],
        [float(v) for v in far],
        _edge_point(rng, far, cell.region),
    ]
    second = [
        [float(v) for v in far - FACE_STEP * facing],
        [float(v) for v in far],
        around,
        [float(v) for v in near],
        _edge_point(rng, near, cell.region),
    ]
    acceleration = float(rng.uniform(1.5, 3.0))
    return (
        (first, [speeds[0]] * 3, [wait, stay, 0.0]),
        (second, [speeds[1]] * 4, [wait, 0.0, stay, 0.0]),
        acceleration,
    )


def _swap(rng, ctx: Context, outside: bool) -> list[tuple[PersonConfig, dict]]:
    """shadow_swap's pair: both hidden while they wait, then each walks to the other's spot."""
    speeds = [_speed(rng, ctx, outside), _speed(rng, ctx, False)]
    latest = max(ctx.earliest_start + 0.01, 0.3 * ctx.duration)
    start = float(rng.uniform(ctx.earliest_start, latest))
    best = None
    for attempt in range(MAX_ATTEMPTS):
        first, second, acceleration = _swap_draw(rng, ctx, speeds, start)
        pair = [
            _evaluate(k + 1, start, (*path, acceleration), ("dwell", 0), ctx, attempt)
            for k, path in enumerate((first, second))
        ]
        score = min(candidate[2] for candidate in pair)
        if best is None or score > best[0]:
            best = (score, pair)
        if score >= 0:
            break
    if best[0] == -math.inf:
        raise FloorMismatchError(
            f"shadow_swap: no pair of {MAX_ATTEMPTS} draws keeps off the walls"
        )
    return [(config, draws) for config, draws, _ in best[1]]
