"""The speed-and-separation-monitoring (SSM) controller of NISTIR 7851 §5.

Equation (1) of the report, with its brake model::

    S = K_H (T_R + T_B) + K_R T_R + B + C,   B = K_R² / 2A,  T_B = K_R / A,  C = C_H + C_R

is computed here in the generalised ISO/TS 15066 form::

    S_p = S_h + S_r + S_s + C + Z_d + Z_r
    S_h = K_H (T_R + T_B),  S_r = K_R T_R,  S_s = B (brake model) or K_R T_s (linear model)

Equation (1) is the brake model with Z_d = Z_r = 0. The module has three layers:

* pure, vectorised numpy functions (`separation_distance`, `brake_terms`, `circle_radii`,
  `contact_quantities`);
* `SsmControllerCore`, a plain class that turns one tracker vector and one robot-circles vector
  (layouts in `systems.formats`) into an `SsmDecision`, with the stop latch held explicitly in a
  `LatchState` that can be round-tripped through a vector;
* `SsmController`, a thin Drake LeafSystem that runs the core in a periodic discrete update and
  keeps the latch and the whole decision in discrete state.

A note on the §9 figure of 2.15 m: the report's printed arithmetic adds only 0.9 m for C, although
eq. (1) defines C = C_H + C_R = 1.15 m. With C = C_H + C_R the §9 static parameters give
S = 2.40 m (the sum of the §5 outer radii); 2.15 m is what they give with C_R = 0.

Distances are centre-to-centre distances between a tracked object's centre and a robot circle's
centre; the circles' `radius` fields are not used (C_H and C_R are the allowances for body size and
position uncertainty, as in the report).

Occlusion-aware SSM (NISTIR 7851 §3 and Appendix A: the report detects the regions its scanners
cannot see but has "not yet designed an interface to pass this information to the SSM
controller"). With an ``occlusion_regions`` input (systems/occlusion.py format) and
``occlusion_aware`` on, every occluded region that counts is a *virtual human*:

* It stands at the region's point nearest each robot circle (distance 0 when the circle centre is
  inside the region) and moves toward that circle at K_H = ``human_speed`` (the static worst case,
  whatever the mode: nobody can measure the speed of what nobody sees). Its S per circle is
  `separation_distance(human_speed, K_R)` with the circle's K_R of the mode (static: robot_speed;
  dynamic: the measured circle speed), and its margin is distance - S.
* Static (background) and dynamic regions both count, and so do the regions of a header with
  valid = 0 (the detector's fallback packs the whole protected area as one dynamic region).
* Ownership rule: a *dynamic* region whose vertices all lie within (track radius +
  ``occlusion_owner_margin``) of a confirmed track's centre is that person's own shadow (the gap
  between their legs, the slivers behind each leg) and is not a second person; it does not count.
  A person hidden behind another makes a region that reaches outside the first person's circle,
  so it still counts (and a region only partly inside a circle counts whole). Static regions
  never belong to anybody.
* A negative virtual margin stops the robot with reason OCCLUSION, unless a real margin is also
  negative (then SEPARATION). The stop latches like every stop, and the release needs the virtual
  margins >= resume_hysteresis as well; the slow zone looks at them too.
* Faults of the occlusion input: no input yet or an all-zero vector (a primed delay line) is
  STARTUP; a malformed vector (size, NaN, counts, vertex counts, kinds) is INVALID_INPUT; a stamp
  older than ``track_timeout`` is STALE_TRACKS (the regions come from the same scans as the
  tracks, over the same link, and are as stale as stale tracks would be); valid = 0 with no region
  at all (no trustworthy result and nothing to go by) is OCCLUSION. Faulted virtual margins are
  unknown (NaN).
* ``occlusion_aware`` off ignores the input entirely, as NISTIR 7851 did (its stamp included).

The virtual humans appear in the ``occlusion_margins`` port (region slot × circle) and, when one of
them limits, in ``limiting_pair`` with human slot max_objects + region slot and human id
VIRTUAL_STATIC_ID (-2) or VIRTUAL_DYNAMIC_ID (-3).

Port sentinel convention (the LeafSystem's output ports only; the core and the pure functions use
real inf and NaN): every value written to a port is finite. +inf is written as +SENTINEL (1e9),
and -inf or NaN ("unknown") as -SENTINEL, so that a margin that cannot be computed reads as
violated. `from_port()` maps them back.
"""

import dataclasses
import logging
import math
import time
import typing

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems import formats
from systems.formats import Command, StopReason
from systems.occlusion import DYNAMIC, REGION_HEADER, REGIONS_HEADER, STATIC

VIRTUAL_STATIC_ID = -2.0
"""limiting_pair human id of a virtual human in a static occluded region."""
VIRTUAL_DYNAMIC_ID = -3.0
"""limiting_pair human id of a virtual human in a dynamic occluded region."""

_logger = logging.getLogger(__name__)

SENTINEL = 1e9
"""Port stand-in for +inf (as +SENTINEL) and for -inf/NaN, i.e. unknown (as -SENTINEL)."""

MODES = ("static", "dynamic")
STOPPING_MODELS = ("brake", "linear")
BRAKE_SPEEDS = ("measured", "programmed")

# Comparisons of accumulated float times (e.g. 50 * 0.02 against 1.0) use this slack.
_TIME_EPSILON = 1e-9


@dataclasses.dataclass
class SsmControllerParams:
    """Parameters of the SSM controller. Defaults are the NISTIR 7851 §9 static trial.

    All values are SI (m, s, m/s, m/s²).
    """

    mode: str = "static"
    """"static": fixed speeds human_speed and robot_speed; "dynamic": measured speeds."""
    human_speed: float = 2.0
    """K_H in static mode (ISO 13855 worst case)."""
    robot_speed: float = 0.5
    """K_R in static mode: the programmed robot speed."""
    reaction_time: float = 0.41
    """T_R: time to detect a human and issue a stop (including robot position latency)."""
    deceleration: float = 5.0
    """A: worst-case deceleration, brake model."""
    human_margin: float = 0.9
    """C_H: region around the human."""
    robot_margin: float = 0.25
    """C_R: region around each robot circle."""
    robot_margin_in_separation: bool = True
    """Whether C = C_H + C_R in S (eq. 1 as written, the safe default), or C = C_H only, which
    is the sum NISTIR 7851 §9 prints: 2.15 m. With C = C_H + C_R the §9 values give 2.40 m.
    C_R always enters the contact threshold C_R + C_H."""
    sensor_uncertainty: float = 0.0
    """Z_d: position uncertainty of the human sensing."""
    robot_uncertainty: float = 0.0
    """Z_r: position uncertainty of the robot."""
    stopping_model: str = "brake"
    """"brake": S_s = K_R²/2A, T_B = K_R/A; "linear": S_s = K_R T_s, T_B = T_s."""
    stopping_time: float = 0.0
    """T_s, used by the "linear" stopping model (must then be > 0)."""
    brake_speed: str = "measured"
    """Dynamic mode: whether the brake terms use the "measured" or the "programmed" robot speed."""
    human_speed_floor: float = 0.0
    """Dynamic mode: lower bound on the measured human speed."""
    resume_hysteresis: float = 0.1
    """After a stop, every margin must be at least this before the dwell starts."""
    resume_dwell: float = 1.0
    """After a stop, margins must stay clear (and no fault) this long before RESUME."""
    slow_margin: float = 0.0
    """0 disables the slow zone; else SLOW whenever not stopping and some margin < slow_margin."""
    slow_speed_limit: float = 0.25
    """Speed limit sent with SLOW."""
    period: float = 0.02
    """Controller period."""
    max_future_stamp: float = 0.05
    """Inputs stamped further than this ahead of the controller's clock are refused."""
    track_timeout: float = 0.25
    """Tracker output older than this stops the robot (STALE_TRACKS)."""
    robot_timeout: float = 0.25
    """Robot circles older than this stop the robot (STALE_ROBOT)."""
    contact_floor: bool = True
    """Never take S below the contact threshold C_H + C_R. In dynamic mode with C = C_H (the
    §9 arithmetic), S of a pair at rest is C_H = 0.9 m < 1.15 m, so without this floor the
    robot may resume while a person is inside the contact threshold, which §7 defines as a
    failure. False reproduces that behaviour."""
    occlusion_aware: bool = True
    """With an occlusion_regions input: occluded regions are virtual humans (module docstring).
    False ignores that input (NISTIR 7851 as built)."""
    occlusion_owner_max_radius: float = 0.36
    """The largest track radius that can own a region (a two-leg person's radius); larger
    (coasting, one-leg) radii are capped to it."""
    occlusion_owner_margin: float = 0.06
    """A dynamic occluded region within (track radius + this) of a track's centre is that
    person's own shadow. The tracker's leg radius: its person radius covers the leg centres and
    one leg radius, and a leg's own shadow slivers reach about one more."""

    def validate(self) -> "SsmControllerParams":
        """Raises ValueError naming the first bad field; returns self."""
        choices = {"mode": MODES, "stopping_model": STOPPING_MODELS, "brake_speed": BRAKE_SPEEDS}
        for name, allowed in choices.items():
            value = getattr(self, name)
            if not isinstance(value, str) or value not in allowed:
                raise ValueError(f"SsmControllerParams.{name} = {value!r} is not one of {allowed}")
        for field in dataclasses.fields(self):
            if field.type in (bool, "bool") and not isinstance(getattr(self, field.name), bool):
                raise ValueError(
                    f"SsmControllerParams.{field.name} = {getattr(self, field.name)!r} is not a "
                    "bool")
        positive = ("human_speed", "deceleration", "period", "track_timeout", "robot_timeout")
        for field in dataclasses.fields(self):
            if field.name in choices or field.type in (bool, "bool"):
                continue
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(  # noqa: TRY004 - a config error, reported like the others
                    f"SsmControllerParams.{field.name} = {value!r} is not a number")
            if not math.isfinite(value):
                raise ValueError(f"SsmControllerParams.{field.name} = {value!r} is not finite")
            if field.name in positive:
                if value <= 0:
                    raise ValueError(f"SsmControllerParams.{field.name} = {value!r} must be > 0")
            elif value < 0:
                raise ValueError(f"SsmControllerParams.{field.name} = {value!r} must be >= 0")
        if self.stopping_model == "linear" and self.stopping_time <= 0:
            raise ValueError(
                "SsmControllerParams.stopping_time must be > 0 with the linear stopping model "
                "(0 would assume the robot stops instantly)"
            )
        return self


# ---------------------------------------------------------------------------------------------
# Pure functions. Every argument broadcasts like numpy; scalars give 0-d arrays.


def brake_terms(K_R, params: SsmControllerParams) -> tuple[np.ndarray, np.ndarray]:
    """Returns (T_B, S_s) for a robot stopping from speed K_R.

    brake model: T_B = K_R / A, S_s = B = K_R² / 2A; linear model: T_B = T_s, S_s = K_R T_s.
    """
    K_R = np.asarray(K_R, dtype=float)
    if params.stopping_model == "brake":
        return K_R / params.deceleration, K_R**2 / (2.0 * params.deceleration)
    return np.full_like(K_R, params.stopping_time), K_R * params.stopping_time


def _brake_speed(K_R, params: SsmControllerParams) -> np.ndarray:
    """The robot speed the brake terms use: K_R, except dynamic mode with brake_speed "programmed"
    (NISTIR §9's dynamic equation), which uses the programmed robot_speed."""
    K_R = np.asarray(K_R, dtype=float)
    if params.mode == "dynamic" and params.brake_speed == "programmed":
        return np.full_like(K_R, params.robot_speed)
    return K_R


class Radii(typing.NamedTuple):
    """The §5 display circles (robot outer + human outer = S for the same pair)."""

    robot_inner: np.ndarray
    robot_outer: np.ndarray
    human_inner: np.ndarray
    human_outer: np.ndarray


def circle_radii(K_H, K_R, params: SsmControllerParams) -> Radii:
    """§5 circle radii for human speed K_H and robot speed K_R (broadcast together).

    robot inner C_R, robot outer K_R T_R + S_s + C_R + Z_r; human inner C_H, human outer
    K_H (T_R + T_B) + C_H + Z_d. The human outer radius depends on T_B, i.e. on the robot speed.
    """
    K_H, K_R = np.broadcast_arrays(np.asarray(K_H, float), np.asarray(K_R, float))
    T_B, S_s = brake_terms(_brake_speed(K_R, params), params)
    p = params
    return Radii(
        robot_inner=np.full_like(K_R, p.robot_margin),
        robot_outer=K_R * p.reaction_time + S_s + robot_separation_margin(p) + p.robot_uncertainty,
        human_inner=np.full_like(K_H, p.human_margin),
        human_outer=K_H * (p.reaction_time + T_B) + p.human_margin + p.sensor_uncertainty,
    )


def apply_contact_floor(separations, params: SsmControllerParams) -> np.ndarray:
    """S, raised to the contact threshold C_H + C_R when params.contact_floor is set."""
    if not params.contact_floor:
        return np.asarray(separations, dtype=float)
    return np.maximum(separations, params.human_margin + params.robot_margin)


def robot_separation_margin(params: SsmControllerParams) -> float:
    """The robot's share of C in S: C_R, or 0 when robot_margin_in_separation is off."""
    return params.robot_margin if params.robot_margin_in_separation else 0.0


def separation_distance(K_H, K_R, params: SsmControllerParams) -> np.ndarray:
    """The protective separation distance S_p = S_h + S_r + S_s + C + Z_d + Z_r.

    K_H and K_R broadcast together. The brake terms use K_R, or the programmed robot speed in
    dynamic mode with brake_speed "programmed".
    """
    radii = circle_radii(K_H, K_R, params)
    return radii.robot_outer + radii.human_outer


class ContactQuantities(typing.NamedTuple):
    """Appendix D quantities for each human/robot pair."""

    closing_speed: np.ndarray
    time_to_contact: np.ndarray
    distance_to_contact: np.ndarray
    robot_at_contact: np.ndarray  # (..., 2)


def contact_quantities(p_h, v_h, p_r, v_r) -> ContactQuantities:
    """NISTIR Appendix D time to contact; every argument is (..., 2) and they broadcast.

    p = p_h - p_r (robot to human), v = v_h - v_r. The closing speed is v_c = -v·p̂, so it is
    positive when the two approach each other and negative when they separate. The time to
    contact is t = |p| / v_c (inf when v_c <= 0), the distance to contact t·v_c (inf when t is
    inf), and the robot position at contact p_r + t·v_r (NaN when t is inf). Coincident centres
    (|p| = 0) are in contact now: v_c = 0, t = 0, distance 0, robot at p_r.
    """
    p_h, v_h, p_r, v_r = (np.asarray(a, dtype=float) for a in (p_h, v_h, p_r, v_r))
    p = p_h - p_r
    v = v_h - v_r
    norm_p = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2)
    coincident = norm_p == 0.0
    safe_norm = np.where(coincident, 1.0, norm_p)
    closing = np.where(coincident, 0.0, -(v[..., 0] * p[..., 0] + v[..., 1] * p[..., 1])
                       / safe_norm)
    approaching = closing > 0.0
    t = np.full(closing.shape, np.inf)
    np.divide(norm_p, closing, out=t, where=approaching)
    t[coincident] = 0.0
    finite = np.isfinite(t)
    t_finite = np.where(finite, t, 0.0)
    distance = np.where(finite, t_finite * closing, np.inf)
    robot_at = np.where(finite[..., None], p_r + t_finite[..., None] * v_r, np.nan)
    return ContactQuantities(closing, t, distance, robot_at)


# ---------------------------------------------------------------------------------------------
# The controller core.


@dataclasses.dataclass
class LatchState:
    """The controller's memory: whether a stop is latched, and since when all is clear.

    clear_since is NaN while the release conditions do not hold.
    """

    latched: bool = True
    clear_since: float = math.nan

    SIZE: typing.ClassVar[int] = 3

    def to_vector(self) -> np.ndarray:
        """[latched, clearing, clear_since] with no NaN in it."""
        clearing = math.isfinite(self.clear_since)
        since = self.clear_since if clearing else 0.0
        return np.array([float(self.latched), float(clearing), since])

    @classmethod
    def from_vector(cls, vector) -> "LatchState":
        vector = np.asarray(vector, dtype=float)
        if vector.shape != (cls.SIZE,) or not np.all(np.isfinite(vector)):
            # Unreadable memory: latch (fail safe).
            return cls()
        latched = bool(vector[0] > 0.5)
        return cls(latched, float(vector[2]) if vector[1] > 0.5 else math.nan)


class LimitingPair(typing.NamedTuple):
    """The pair with the smallest margin (indices -1 and NaN values when there is none)."""

    human_slot: int
    circle: int
    distance: float
    separation: float
    margin: float
    human_id: float

    def to_vector(self) -> np.ndarray:
        return np.array([self.human_slot, self.circle, self.distance, self.separation,
                         self.margin, self.human_id], dtype=float)


NO_LIMITING_PAIR = LimitingPair(-1, -1, math.nan, math.nan, math.nan, -1.0)
LIMITING_PAIR_SIZE = len(LimitingPair._fields)
CONTACT_FIELDS = ("closing_speed", "time_to_contact", "distance_to_contact", "robot_x", "robot_y")
NUM_CONTACT_FIELDS = len(CONTACT_FIELDS)


@dataclasses.dataclass
class SsmDecision:
    """One period's output. Arrays are (K, 4): human slot × robot circle; the occlusion arrays
    are (R, 4): occlusion region slot × robot circle (R = 0 without an occlusion input)."""

    command: Command
    speed_limit: float
    reason: StopReason
    margins: np.ndarray      # D - S; +inf for empty slots; NaN where unknown (invalid input)
    distances: np.ndarray    # D; NaN for empty slots
    separations: np.ndarray  # S; NaN for empty slots
    limiting: LimitingPair
    radii: Radii             # robot (4,), human (K,); empty human slots have radius 0
    contact: ContactQuantities  # (K, 4) and (K, 4, 2); empty slots: NaN, inf, inf, NaN
    occlusion: "OcclusionAssessment | None" = None

    @property
    def occlusion_margins(self) -> np.ndarray:
        """(R, 4) virtual-human margins: +inf for empty, owned or ignored regions, NaN unknown."""
        return self.occlusion.margins if self.occlusion is not None else np.zeros((0, 4))

    def contact_array(self) -> np.ndarray:
        """(K, 4, 5): closing speed, time to contact, distance to contact, robot x, robot y."""
        c = self.contact
        return np.concatenate(
            [np.stack([c.closing_speed, c.time_to_contact, c.distance_to_contact], axis=-1),
             c.robot_at_contact], axis=-1)


class OcclusionLayout(typing.NamedTuple):
    """The capacity of an occlusion_regions vector (systems/occlusion.py)."""

    max_regions: int
    max_vertices: int

    @property
    def size(self) -> int:
        return len(REGIONS_HEADER) + self.max_regions * (len(REGION_HEADER)
                                                         + 2 * self.max_vertices)

    @classmethod
    def from_size(cls, size: int, max_vertices: int | None = None) -> "OcclusionLayout":
        """The layout of a vector of this size; max_vertices is inferred when it is None and
        only one max_vertices >= 4 fits the size (raises ValueError otherwise)."""
        body = int(size) - len(REGIONS_HEADER)
        if max_vertices is not None:
            stride = len(REGION_HEADER) + 2 * int(max_vertices)
            if int(max_vertices) < 1 or body < stride or body % stride:
                raise ValueError(f"occlusion_regions size {size} does not fit "
                                 f"max_vertices={max_vertices}")
            return cls(body // stride, int(max_vertices))
        fits = [(body // stride, (stride - len(REGION_HEADER)) // 2)
                for stride in range(len(REGION_HEADER) + 8, body + 1, 2)
                if body % stride == 0]
        if len(fits) != 1:
            raise ValueError(f"occlusion_regions size {size}: cannot infer max_vertices "
                             f"({len(fits)} layouts fit); pass occlusion_max_vertices")
        return cls(*fits[0])


class OcclusionAssessment(typing.NamedTuple):
    """The virtual humans of one period, region slot × robot circle.

    margins: (R, 4) distance - S; +inf for empty slots, regions owned by a track and when the
    input is ignored; NaN when the input is faulted. distances: (R, 4), NaN where the margin is
    not finite by construction. separations: (4,) S of a virtual human per circle. kinds: (R,)
    STATIC / DYNAMIC for valid slots, 0 for empty ones. owner: (R,) the owning track's id, or -1.
    """

    margins: np.ndarray
    distances: np.ndarray
    separations: np.ndarray
    kinds: np.ndarray
    owner: np.ndarray


class _Geometry(typing.NamedTuple):
    margins: np.ndarray
    distances: np.ndarray
    separations: np.ndarray
    limiting: LimitingPair
    radii: Radii
    contact: ContactQuantities
    occlusion: OcclusionAssessment | None = None


class _RateLimitedLog:
    """Logs an error at most once per interval (wall clock), counting what it suppressed."""

    def __init__(self, interval: float = 5.0):
        self._interval = interval
        self._last = -math.inf
        self._suppressed = 0

    def error(self, message: str, *args, exc: BaseException | None = None) -> None:
        now = time.monotonic()
        if now - self._last < self._interval:
            self._suppressed += 1
            return
        suffix = f" ({self._suppressed} similar messages suppressed)" if self._suppressed else ""
        _logger.error(message + suffix, *args, exc_info=exc)
        self._last = now
        self._suppressed = 0


def region_circle_distances(polygons: np.ndarray, counts: np.ndarray,
                            points: np.ndarray) -> np.ndarray:
    """Distances (R, M) from M points to R polygons, 0 for a point inside or on a polygon.

    polygons: (R, V, 2) vertices, the first counts[r] of row r used (closed implicitly; a
    keyhole ring's doubled bridge edge is harmless); rows with counts 0 give +inf. points:
    (M, 2). Inside is the even-odd rule over the used edges; a polygon of 1 or 2 vertices is a
    point or a segment. Vectorised over regions × vertices × points.
    """
    polygons = np.asarray(polygons, dtype=float)
    counts = np.asarray(counts, dtype=int)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    R, V = polygons.shape[:2]
    idx = np.arange(V)
    used = idx[None, :] < counts[:, None]                                   # (R, V)
    nxt = np.where(idx[None, :] + 1 < counts[:, None], idx[None, :] + 1, 0)   # (R, V)
    a = polygons                                                              # (R, V, 2)
    b = np.take_along_axis(polygons, nxt[..., None], axis=1)
    ab = b - a
    ap = points[None, None, :, :] - a[:, :, None, :]                          # (R, V, M, 2)
    length2 = ab[..., 0] ** 2 + ab[..., 1] ** 2                               # (R, V)
    safe = np.where(length2 > 0.0, length2, 1.0)
    s = (ap[..., 0] * ab[:, :, None, 0] + ap[..., 1] * ab[:, :, None, 1]) / safe[:, :, None]
    s = np.clip(np.where(length2[:, :, None] > 0.0, s, 0.0), 0.0, 1.0)
    dx = ap[..., 0] - s * ab[:, :, None, 0]
    dy = ap[..., 1] - s * ab[:, :, None, 1]
    edge = np.sqrt(dx * dx + dy * dy)
    edge = np.where(used[:, :, None], edge, np.inf)
    nearest = edge.min(axis=1) if V else np.full((R, points.shape[0]), np.inf)   # (R, M)
    # Even-odd crossings of the ray from each point towards +x.
    ay, by = a[:, :, None, 1], b[:, :, None, 1]
    py = points[None, None, :, 1]
    straddle = (ay > py) != (by > py)
    dy_ab = np.where(straddle, by - ay, 1.0)
    x_cross = a[:, :, None, 0] + (py - ay) * (b[:, :, None, 0] - a[:, :, None, 0]) / dy_ab
    crossing = straddle & (points[None, None, :, 0] < x_cross) & used[:, :, None]
    inside = (np.count_nonzero(crossing, axis=1) % 2 == 1) & (counts[:, None] >= 3)
    return np.where(inside, 0.0, nearest)


class SsmControllerCore:
    """The SSM decision logic without Drake.

    `evaluate()` is a pure function of (time, inputs, latch state); `step()` wraps it and keeps the
    latch state in `self.latch`. Inputs are the `systems.formats` tracked-objects vector (for
    max_objects humans), the robot-circles vector and, with an `occlusion` layout, the
    occlusion-regions vector (systems/occlusion.py), each None for "nothing received yet".
    """

    def __init__(self, params: SsmControllerParams, max_objects: int,
                 occlusion: OcclusionLayout | tuple[int, int] | None = None):
        """occlusion: (max_regions, max_vertices) of the occlusion_regions input, or None for
        a controller without one."""
        self.params = dataclasses.replace(params).validate()
        if isinstance(max_objects, bool) or int(max_objects) != max_objects or max_objects < 1:
            raise ValueError(f"max_objects = {max_objects!r} must be a positive integer")
        self.max_objects = int(max_objects)
        if occlusion is not None:
            occlusion = OcclusionLayout(int(occlusion[0]), int(occlusion[1]))
            if occlusion.max_regions < 1 or occlusion.max_vertices < 1:
                raise ValueError(f"occlusion layout {tuple(occlusion)} must be positive")
        self.occlusion = occlusion
        self.latch = LatchState()
        self._unknown = self._unknown_geometry()  # read-only template for faults
        self._log = _RateLimitedLog()

    @property
    def max_regions(self) -> int:
        """R, the number of occlusion region slots (0 without an occlusion input)."""
        return self.occlusion.max_regions if self.occlusion is not None else 0

    # -- latch state -------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the startup state: latched, nothing clear."""
        self.latch = LatchState()

    def to_state(self) -> np.ndarray:
        return self.latch.to_vector()

    def from_state(self, vector) -> None:
        self.latch = LatchState.from_vector(vector)

    def step(self, t: float, tracks_vector, robot_circles_vector,
             occlusion_vector=None) -> SsmDecision:
        """One period, updating self.latch."""
        decision, self.latch = self.evaluate(t, tracks_vector, robot_circles_vector, self.latch,
                                             occlusion_vector)
        return decision

    # -- the decision ------------------------------------------------------------------------
    def evaluate(self, t: float, tracks_vector, robot_circles_vector,
                 latch: LatchState, occlusion_vector=None) -> tuple[SsmDecision, LatchState]:
        """Returns (decision, next latch state). Never raises: any exception is STOP
        INTERNAL_ERROR (and latches)."""
        try:
            fault, geometry = self._assess(t, tracks_vector, robot_circles_vector)
            fault, geometry = self._assess_occlusion(t, fault, geometry, tracks_vector,
                                                     robot_circles_vector, occlusion_vector)
            return self._decide(float(t), fault, geometry, latch)
        except Exception as exc:  # noqa: BLE001 - never fail open
            self._log.error("SSM controller internal error at t=%s; commanding STOP", t, exc=exc)
            return self.fault_decision(StopReason.INTERNAL_ERROR), LatchState()

    def fault_decision(self, reason: StopReason) -> SsmDecision:
        """STOP with the given reason and no geometry."""
        return self._make_decision(Command.STOP, reason, self._unknown_geometry())

    def _unknown_occlusion(self, value: float = math.nan) -> OcclusionAssessment:
        R, n = self.max_regions, formats.NUM_ROBOT_CIRCLES
        return OcclusionAssessment(
            margins=np.full((R, n), value), distances=np.full((R, n), np.nan),
            separations=np.full(n, np.nan), kinds=np.zeros(R), owner=np.full(R, -1.0))

    def _unknown_geometry(self) -> _Geometry:
        K, n = self.max_objects, formats.NUM_ROBOT_CIRCLES
        nan = np.full((K, n), np.nan)
        return _Geometry(
            margins=nan.copy(), distances=nan.copy(), separations=nan.copy(),
            limiting=NO_LIMITING_PAIR,
            radii=Radii(np.full(n, np.nan), np.full(n, np.nan),
                        np.full(K, np.nan), np.full(K, np.nan)),
            contact=ContactQuantities(nan.copy(), nan.copy(), nan.copy(),
                                      np.full((K, n, 2), np.nan)),
            occlusion=self._unknown_occlusion(),
        )

    def _assess(self, t, tracks_vector, robot_vector) -> tuple[StopReason | None, _Geometry]:
        """Returns (fault reason or None, geometry). The fail-safe checks come first."""
        p = self.params
        K = self.max_objects
        unknown = self._unknown
        if not math.isfinite(float(t)):
            return StopReason.INVALID_INPUT, unknown
        if tracks_vector is None or robot_vector is None:
            return StopReason.STARTUP, unknown
        tracks = np.asarray(tracks_vector, dtype=float)
        robot = np.asarray(robot_vector, dtype=float)
        if (tracks.shape != (formats.tracks_size(K),)
                or robot.shape != (formats.ROBOT_CIRCLES_SIZE,)):
            return StopReason.INVALID_INPUT, unknown
        # An all-zero vector is what a hold or a default context holds before any message.
        if not np.any(tracks) or not np.any(robot):
            return StopReason.STARTUP, unknown

        header = tracks[: len(formats.TRACK_HEADER)]
        body = tracks[len(formats.TRACK_HEADER):].reshape(K, formats.NUM_TRACK_FIELDS)
        F = formats.TRACK
        if not np.all(np.isfinite(header)) or not np.all(np.isfinite(body[:, F["valid"]])):
            return StopReason.INVALID_INPUT, unknown
        valid = body[:, F["valid"]] > 0.5
        used = body[valid][:, [F["id"], F["x"], F["y"], F["vx"], F["vy"]]]
        count = header[formats.TRACK_HEADER.index("count")]
        if not np.all(np.isfinite(used)) or count != np.count_nonzero(valid):
            return StopReason.INVALID_INPUT, unknown
        robot_stamp, robot_valid = robot[0], robot[1]
        circles = robot[len(formats.ROBOT_CIRCLES_HEADER):].reshape(
            formats.NUM_ROBOT_CIRCLES, formats.NUM_CIRCLE_FIELDS)
        if not (math.isfinite(robot_stamp) and math.isfinite(robot_valid)):
            return StopReason.INVALID_INPUT, unknown
        if robot_valid > 0.5 and not np.all(np.isfinite(circles)):
            return StopReason.INVALID_INPUT, unknown

        fault = None
        track_stamp = header[formats.TRACK_HEADER.index("stamp")]
        healthy = header[formats.TRACK_HEADER.index("healthy")] > 0.5
        if track_stamp - t > p.max_future_stamp or robot_stamp - t > p.max_future_stamp:
            # Data from the future never ages, so it could never go stale: refuse it.
            return StopReason.INVALID_INPUT, unknown
        if t - track_stamp > p.track_timeout + _TIME_EPSILON:
            fault = StopReason.STALE_TRACKS
        elif not healthy:
            fault = StopReason.TRACKER_UNHEALTHY
        elif robot_valid <= 0.5 or t - robot_stamp > p.robot_timeout + _TIME_EPSILON:
            fault = StopReason.STALE_ROBOT
        elif p.mode == "static" and np.any(
                np.hypot(circles[:, 2], circles[:, 3]) > p.robot_speed * 1.1 + 0.02):
            # Static S holds only while the robot stays within robot_speed (K_R).
            fault = StopReason.OVERSPEED
        if not np.all(np.isfinite(circles)):
            return fault or StopReason.INVALID_INPUT, unknown
        return fault, self._geometry(body, valid, circles)

    def _robot_speeds(self, circles: np.ndarray) -> np.ndarray:
        """K_R per robot circle (4,): robot_speed in static mode, else the measured speed."""
        p = self.params
        if p.mode == "static":
            return np.full(formats.NUM_ROBOT_CIRCLES, p.robot_speed)
        return np.sqrt(circles[:, 2] ** 2 + circles[:, 3] ** 2)

    def _geometry(self, body: np.ndarray, valid: np.ndarray, circles: np.ndarray) -> _Geometry:
        """Margins, radii and contact quantities for every human slot × robot circle."""
        p = self.params
        F = formats.TRACK
        mask = valid[:, None]
        p_h = np.where(mask, body[:, [F["x"], F["y"]]], 0.0)       # (K, 2)
        v_h = np.where(mask, body[:, [F["vx"], F["vy"]]], 0.0)
        p_r = circles[:, 0:2]                                       # (4, 2)
        v_r = circles[:, 2:4]
        K_R = self._robot_speeds(circles)
        if p.mode == "static":
            K_H = np.full(self.max_objects, p.human_speed)
        else:
            K_H = np.maximum(np.sqrt(v_h[:, 0] ** 2 + v_h[:, 1] ** 2), p.human_speed_floor)

        delta = p_h[:, None, :] - p_r[None, :, :]
        distances = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)   # (K, 4)
        pair_radii = circle_radii(K_H[:, None], K_R[None, :], p)
        separations = apply_contact_floor(pair_radii.robot_outer + pair_radii.human_outer, p)
        margins = distances - separations
        margins[~valid] = np.inf
        distances[~valid] = np.nan
        separations[~valid] = np.nan

        # Display radii: the human outer radius takes the largest brake time over the circles, so
        # robot outer + human outer = S for the circle with the largest T_B and >= S otherwise.
        human_outer = np.where(valid, pair_radii.human_outer.max(axis=1, initial=-np.inf), 0.0)
        radii = Radii(
            robot_inner=np.full(formats.NUM_ROBOT_CIRCLES, p.robot_margin),
            robot_outer=pair_radii.robot_outer[0] if self.max_objects else np.full(
                formats.NUM_ROBOT_CIRCLES, np.nan),
            human_inner=np.where(valid, p.human_margin, 0.0),
            human_outer=human_outer,
        )

        contact = contact_quantities(p_h[:, None, :], v_h[:, None, :],
                                     p_r[None, :, :], v_r[None, :, :])
        contact = ContactQuantities(
            closing_speed=np.where(mask, contact.closing_speed, np.nan),
            time_to_contact=np.where(mask, contact.time_to_contact, np.inf),
            distance_to_contact=np.where(mask, contact.distance_to_contact, np.inf),
            robot_at_contact=np.where(mask[..., None], contact.robot_at_contact, np.nan),
        )

        limiting = NO_LIMITING_PAIR
        if np.any(valid):
            # NaN would make argmin pick it, which is the conservative choice.
            slot, circle = np.unravel_index(int(np.argmin(margins)), margins.shape)
            limiting = LimitingPair(
                int(slot), int(circle), float(distances[slot, circle]),
                float(separations[slot, circle]), float(margins[slot, circle]),
                float(body[slot, F["id"]]))
        return _Geometry(margins, distances, separations, limiting, radii, contact)

    # -- occlusion ---------------------------------------------------------------------------
    def _assess_occlusion(self, t, fault, geometry: _Geometry, tracks_vector, robot_vector,
                          occlusion_vector) -> tuple[StopReason | None, _Geometry]:
        """Adds the virtual humans of the occlusion input to the geometry (module docstring).

        Returns (fault, geometry): the tracks/robot fault comes first, then the occlusion
        input's own; the limiting pair is re-chosen over real and virtual humans.
        """
        if self.occlusion is None:
            return fault, geometry._replace(occlusion=self._unknown_occlusion(np.inf))
        if not self.params.occlusion_aware:
            return fault, geometry._replace(occlusion=self._unknown_occlusion(np.inf))
        circles = None
        if robot_vector is not None:
            robot = np.asarray(robot_vector, dtype=float)
            if robot.shape == (formats.ROBOT_CIRCLES_SIZE,):
                circles = robot[len(formats.ROBOT_CIRCLES_HEADER):].reshape(
                    formats.NUM_ROBOT_CIRCLES, formats.NUM_CIRCLE_FIELDS)
        if circles is None or not np.all(np.isfinite(circles[:, :4])) or geometry is self._unknown:
            # Without robot circles nothing can be measured (the fault is already set).
            return fault, geometry._replace(occlusion=self._unknown_occlusion())
        occ_fault, parsed = self._parse_occlusion(float(t), occlusion_vector)
        fault = fault or occ_fault
        if parsed is None:
            return fault, geometry._replace(occlusion=self._unknown_occlusion())
        assessment = self._virtual_humans(parsed, circles, tracks_vector, geometry)
        if occ_fault is not None:
            # Stale or untrustworthy: the margins are unknown, whatever the regions say.
            assessment = assessment._replace(margins=np.full_like(assessment.margins, np.nan))
        geometry = geometry._replace(occlusion=assessment)
        return fault, geometry._replace(limiting=self._limiting(geometry))

    def _parse_occlusion(self, t: float, vector):
        """(fault or None, (kinds, counts, polygons) or None) for an occlusion_regions vector."""
        layout = self.occlusion
        if vector is None:
            return StopReason.STARTUP, None
        vector = np.asarray(vector, dtype=float)
        if vector.shape != (layout.size,):
            return StopReason.INVALID_INPUT, None
        if not np.any(vector):
            return StopReason.STARTUP, None
        if not np.all(np.isfinite(vector)):
            return StopReason.INVALID_INPUT, None
        stamp, header_valid, count = vector[: len(REGIONS_HEADER)]
        body = vector[len(REGIONS_HEADER):].reshape(
            layout.max_regions, len(REGION_HEADER) + 2 * layout.max_vertices)
        used = body[:, 0] > 0.5
        kinds = np.where(used, np.round(body[:, 1]), 0.0)
        counts = np.where(used, np.round(body[:, 2]), 0.0).astype(int)
        if (count != np.count_nonzero(used)
                or np.any(used & ~np.isin(kinds, (STATIC, DYNAMIC)))
                or np.any(used & ((counts < 1) | (counts > layout.max_vertices)))):
            return StopReason.INVALID_INPUT, None
        polygons = body[:, len(REGION_HEADER):].reshape(layout.max_regions,
                                                        layout.max_vertices, 2)
        fault = None
        if t - stamp > self.params.track_timeout + _TIME_EPSILON:
            fault = StopReason.STALE_TRACKS
        elif header_valid <= 0.5 and not np.any(used):
            fault = StopReason.OCCLUSION  # no trustworthy result and no region to go by
        return fault, (kinds, counts, polygons)

    def _virtual_humans(self, parsed, circles: np.ndarray, tracks_vector,
                        geometry: _Geometry) -> OcclusionAssessment:
        """Margins of the virtual humans, regions × circles, with the ownership rule."""
        p = self.params
        kinds, counts, polygons = parsed
        used = kinds > 0
        distances = region_circle_distances(polygons, counts, circles[:, :2])   # (R, 4)
        owner = self._owners(kinds, counts, polygons, tracks_vector, geometry)
        counted = used & (owner < 0)
        separations = apply_contact_floor(
            separation_distance(p.human_speed, self._robot_speeds(circles), p), p)
        margins = np.where(counted[:, None], distances - separations[None, :], np.inf)
        distances = np.where(counted[:, None], distances, np.nan)
        return OcclusionAssessment(margins, distances, np.asarray(separations, dtype=float),
                                   kinds.astype(float), owner)

    def _owners(self, kinds, counts, polygons, tracks_vector, geometry: _Geometry) -> np.ndarray:
        """(R,) the id of the track whose circle holds each dynamic region entirely, or -1."""
        R = kinds.shape[0]
        owner = np.full(R, -1.0)
        if geometry is self._unknown or tracks_vector is None:
            return owner  # no usable tracks: nobody owns anything
        K = self.max_objects
        body = np.asarray(tracks_vector, dtype=float)[len(formats.TRACK_HEADER):].reshape(
            K, formats.NUM_TRACK_FIELDS)
        F = formats.TRACK
        valid = body[:, F["valid"]] > 0.5
        if not np.any(valid) or not np.any(kinds == DYNAMIC):
            return owner
        centres = body[valid][:, [F["x"], F["y"]]]                        # (k, 2)
        # A coasting or one-leg track's radius grows with its uncertainty; it must not
        # grow into owning (and so hiding) a shadow that could hold another person.
        radius = np.minimum(body[valid][:, F["radius"]], self.params.occlusion_owner_max_radius)
        reach = radius + self.params.occlusion_owner_margin                       # (k,)
        V = polygons.shape[1]
        vertex_used = np.arange(V)[None, :] < counts[:, None]              # (R, V)
        delta = polygons[:, :, None, :] - centres[None, None, :, :]         # (R, V, k, 2)
        near = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2) <= reach[None, None, :]
        # NaN radii compare False: such a track owns nothing (conservative).
        inside = np.all(near | ~vertex_used[:, :, None], axis=1)            # (R, k)
        inside &= (kinds == DYNAMIC)[:, None] & (counts > 0)[:, None]
        has = inside.any(axis=1)
        ids = body[valid][:, F["id"]]
        owner[has] = ids[np.argmax(inside[has], axis=1)]
        return owner

    def _limiting(self, geometry: _Geometry) -> LimitingPair:
        """The limiting pair over real and virtual humans.

        The pair follows the stop cause: with a negative (or unknown) real margin, the real
        pair; else with a negative virtual margin, the virtual one; else the smaller margin.
        A virtual pair has human slot max_objects + region slot and a VIRTUAL_*_ID.
        """
        real = geometry.limiting
        occ = geometry.occlusion
        if occ is None or occ.margins.size == 0 or not np.any(~(occ.margins == np.inf)):
            return real
        margins = occ.margins
        region, circle = np.unravel_index(int(np.argmin(margins)), margins.shape)
        virtual = LimitingPair(
            self.max_objects + int(region), int(circle), float(occ.distances[region, circle]),
            float(occ.separations[circle]), float(margins[region, circle]),
            VIRTUAL_STATIC_ID if occ.kinds[region] == STATIC else VIRTUAL_DYNAMIC_ID)
        if np.any(~(geometry.margins >= 0.0)):
            return real
        if not virtual.margin >= 0.0:  # negative or NaN
            return virtual
        if real.human_slot < 0 or virtual.margin < real.margin:
            return virtual
        return real

    def _decide(self, t: float, fault: StopReason | None, geometry: _Geometry,
                latch: LatchState) -> tuple[SsmDecision, LatchState]:
        p = self.params
        margins = geometry.margins
        virtual = (geometry.occlusion.margins if geometry.occlusion is not None
                   else np.zeros((0, formats.NUM_ROBOT_CIRCLES)))
        # Written so that NaN counts as a violation and never as clear.
        violated = bool(np.any(~(margins >= 0.0)))
        occluded = bool(np.any(~(virtual >= 0.0)))
        if fault is not None or violated or occluded:
            if fault is not None:
                reason = fault
            else:
                reason = StopReason.SEPARATION if violated else StopReason.OCCLUSION
            return self._make_decision(Command.STOP, reason, geometry), LatchState(True, math.nan)
        if latch.latched:
            if not (np.all(margins >= p.resume_hysteresis)
                    and np.all(virtual >= p.resume_hysteresis)):
                return (self._make_decision(Command.STOP, StopReason.LATCHED, geometry),
                        LatchState(True, math.nan))
            clear_since = latch.clear_since if math.isfinite(latch.clear_since) else t
            if t - clear_since < p.resume_dwell - _TIME_EPSILON:
                return (self._make_decision(Command.STOP, StopReason.LATCHED, geometry),
                        LatchState(True, clear_since))
        released = LatchState(False, math.nan)
        if p.slow_margin > 0.0 and (bool(np.any(margins < p.slow_margin))
                                    or bool(np.any(virtual < p.slow_margin))):
            return self._make_decision(Command.SLOW, StopReason.SLOW_ZONE, geometry), released
        return self._make_decision(Command.RESUME, StopReason.NONE, geometry), released

    def _make_decision(self, command: Command, reason: StopReason,
                       geometry: _Geometry) -> SsmDecision:
        p = self.params
        # Static mode is only valid while the robot stays within robot_speed.
        unlimited = p.robot_speed if p.mode == "static" else math.inf
        if command == Command.STOP:
            speed_limit = 0.0
        elif command == Command.SLOW:
            speed_limit = min(p.slow_speed_limit, unlimited)
        else:
            speed_limit = unlimited
        occlusion = geometry.occlusion if geometry.occlusion is not None else (
            self._unknown_occlusion())
        return SsmDecision(command, speed_limit, reason, geometry.margins, geometry.distances,
                           geometry.separations, geometry.limiting, geometry.radii,
                           geometry.contact, occlusion)


# ---------------------------------------------------------------------------------------------
# The Drake system.


def to_port(values) -> np.ndarray:
    """Flattens values for a port: +inf → +SENTINEL, -inf and NaN → -SENTINEL."""
    return np.nan_to_num(np.asarray(values, dtype=float).ravel(), nan=-SENTINEL,
                         posinf=SENTINEL, neginf=-SENTINEL)


def from_port(values) -> np.ndarray:
    """Inverse of to_port(): >= SENTINEL → inf, <= -SENTINEL → NaN (unknown)."""
    values = np.array(values, dtype=float)
    values[values >= SENTINEL] = np.inf
    values[values <= -SENTINEL] = np.nan
    return values


def radii_size(max_objects: int) -> int:
    return 2 * formats.NUM_ROBOT_CIRCLES + 2 * max_objects


def margins_size(max_objects: int) -> int:
    return max_objects * formats.NUM_ROBOT_CIRCLES


def contact_size(max_objects: int) -> int:
    return max_objects * formats.NUM_ROBOT_CIRCLES * NUM_CONTACT_FIELDS


class SsmController(LeafSystem):
    """The SSM controller of NISTIR 7851 §5 as a periodic discrete system.

    .. pydrake_system::

        name: SsmController
        input_ports:
        - tracked_objects
        - robot_circles
        - occlusion_regions (only with occlusion_regions_size > 0)
        output_ports:
        - command
        - margins
        - limiting_pair
        - radii
        - contact
        - occlusion_margins

    Inputs: ``tracked_objects`` (formats.tracks_size(K)) and ``robot_circles``
    (formats.ROBOT_CIRCLES_SIZE); ``occlusion_regions`` (systems/occlusion.py format, R regions
    of up to V vertices) when declared. An unconnected (or unfixed) input reads as "no data yet",
    which stops the robot (STARTUP), so a declared but unwired occlusion input never runs it.

    Outputs, all state output ports (no direct feedthrough), written once per ``params.period``:

    - ``command`` (5): formats.COMMAND layout [command, speed_limit, sequence, stamp, reason];
      sequence counts updates, stamp is the context time of the update.
    - ``margins`` (4K): D - S, human-major (slot i, circle j at 4i + j).
    - ``limiting_pair`` (6): [human slot, circle, D, S, margin, human id]; -1 indices when none.
    - ``radii`` (8 + 2K): 4 robot inner, 4 robot outer, K human inner, K human outer.
    - ``contact`` (20K): per pair (human-major) closing speed, time to contact, distance to
      contact, robot x and robot y at contact.
    - ``occlusion_margins`` (4R, R = 0 without the occlusion input): the virtual humans' margins
      distance - S, region-major (region slot r, circle j at 4r + j); +inf (+SENTINEL) for empty
      slots, regions owned by a track, or occlusion_aware off; -SENTINEL when unknown (a fault).
      When a virtual human limits, ``limiting_pair`` holds human slot K + r and human id
      VIRTUAL_STATIC_ID (-2) or VIRTUAL_DYNAMIC_ID (-3), and a stop it causes has reason
      OCCLUSION.

    Port values are finite: +inf is written as +SENTINEL (1e9), -inf and NaN (unknown) as
    -SENTINEL; see to_port()/from_port(). Before the first update the command is STOP/STARTUP.
    """

    def __init__(self, params: SsmControllerParams, max_objects: int,
                 occlusion_regions_size: int = 0, occlusion_max_vertices: int | None = None):
        """
        Args:
            params: controller parameters (validated; a ValueError names a bad field).
            max_objects: K, the capacity of the tracked-objects input.
            occlusion_regions_size: size of the occlusion_regions input
                (systems/occlusion.py format); 0 declares no such input.
            occlusion_max_vertices: V of that input (OcclusionParams.max_vertices); None
                infers it from the size, which works when only one V fits (the defaults do)
                and raises ValueError otherwise.
        """
        super().__init__()
        layout = (OcclusionLayout.from_size(occlusion_regions_size, occlusion_max_vertices)
                  if occlusion_regions_size else None)
        self._core = SsmControllerCore(params, max_objects, layout)
        self._log = _RateLimitedLog()
        K = self._core.max_objects
        self._tracks_port = self.DeclareVectorInputPort("tracked_objects", formats.tracks_size(K))
        self._robot_port = self.DeclareVectorInputPort("robot_circles", formats.ROBOT_CIRCLES_SIZE)
        self._occlusion_port = (self.DeclareVectorInputPort("occlusion_regions", layout.size)
                                if layout is not None else None)

        startup = self._core.fault_decision(StopReason.STARTUP)
        def declare(vector):
            return self.DeclareDiscreteState(BasicVector(vector))

        self._latch_index = declare(LatchState().to_vector())
        self._command_index = declare(self._command_vector(startup, 0, 0.0))
        self._margins_index = declare(to_port(startup.margins))
        self._limiting_index = declare(to_port(startup.limiting.to_vector()))
        self._radii_index = declare(self._radii_vector(startup))
        self._contact_index = declare(to_port(startup.contact_array()))
        self._occlusion_index = declare(to_port(startup.occlusion_margins))

        self.DeclareStateOutputPort("command", self._command_index)
        self.DeclareStateOutputPort("margins", self._margins_index)
        self.DeclareStateOutputPort("limiting_pair", self._limiting_index)
        self.DeclareStateOutputPort("radii", self._radii_index)
        self.DeclareStateOutputPort("contact", self._contact_index)
        self.DeclareStateOutputPort("occlusion_margins", self._occlusion_index)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._core.params.period, offset_sec=0.0, update=self._update)

    @property
    def params(self) -> SsmControllerParams:
        return self._core.params

    @property
    def max_objects(self) -> int:
        return self._core.max_objects

    @property
    def occlusion_layout(self) -> OcclusionLayout | None:
        """(max_regions, max_vertices) of the occlusion_regions input, or None."""
        return self._core.occlusion

    def get_latch_state(self, context) -> LatchState:
        """The latch state held in this system's context."""
        return LatchState.from_vector(context.get_discrete_state(self._latch_index).value())

    @staticmethod
    def _command_vector(decision: SsmDecision, sequence: float, stamp: float) -> np.ndarray:
        out = np.zeros(formats.COMMAND_SIZE)
        out[formats.COMMAND["command"]] = int(decision.command)
        out[formats.COMMAND["speed_limit"]] = decision.speed_limit
        out[formats.COMMAND["sequence"]] = sequence
        out[formats.COMMAND["stamp"]] = stamp
        out[formats.COMMAND["reason"]] = int(decision.reason)
        return to_port(out)

    @staticmethod
    def _radii_vector(decision: SsmDecision) -> np.ndarray:
        r = decision.radii
        return to_port(np.concatenate([r.robot_inner, r.robot_outer, r.human_inner, r.human_outer]))

    def _read(self, port, context):
        return port.Eval(context) if port.HasValue(context) else None

    def _update(self, context, discrete_state) -> None:
        t = context.get_time()
        previous = context.get_discrete_state(self._command_index).value()
        sequence = float(previous[formats.COMMAND["sequence"]]) + 1.0
        try:
            latch = self.get_latch_state(context)
            tracks = self._read(self._tracks_port, context)
            robot = self._read(self._robot_port, context)
            occlusion = (self._read(self._occlusion_port, context)
                         if self._occlusion_port is not None else None)
            decision, latch = self._core.evaluate(t, tracks, robot, latch, occlusion)
            self._write(discrete_state, decision, latch, sequence, t)
        except Exception as exc:  # noqa: BLE001 - never fail open
            self._log.error("SsmController update failed at t=%s; commanding STOP", t, exc=exc)
            decision = self._core.fault_decision(StopReason.INTERNAL_ERROR)
            self._write(discrete_state, decision, LatchState(), sequence, t)

    def _write(self, discrete_state, decision: SsmDecision, latch: LatchState,
               sequence: float, t: float) -> None:
        def put(index, vector):
            discrete_state.get_mutable_vector(index).SetFromVector(vector)

        # Command last: if anything before it fails, the handler overwrites with a STOP.
        put(self._latch_index, latch.to_vector())
        put(self._margins_index, to_port(decision.margins))
        put(self._limiting_index, to_port(decision.limiting.to_vector()))
        put(self._radii_index, self._radii_vector(decision))
        put(self._contact_index, to_port(decision.contact_array()))
        put(self._occlusion_index, to_port(decision.occlusion_margins))
        put(self._command_index, self._command_vector(decision, sequence, t))
