"""The SSM controller's per-period arithmetic, compiled: input checks, eq. (1) per pair, the
contact floor, the reachable speed, Appendix D contact quantities and the limiting pair; the
strategies' scaled cap and directional separation (systems/ssm_strategies.py); and the whole
occlusion input (`occlusion_into`: parse, virtual humans, their flags and limiting region).

One call of `assess_into` does what `systems.ssm_geometry` (the plain-numpy reference, and the
test oracle of this module) does for the tracked-objects and robot-circles vectors, on valid
slots only, writing every per-pair quantity into preallocated arrays and returning the fault
and three decision flags. `region_circle_distances_into` and `region_owners_into` do the same
for the virtual humans (systems/virtual_humans.py), over the used regions and vertices only.
The formulas and their order of evaluation are the reference's (systems/separation.py), so the
results are equal to it bit for bit (tests/test_ssm_kernel.py).
"""

import math

import numba
import numpy as np

from systems import formats
from systems.formats import StopReason
from systems.ssm_strategies import BISECTION_STEPS, Directional, SlowZone, scales

# Parameter vector layout (`param_vector`).
_PARAMS = (
    "static",
    "human_speed",
    "robot_speed",
    "reaction_time",
    "deceleration",
    "human_margin",
    "robot_margin",
    "robot_separation_margin",
    "sensor_uncertainty",
    "robot_uncertainty",
    "brake_model",
    "stopping_time",
    "programmed_brake",
    "human_speed_floor",
    "contact_floor",
    "robot_acceleration",
    "speed_cap",
    "max_future_stamp",
    "track_timeout",
    "robot_timeout",
    "resume_hysteresis",
    "slow_margin",
    "scaled",
    "directional",
    "human_acceleration",
    "velocity_uncertainty",
)
_P = {name: i for i, name in enumerate(_PARAMS)}

PAIR_FIELDS = (
    "margin",
    "distance",
    "separation",
    "closing_speed",
    "time_to_contact",
    "distance_to_contact",
    "robot_x",
    "robot_y",
)
"""The rows of `assess_into`'s pairs array."""

NO_FAULT = -1
"""`assess_into`'s fault code when no fault was found."""

_TIME_EPSILON = 1e-9
_HEADER = len(formats.TRACK_HEADER)
_STAMP = formats.TRACK_HEADER.index("stamp")
_HEALTHY = formats.TRACK_HEADER.index("healthy")
_COUNT = formats.TRACK_HEADER.index("count")
_FIELDS = formats.NUM_TRACK_FIELDS
_VALID, _ID, _X, _Y, _VX, _VY, _RADIUS = (
    formats.TRACK[name] for name in ("valid", "id", "x", "y", "vx", "vy", "radius")
)
_ROBOT_HEADER = len(formats.ROBOT_CIRCLES_HEADER)
_CIRCLES = formats.NUM_ROBOT_CIRCLES
_CIRCLE_FIELDS = formats.NUM_CIRCLE_FIELDS
_INVALID = int(StopReason.INVALID_INPUT)
_STARTUP = int(StopReason.STARTUP)
_STALE_TRACKS = int(StopReason.STALE_TRACKS)
_UNHEALTHY = int(StopReason.TRACKER_UNHEALTHY)
_STALE_ROBOT = int(StopReason.STALE_ROBOT)
_OVERSPEED = int(StopReason.OVERSPEED)
_SCALED, _DIRECTIONAL, _HUMAN_ACCELERATION, _VELOCITY_UNCERTAINTY = (
    _P[name] for name in ("scaled", "directional", "human_acceleration", "velocity_uncertainty")
)


def param_vector(params) -> np.ndarray:
    """The SsmControllerParams fields `assess_into` reads, as a float vector."""
    strategy = params.effective_strategy
    directional = isinstance(strategy, Directional)
    from_params = {
        "slow_margin": strategy.margin if isinstance(strategy, SlowZone) else 0.0,
        "scaled": float(scales(strategy)),
        "directional": float(directional),
        "human_acceleration": strategy.human_acceleration if directional else 0.0,
        "velocity_uncertainty": strategy.velocity_uncertainty if directional else 0.0,
        "static": float(params.mode == "static"),
        "robot_separation_margin": (
            params.robot_margin if params.robot_margin_in_separation else 0.0
        ),
        "brake_model": float(params.stopping_model == "brake"),
        "programmed_brake": float(params.mode == "dynamic" and params.brake_speed == "programmed"),
        "contact_floor": float(params.contact_floor),
        "speed_cap": (
            float(params.robot_speed)
            if params.mode == "static" or params.max_robot_speed <= 0.0
            else float(params.max_robot_speed)
        ),
    }
    return np.array(
        [
            from_params[name] if name in from_params else float(getattr(params, name))
            for name in _PARAMS
        ]
    )


@numba.njit(cache=True)
def _brake(speed, p):
    """(T_B, S_s) from `speed` (systems.separation.brake_terms)."""
    if p[10] > 0.5:
        return speed / p[4], speed**2 / (2.0 * p[4])
    return p[11], speed * p[11]


@numba.njit(cache=True)
def _fill_unknown(pairs, radii, limiting):
    """Every quantity unknown (NaN), no limiting pair."""
    pairs[:] = np.nan
    radii[:] = np.nan
    limiting[:] = np.nan
    limiting[0] = -1.0
    limiting[1] = -1.0
    limiting[5] = -1.0


@numba.njit(cache=True)
def assess_into(t, tracks, robot, K, p, recent, lead, pairs, radii, limiting, flags, caps):
    """Checks and per-pair geometry of one period; returns (fault code or NO_FAULT, known).

    tracks, robot: float64 vectors of the formats layouts (the caller checks None and
    shapes). p: `param_vector`. recent: the largest cap sent within the cap window (scaled
    strategies); lead: the scaled cap is solved at D - lead. Written completely: pairs (8, K, 4), per human slot x robot
    circle, `PAIR_FIELDS`; radii (8 + 2K), the controller's radii port layout; limiting (6),
    the limiting pair.
    flags (3,): [any margin not >= 0, every margin >= resume_hysteresis, any margin <
    slow_margin], written when known. `known` False means the geometry is unknown (all NaN).
    caps (2,): [the scaled cap of the real humans (-1: not even 0 is safe), the cap K_R
    covers], written when known; [speed cap, speed cap] without scaling.
    """
    n_t = tracks.shape[0]
    nonzero = False
    for i in range(n_t):
        if tracks[i] != 0.0:
            nonzero = True
            break
    if nonzero:
        nonzero = False
        for i in range(robot.shape[0]):
            if robot[i] != 0.0:
                nonzero = True
                break
    if not nonzero:
        _fill_unknown(pairs, radii, limiting)
        return _STARTUP, False
    count_valid = 0
    for i in range(_HEADER):
        if not math.isfinite(tracks[i]):
            _fill_unknown(pairs, radii, limiting)
            return _INVALID, False
    for k in range(K):
        if not math.isfinite(tracks[_HEADER + k * _FIELDS + _VALID]):
            _fill_unknown(pairs, radii, limiting)
            return _INVALID, False
    for k in range(K):
        row = _HEADER + k * _FIELDS
        if tracks[row + _VALID] > 0.5:
            count_valid += 1
            for f in (_ID, _X, _Y, _VX, _VY):
                if not math.isfinite(tracks[row + f]):
                    _fill_unknown(pairs, radii, limiting)
                    return _INVALID, False
    if tracks[_COUNT] != count_valid:
        _fill_unknown(pairs, radii, limiting)
        return _INVALID, False
    robot_stamp, robot_valid = robot[0], robot[1]
    if not (math.isfinite(robot_stamp) and math.isfinite(robot_valid)):
        _fill_unknown(pairs, radii, limiting)
        return _INVALID, False
    circles_finite = True
    for i in range(_ROBOT_HEADER, robot.shape[0]):
        if not math.isfinite(robot[i]):
            circles_finite = False
    if robot_valid > 0.5 and not circles_finite:
        _fill_unknown(pairs, radii, limiting)
        return _INVALID, False
    track_stamp = tracks[_STAMP]
    if track_stamp - t > p[17] or robot_stamp - t > p[17]:
        _fill_unknown(pairs, radii, limiting)
        return _INVALID, False
    fault = NO_FAULT
    if t - track_stamp > p[18] + _TIME_EPSILON:
        fault = _STALE_TRACKS
    elif not tracks[_HEALTHY] > 0.5:
        fault = _UNHEALTHY
    elif robot_valid <= 0.5 or t - robot_stamp > p[19] + _TIME_EPSILON:
        fault = _STALE_ROBOT
    elif p[0] > 0.5:
        for j in range(_CIRCLES):
            c = _ROBOT_HEADER + j * _CIRCLE_FIELDS
            if math.hypot(robot[c + 2], robot[c + 3]) > p[2] * 1.1 + 0.02:
                fault = _OVERSPEED
                break
    if not circles_finite:
        _fill_unknown(pairs, radii, limiting)
        return (fault if fault != NO_FAULT else _INVALID), False
    cap = p[16]
    caps[0] = cap
    if p[_SCALED] > 0.5:
        caps[0] = _solve_real(tracks, robot, K, p, lead)
        cap = max(max(caps[0], 0.0), recent)
    caps[1] = cap
    _geometry(tracks, robot, K, p, cap, pairs, radii, limiting, flags)
    return fault, True


@numba.njit(cache=True)
def _geometry(tracks, robot, K, p, cap, pairs, radii, limiting, flags):
    n = _CIRCLES
    static = p[0] > 0.5
    T_R = p[3]
    directional = p[_DIRECTIONAL] > 0.5
    # K_R per circle: the reachable speed (dynamic) or robot_speed (static; a scaled cap
    # covers the measured speed too).
    K_R = np.empty(n)
    if static and p[_SCALED] > 0.5:
        for j in range(n):
            c = _ROBOT_HEADER + j * _CIRCLE_FIELDS
            v = abs(math.sqrt(robot[c + 2] ** 2 + robot[c + 3] ** 2))
            K_R[j] = _maximum(v, cap)
    elif static:
        for j in range(n):
            K_R[j] = p[2]
    else:
        T_B_cap, _ = _brake(cap, p)
        horizon = T_R + T_B_cap
        for j in range(n):
            c = _ROBOT_HEADER + j * _CIRCLE_FIELDS
            v = abs(math.sqrt(robot[c + 2] ** 2 + robot[c + 3] ** 2))
            K_R[j] = max(v, min(cap, v + p[15] * horizon))
    # Per circle: the robot outer radius, T_B of eq. (1) and the contact floor.
    robot_outer = np.empty(n)
    T_B = np.empty(n)
    floor = np.empty(n)
    for j in range(n):
        speed = p[2] if p[12] > 0.5 else K_R[j]
        T_B[j], S_s = _brake(speed, p)
        robot_outer[j] = K_R[j] * T_R + S_s + p[7] + p[9]
        _, S_real = _brake(K_R[j], p)
        floor[j] = p[5] + p[6] + p[8] + p[9] + (K_R[j] * T_R + S_real)
        radii[j] = p[6]
        radii[n + j] = robot_outer[j]
    best = -1
    best_margin = np.inf
    nan_found = False
    violated = False
    clear = True
    slow = False
    any_valid = False
    for k in range(K):
        row = _HEADER + k * _FIELDS
        valid = tracks[row + _VALID] > 0.5
        if valid:
            any_valid = True
            x, y = tracks[row + _X], tracks[row + _Y]
            vx, vy = tracks[row + _VX], tracks[row + _VY]
            K_H = p[1] if static else max(math.sqrt(vx**2 + vy**2), p[13])
            human_outer_max = -np.inf
            radii[2 * n + k] = p[5]
        else:
            radii[2 * n + k] = 0.0
            radii[2 * n + K + k] = 0.0
        for j in range(n):
            i = k * n + j
            if valid:
                c0 = _ROBOT_HEADER + j * _CIRCLE_FIELDS
                rx, ry, rvx, rvy = robot[c0], robot[c0 + 1], robot[c0 + 2], robot[c0 + 3]
                dx = x - rx
                dy = y - ry
                distance = math.sqrt(dx**2 + dy**2)
                human_outer = K_H * (T_R + T_B[j]) + p[5] + p[8]
                if math.isnan(human_outer) or math.isnan(human_outer_max):
                    human_outer_max = np.nan
                elif human_outer > human_outer_max:
                    human_outer_max = human_outer
                if directional:
                    c_h, V_h, c_r = _closing(x, y, vx, vy, rx, ry, rvx, rvy, K_R[j], p)
                    separation = _directional(p, K_R[j], c_h, V_h, c_r)
                else:
                    separation = robot_outer[j] + human_outer
                    if p[14] > 0.5:
                        separation = _maximum(separation, floor[j])
                margin = distance - separation
                pairs[1, k, j] = distance
                pairs[2, k, j] = separation
                # Appendix D (systems.separation.contact_quantities).
                if distance == 0.0:
                    closing = 0.0
                    ttc = 0.0
                else:
                    closing = -((vx - rvx) * dx + (vy - rvy) * dy) / distance
                    ttc = distance / closing if closing > 0.0 else np.inf
                pairs[3, k, j] = closing
                pairs[4, k, j] = ttc
                if math.isfinite(ttc):
                    pairs[5, k, j] = ttc * closing
                    pairs[6, k, j] = rx + ttc * rvx
                    pairs[7, k, j] = ry + ttc * rvy
                else:
                    pairs[5, k, j] = np.inf
                    pairs[6, k, j] = np.nan
                    pairs[7, k, j] = np.nan
            else:
                margin = np.inf
                pairs[1, k, j] = np.nan
                pairs[2, k, j] = np.nan
                pairs[3, k, j] = np.nan
                pairs[4, k, j] = np.inf
                pairs[5, k, j] = np.inf
                pairs[6, k, j] = np.nan
                pairs[7, k, j] = np.nan
            pairs[0, k, j] = margin
            # np.argmin: the first NaN, else the first smallest.
            if math.isnan(margin):
                if not nan_found:
                    nan_found = True
                    best = i
            elif not nan_found and (best < 0 or margin < best_margin):
                best = i
                best_margin = margin
            violated = violated or not margin >= 0.0
            clear = clear and margin >= p[20]
            slow = slow or margin < p[21]
        if valid:
            radii[2 * n + K + k] = human_outer_max
    if any_valid:
        k, j = best // n, best % n
        limiting[0] = k
        limiting[1] = j
        limiting[2] = pairs[1, k, j]
        limiting[3] = pairs[2, k, j]
        limiting[4] = pairs[0, k, j]
        limiting[5] = tracks[_HEADER + k * _FIELDS + _ID]
    else:
        limiting[0] = -1.0
        limiting[1] = -1.0
        limiting[2] = np.nan
        limiting[3] = np.nan
        limiting[4] = np.nan
        limiting[5] = -1.0
    flags[0] = violated
    flags[1] = clear
    flags[2] = slow


@numba.njit(cache=True)
def _maximum(a, b):
    """np.maximum: NaN if either is NaN."""
    if math.isnan(a) or math.isnan(b):
        return np.nan
    return max(a, b)


@numba.njit(cache=True)
def _minimum(a, b):
    """np.minimum: NaN if either is NaN."""
    if math.isnan(a) or math.isnan(b):
        return np.nan
    return min(a, b)


# ---------------------------------------------------------------------------------------------
# The strategies (systems.ssm_strategies), compiled.


@numba.njit(cache=True)
def _floor(separation, K_R, p):
    """separation raised to the contact floor at K_R (when the floor is on)."""
    if p[14] <= 0.5:
        return separation
    _, S_real = _brake(K_R, p)
    return _maximum(separation, p[5] + p[6] + p[8] + p[9] + (K_R * p[3] + S_real))


@numba.njit(cache=True)
def _closure(c0, a, V, H):
    """ssm_strategies.closure for scalars."""
    c = _minimum(c0, V)
    t_star = (V - c) / a
    if t_star >= H:
        return c * H + 0.5 * a * H * H
    return c * t_star + 0.5 * a * t_star * t_star + V * (H - t_star)


@numba.njit(cache=True)
def _eq1(p, K_R, K_H):
    """ssm_strategies.eq1_separation for scalars."""
    speed = p[2] if p[12] > 0.5 else K_R
    T_B, S_s = _brake(speed, p)
    robot_outer = K_R * p[3] + S_s + p[7] + p[9]
    human_outer = K_H * (p[3] + T_B) + p[5] + p[8]
    return _floor(robot_outer + human_outer, K_R, p)


@numba.njit(cache=True)
def _directional(p, K_R, c_h, V_h, c_r):
    """ssm_strategies.directional_separation for scalars."""
    speed = p[2] if p[12] > 0.5 else K_R
    T_B, S_s = _brake(speed, p)
    T_R = p[3]
    a = p[15]
    D_h = _maximum(_closure(c_h, p[_HUMAN_ACCELERATION], V_h, T_R + T_B), 0.0)
    c = _minimum(c_r, K_R)
    heading = _minimum(c + a * T_R, K_R) > 0.0
    D_r = _maximum(_closure(c, a, K_R, T_R), 0.0) + (S_s if heading else 0.0)
    robot_part = D_r + p[7] + p[9]
    human_part = D_h + p[5] + p[8]
    return _floor(robot_part + human_part, K_R, p)


@numba.njit(cache=True)
def _closing(x, y, vx, vy, rx, ry, rvx, rvy, K_R, p):
    """ssm_strategies.closing_speeds for one pair: (c_h, V_h, c_r)."""
    dx = x - rx
    dy = y - ry
    distance = math.sqrt(dx**2 + dy**2)
    e = p[_VELOCITY_UNCERTAINTY]
    V_h = _maximum(p[1], math.sqrt(vx**2 + vy**2) + e)
    if distance == 0.0:
        return V_h, V_h, K_R
    return -(vx * dx + vy * dy) / distance + e, V_h, (rvx * dx + rvy * dy) / distance


@numba.njit(cache=True)
def _fits(p, v, target, kh, ch, vh, cr, kind, n):
    """Whether every constraint i < n holds at robot speed v."""
    for i in range(n):
        if kind[i] > 0.5:
            s = _directional(p, v, ch[i], vh[i], cr[i])
        else:
            s = _eq1(p, v, kh[i])
        if not s <= target[i]:
            return False
    return True


@numba.njit(cache=True)
def scaled_cap_into(p, v_max, target, kh, ch, vh, cr, kind):
    """ssm_strategies.scaled_cap over constraints (target D - lead, K_H, c_h, V_h, c_r, kind
    0 eq. (1) / 1 directional): the largest v in [0, v_max] that fits them all, -1 if none."""
    n = target.shape[0]
    m = 0
    for i in range(n):  # keep the binding constraints, in order
        if kind[i] > 0.5:
            s = _directional(p, v_max, ch[i], vh[i], cr[i])
        else:
            s = _eq1(p, v_max, kh[i])
        if not s <= target[i]:
            target[m], kh[m], ch[m], vh[m], cr[m], kind[m] = (
                target[i],
                kh[i],
                ch[i],
                vh[i],
                cr[i],
                kind[i],
            )
            m += 1
    if m == 0:
        return v_max
    if not _fits(p, 0.0, target, kh, ch, vh, cr, kind, m):
        return -1.0
    lo = 0.0
    hi = v_max
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if _fits(p, mid, target, kh, ch, vh, cr, kind, m):
            lo = mid
        else:
            hi = mid
    return lo


@numba.njit(cache=True)
def _solve_real(tracks, robot, K, p, lead):
    """The scaled cap of the valid human slots x robot circles (checked finite)."""
    n = _CIRCLES
    target = np.empty(K * n)
    kh = np.empty(K * n)
    ch = np.zeros(K * n)
    vh = np.zeros(K * n)
    cr = np.zeros(K * n)
    kind = np.zeros(K * n)
    directional = p[_DIRECTIONAL] > 0.5
    static = p[0] > 0.5
    m = 0
    for k in range(K):
        row = _HEADER + k * _FIELDS
        if not tracks[row + _VALID] > 0.5:
            continue
        x, y = tracks[row + _X], tracks[row + _Y]
        vx, vy = tracks[row + _VX], tracks[row + _VY]
        K_H = p[1] if static else max(math.sqrt(vx**2 + vy**2), p[13])
        for j in range(n):
            c0 = _ROBOT_HEADER + j * _CIRCLE_FIELDS
            rx, ry, rvx, rvy = robot[c0], robot[c0 + 1], robot[c0 + 2], robot[c0 + 3]
            target[m] = math.sqrt((x - rx) ** 2 + (y - ry) ** 2) - lead
            kh[m] = K_H
            if directional:
                # The robot closes at most at the cap: c_r is clipped to v in the solve.
                ch[m], vh[m], cr[m] = _closing(x, y, vx, vy, rx, ry, rvx, rvy, np.inf, p)
                kind[m] = 1.0
            m += 1
    return scaled_cap_into(p, p[16], target[:m], kh[:m], ch[:m], vh[:m], cr[:m], kind[:m])


# ---------------------------------------------------------------------------------------------
# Virtual humans (systems.virtual_humans: region_circle_distances, region_owners), compiled.


@numba.njit(cache=True)
def region_circle_distances_into(polygons, counts, points, out):
    """out (R, M) = virtual_humans.region_circle_distances(polygons, counts, points), looking
    only at the used vertices of the used rows."""
    for r in range(polygons.shape[0]):
        count = counts[r]
        for m in range(points.shape[0]):
            px, py = points[m, 0], points[m, 1]
            nearest = np.inf
            crossings = 0
            for i in range(count):
                nxt = i + 1 if i + 1 < count else 0
                ax, ay = polygons[r, i, 0], polygons[r, i, 1]
                bx, by = polygons[r, nxt, 0], polygons[r, nxt, 1]
                abx = bx - ax
                aby = by - ay
                apx = px - ax
                apy = py - ay
                length2 = abx**2 + aby**2
                if length2 > 0.0:
                    s = (apx * abx + apy * aby) / length2
                else:
                    s = 0.0
                if s < 0.0:  # np.clip(s, 0, 1), NaN staying NaN
                    s = 0.0
                elif s > 1.0:
                    s = 1.0
                dx = apx - s * abx
                dy = apy - s * aby
                edge = math.sqrt(dx * dx + dy * dy)
                if math.isnan(edge) or math.isnan(nearest):  # np.min propagates NaN
                    nearest = np.nan
                elif edge < nearest:
                    nearest = edge
                if (ay > py) != (by > py):
                    x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
                    if px < x_cross:
                        crossings += 1
            out[r, m] = 0.0 if (crossings % 2 == 1 and count >= 3) else nearest


@numba.njit(cache=True)
def region_owners_into(kinds, counts, polygons, tracks, K, max_radius, margin, dynamic, owner):
    """owner (R,) = virtual_humans.region_owners(...) for a tracks vector (not None)."""
    owner[:] = -1.0
    for r in range(polygons.shape[0]):
        if kinds[r] != dynamic or not counts[r] > 0:
            continue
        for k in range(K):
            row = _HEADER + k * _FIELDS
            if not tracks[row + _VALID] > 0.5:
                continue
            cx, cy = tracks[row + _X], tracks[row + _Y]
            radius = tracks[row + _RADIUS]
            radius = np.nan if math.isnan(radius) else min(radius, max_radius)
            reach = radius + margin
            holds = True
            for v in range(counts[r]):
                dx = polygons[r, v, 0] - cx
                dy = polygons[r, v, 1] - cy
                if not math.sqrt(dx**2 + dy**2) <= reach:
                    holds = False
                    break
            if holds:
                owner[r] = tracks[row + _ID]
                break


# ---------------------------------------------------------------------------------------------
# The whole occlusion input (systems.virtual_humans.parse_occlusion, the controller's virtual
# humans, their decision flags, limiting region and scaled cap) in one call.

_REGIONS_HEADER = len(formats.REGIONS_HEADER)
_REGION_HEADER = len(formats.REGION_HEADER)
_STATIC_KIND = float(formats.STATIC)
_DYNAMIC_KIND = float(formats.DYNAMIC)
_STALE = int(StopReason.STALE_TRACKS)
_OCCLUSION = int(StopReason.OCCLUSION)
OCCLUSION_INFO = ("cap", "limiting", "region", "circle", "occluded", "clear", "slow")
"""The fields of `occlusion_into`'s info array."""


@numba.njit(cache=True)
def _round_half_even(x):
    """np.round for a finite scalar."""
    r = math.floor(x)
    diff = x - r
    if diff > 0.5:
        return r + 1.0
    if diff < 0.5:
        return r
    return r if r % 2.0 == 0.0 else r + 1.0


@numba.njit(cache=True)
def robot_speeds_into(robot, p, cap, out):
    """K_R per robot circle (ssm_geometry.robot_speeds with the cap K_R covers)."""
    static = p[0] > 0.5
    if static and p[_SCALED] > 0.5:
        for j in range(_CIRCLES):
            c = _ROBOT_HEADER + j * _CIRCLE_FIELDS
            out[j] = _maximum(abs(math.sqrt(robot[c + 2] ** 2 + robot[c + 3] ** 2)), cap)
    elif static:
        for j in range(_CIRCLES):
            out[j] = p[2]
    else:
        T_B_cap, _ = _brake(cap, p)
        horizon = p[3] + T_B_cap
        for j in range(_CIRCLES):
            c = _ROBOT_HEADER + j * _CIRCLE_FIELDS
            v = abs(math.sqrt(robot[c + 2] ** 2 + robot[c + 3] ** 2))
            out[j] = max(v, min(cap, v + p[15] * horizon))


@numba.njit(cache=True)
def occlusion_into(
    t,
    vector,
    V,
    tracks,
    K,
    robot,
    p,
    cover,
    lead,
    q,
    margins,
    distances,
    separations,
    kinds,
    owner,
    info,
):
    """The virtual humans of one occlusion_regions vector; returns (fault code, parsed).

    vector: the input (size checked by the caller); V: max vertices; tracks, robot: the
    checked input vectors; cover: the cap K_R covers; lead: the scaled cap is solved at
    D - lead; q: [track_timeout, owner max radius, owner margin]. Written when parsed:
    margins, distances (R, 4), separations (4,), kinds, owner (R,) as OcclusionAssessment
    holds them (margins NaN with a fault) and info (`OCCLUSION_INFO`): the scaled cap of the
    virtual humans (NaN with a fault), whether any margin is not +inf, the argmin region and
    circle, and the flags [any margin not >= 0, every margin >= resume_hysteresis, any
    margin < slow_margin]."""
    R = margins.shape[0]
    nonzero = False
    for i in range(vector.shape[0]):
        if vector[i] != 0.0:  # NaN too
            nonzero = True
            break
    if not nonzero:
        return _STARTUP, False
    for i in range(vector.shape[0]):
        if not math.isfinite(vector[i]):
            return _INVALID, False
    stamp, header_valid, count = vector[0], vector[1], vector[2]
    stride = _REGION_HEADER + 2 * V
    counts = np.zeros(R, dtype=np.int64)
    n_used = 0
    bad = False
    for r in range(R):
        row = _REGIONS_HEADER + r * stride
        if vector[row] > 0.5:
            n_used += 1
            kind = _round_half_even(vector[row + 1])
            n = _round_half_even(vector[row + 2])
            if kind != _STATIC_KIND and kind != _DYNAMIC_KIND:
                bad = True
            if n < 1.0 or n > V:
                bad = True
            else:
                counts[r] = int(n)
            kinds[r] = kind
        else:
            kinds[r] = 0.0
    if bad or count != n_used:
        return _INVALID, False
    fault = NO_FAULT
    if t - stamp > q[0] + _TIME_EPSILON:
        fault = _STALE
    elif header_valid <= 0.5 and n_used == 0:
        fault = _OCCLUSION
    polygons = np.zeros((R, V, 2))
    for r in range(R):
        row = _REGIONS_HEADER + r * stride + _REGION_HEADER
        for v in range(counts[r]):
            polygons[r, v, 0] = vector[row + 2 * v]
            polygons[r, v, 1] = vector[row + 2 * v + 1]
    points = np.empty((_CIRCLES, 2))
    for j in range(_CIRCLES):
        points[j, 0] = robot[_ROBOT_HEADER + j * _CIRCLE_FIELDS]
        points[j, 1] = robot[_ROBOT_HEADER + j * _CIRCLE_FIELDS + 1]
    region_circle_distances_into(polygons, counts, points, distances)
    region_owners_into(kinds, counts, polygons, tracks, K, q[1], q[2], _DYNAMIC_KIND, owner)
    K_R = np.empty(_CIRCLES)
    robot_speeds_into(robot, p, cover, K_R)
    for j in range(_CIRCLES):
        separations[j] = _eq1(p, K_R[j], p[1])
    n_counted = 0
    for r in range(R):
        counted = kinds[r] > 0.0 and owner[r] < 0.0
        for j in range(_CIRCLES):
            if counted:
                margins[r, j] = distances[r, j] - separations[j]
                n_counted += 1
            else:
                margins[r, j] = np.inf
                distances[r, j] = np.nan
            if fault != NO_FAULT:
                margins[r, j] = np.nan
    # The scaled cap of the counted regions at their nearest points (eq. (1) at human_speed).
    info[0] = np.nan
    if fault == NO_FAULT:
        info[0] = p[16]
        if p[_SCALED] > 0.5 and n_counted > 0:
            target = np.empty(n_counted)
            m = 0
            for r in range(R):
                for j in range(_CIRCLES):
                    if math.isfinite(distances[r, j]):
                        target[m] = distances[r, j] - lead
                        m += 1
            kh = np.full(m, p[1])
            zeros = np.zeros(m)
            info[0] = scaled_cap_into(
                p, p[16], target[:m], kh, zeros, zeros.copy(), zeros.copy(), zeros.copy()
            )
    # The limiting region (np.argmin: the first NaN, else the first smallest) and the flags.
    best = -1
    best_margin = np.inf
    nan_found = False
    limiting = False
    occluded = False
    clear = True
    slow = False
    for r in range(R):
        for j in range(_CIRCLES):
            margin = margins[r, j]
            if margin != np.inf:
                limiting = True
            if math.isnan(margin):
                if not nan_found:
                    nan_found = True
                    best = r * _CIRCLES + j
            elif not nan_found and (best < 0 or margin < best_margin):
                best = r * _CIRCLES + j
                best_margin = margin
            occluded = occluded or not margin >= 0.0
            clear = clear and margin >= p[20]
            slow = slow or margin < p[21]
    info[1] = limiting
    info[2] = best // _CIRCLES if best >= 0 else 0
    info[3] = best % _CIRCLES if best >= 0 else 0
    info[4] = occluded
    info[5] = clear
    info[6] = slow
    return fault, True
