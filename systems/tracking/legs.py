"""Points, legs and people of the laser tracker (NISTIR 7851 §3 (a), (c)).

Registration of beams into the robot frame R, clustering of one scanner's
foreground beams into leg candidates, merging legs seen by several scanners,
and pairing legs into people.
"""

import dataclasses as dc
import functools

import numpy as np
from scipy.optimize import linear_sum_assignment

from systems import kernel_tools
from systems.geometry2d import Pose2d
from systems.tracking.kernels import cluster_centres
from systems.tracking.params import HumanTrackerParams

# The cost of a forbidden pairing in linear_sum_assignment.
BIG_COST = 1e9


@dc.dataclass(frozen=True)
class ScannerConfig:
    """One scanner: its name, registration X_RS and beam angles (rad, in S)."""

    name: str
    X_RS: Pose2d
    angles: np.ndarray

    @functools.cached_property
    def u_R(self) -> np.ndarray:
        """Unit beam directions expressed in R, (N, 2)."""
        u_S = np.column_stack((np.cos(self.angles), np.sin(self.angles)))
        return self.X_RS.rotate(u_S)

    @functools.cached_property
    def p_RS(self) -> np.ndarray:
        """The scanner origin in R."""
        return self.X_RS.translation()

    @property
    def num_beams(self) -> int:
        return int(np.asarray(self.angles).size)

    @functools.cached_property
    def resolution(self) -> float:
        """The angle between neighbouring beams (rad; the median step, 0 for one beam)."""
        angles = np.asarray(self.angles, dtype=float)
        return float(np.median(np.abs(np.diff(angles)))) if angles.size > 1 else 0.0


def scan_points(config: ScannerConfig, ranges: np.ndarray, beams: np.ndarray) -> np.ndarray:
    """Points p_R (len(beams), 2) of the given beam indices."""
    return config.p_RS + ranges[beams, None] * config.u_R[beams]


def cluster_legs(
    config: ScannerConfig, ranges: np.ndarray, foreground: np.ndarray, params: HumanTrackerParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clusters one scanner's foreground beams into leg candidates.

    Returns (points_R (n, 2), leg centres in R (m, 2), points per leg (m,)).
    """
    beams = np.flatnonzero(foreground)
    points = scan_points(config, ranges, beams)
    if beams.size < params.min_cluster_points:
        return points, np.empty((0, 2)), np.empty(0)
    if kernel_tools.enabled() and np.all(np.isfinite(points)):
        centres, counts = cluster_centres(
            points,
            beams,
            np.asarray(ranges, dtype=float),
            np.asarray(foreground, dtype=bool),
            config.p_RS,
            float(params.min_cluster_points),
            float(params.max_beam_gap),
            float(params.cluster_jump_distance),
            float(params.max_leg_width),
            float(params.leg_center_offset),
            config.resolution,
            float(params.leg_min_width),
            float(params.leg_min_points_width),
        )
        return points, centres, counts
    # Break between consecutive foreground beams at a jump, or where a beam known
    # not to be foreground lies between (NaN beams are unknown and bridge).
    known_other = ~foreground & ~np.isnan(ranges)
    cumulative = np.cumsum(known_other)
    gaps = cumulative[beams[1:]] - cumulative[beams[:-1]]
    steps = np.hypot(*np.diff(points, axis=0).T)
    breaks = (gaps > params.max_beam_gap) | (steps > params.cluster_jump_distance)
    label = np.concatenate(([0], np.cumsum(breaks)))
    # Split clusters wider than a leg into equal pieces along their chord, so that
    # a large object (a cart, two people close together) is never reduced to a
    # single small circle.
    first = np.flatnonzero(np.concatenate(([True], breaks)))
    last = np.concatenate((first[1:] - 1, [beams.size - 1]))
    chord = points[last] - points[first]
    width = np.hypot(chord[:, 0], chord[:, 1])
    if np.any(width > params.max_leg_width):
        pieces = np.ceil(width / params.max_leg_width)
        direction = chord / np.maximum(width, 1e-12)[:, None]
        along = np.einsum("ij,ij->i", points - points[first][label], direction[label])
        piece = np.clip(
            np.floor(along * (pieces / np.maximum(width, 1e-12))[label]), 0, pieces[label] - 1
        )
        key = np.maximum.accumulate(label * (np.max(pieces) + 1) + piece)
        label = np.concatenate(([0], np.cumsum(np.diff(key) != 0)))
    counts = np.bincount(label)
    centroid = (
        np.column_stack((np.bincount(label, points[:, 0]), np.bincount(label, points[:, 1])))
        / counts[:, None]
    )
    keep = counts >= params.min_cluster_points
    if params.leg_min_width > 0 or params.leg_min_points_width > 0:
        keep &= leg_shape_ok(config, points, label, counts, centroid, params)
    centroid, counts = centroid[keep], counts[keep]
    # The scanner sees the front surface: move the centre away from the scanner.
    # For a circle sampled uniformly across its width the visible points lie on
    # average π/4·radius in front of the centre, hence the default offset.
    away = centroid - config.p_RS
    away /= np.maximum(np.hypot(away[:, 0], away[:, 1]), 1e-12)[:, None]
    return points, centroid + params.leg_center_offset * away, counts.astype(float)


def leg_shape_ok(
    config: ScannerConfig,
    points: np.ndarray,
    label: np.ndarray,
    counts: np.ndarray,
    centroid: np.ndarray,
    params: HumanTrackerParams,
) -> np.ndarray:
    """Which clusters (labels 0..m−1 of points, in angular order) have a leg's shape:

    - chord (first to last point) at least ``leg_min_width``: a leg is a few cm across
      at any range, a flickering beam or a wall's edge is one or two points;
    - at least ``leg_min_points_width / (range · resolution)`` points: the beams a leg
      that wide spans at the cluster's range with this scanner's resolution, so a
      cluster of too few returns for its range (speckle, a grazing wall) is no leg.
      (Legs wider than ``max_leg_width`` were split before, see cluster_legs.)
    """
    first = np.flatnonzero(np.concatenate(([True], np.diff(label) != 0)))
    last = np.concatenate((first[1:] - 1, [label.size - 1]))
    chord = points[last] - points[first]
    width = np.hypot(chord[:, 0], chord[:, 1])
    away = centroid - config.p_RS
    distance = np.hypot(away[:, 0], away[:, 1])
    return (width >= params.leg_min_width) & (
        counts * distance * config.resolution >= params.leg_min_points_width
    )


def merge_legs(
    leg_sets: list[tuple[np.ndarray, np.ndarray]], merge_distance: float
) -> tuple[np.ndarray, np.ndarray]:
    """Merges leg candidates of several scanners (in R) that are the same leg.

    leg_sets holds (centres (m, 2), weights (m,)) per scanner. Legs of
    different scanners within merge_distance are matched one to one (optimal
    assignment) and averaged with their point-count weights.
    """
    legs = np.empty((0, 2))
    weights = np.empty(0)
    for centres, counts in leg_sets:
        if centres.shape[0] == 0:
            continue
        if legs.shape[0] == 0:
            legs, weights = centres.copy(), counts.copy()
            continue
        distance = np.hypot(
            legs[:, None, 0] - centres[None, :, 0], legs[:, None, 1] - centres[None, :, 1]
        )
        close = distance <= merge_distance
        if not np.any(close):
            rows = cols = np.empty(0, dtype=int)
        else:
            rows, cols = linear_sum_assignment(np.where(close, distance, BIG_COST))
            ok = close[rows, cols]
            rows, cols = rows[ok], cols[ok]
        total = weights[rows] + counts[cols]
        legs[rows] = (
            legs[rows] * weights[rows, None] + centres[cols] * counts[cols, None]
        ) / total[:, None]
        weights[rows] = total
        rest = np.ones(centres.shape[0], dtype=bool)
        rest[cols] = False
        legs = np.vstack((legs, centres[rest]))
        weights = np.concatenate((weights, counts[rest]))
    return legs, weights


EXACT_COMPONENT_SIZE = 12


NO_TRACKS = np.empty((0, 2))
"""No track positions: pair_legs pairs the legs by their distances alone."""


def leg_owners(legs: np.ndarray, tracks: np.ndarray, gate: float) -> np.ndarray:
    """Per leg, the index of the nearest of the track positions `tracks` (K, 2) within
    `gate`, or −1 (ties: the lowest index)."""
    owner = np.full(legs.shape[0], -1, dtype=np.int64)
    if legs.shape[0] == 0 or tracks.shape[0] == 0:
        return owner
    distance = np.hypot(
        legs[:, None, 0] - tracks[None, :, 0], legs[:, None, 1] - tracks[None, :, 1]
    )
    nearest = np.argmin(distance, axis=1)
    near = distance[np.arange(legs.shape[0]), nearest] <= gate
    owner[near] = nearest[near]
    return owner


def pair_legs(
    legs: np.ndarray,
    pairing_distance: float,
    tracks: np.ndarray = NO_TRACKS,
    gate: float = 0.0,
    separation: float = 0.0,
) -> list[tuple[int, int]]:
    """Groups legs into people: a list of (i, j), with j = −1 for a one-leg person.

    The pairing is a maximum-weight matching on the graph of legs within
    pairing_distance, with weight 2·pairing_distance − distance per pair. Every
    pair weighs more than pairing_distance, so the matching first maximises the
    number of pairs, then minimises their total length. It is solved exactly per
    connected component, or greedily (shortest first) in a component of more
    than 12 legs (equal distances in the order of the legs).

    Track-guided (separation > 0): `tracks` (K, 2) are the people being tracked,
    predicted to the scan. A leg within `gate` of a track belongs to the nearest one
    (leg_owners), and two legs belonging to tracks at least `separation` apart are
    never paired: they are the legs of two people walking close, and their midpoint
    is nobody. Tracks nearer each other than that may be one person twice, whose legs
    still pair.
    """
    n = legs.shape[0]
    if n == 0:
        return []
    distance = np.hypot(legs[:, None, 0] - legs[None, :, 0], legs[:, None, 1] - legs[None, :, 1])
    adjacent = distance <= pairing_distance
    np.fill_diagonal(adjacent, False)
    if separation > 0 and tracks.shape[0] > 1:
        owner = leg_owners(legs, tracks, gate)
        owned = owner >= 0
        a, b = tracks[owner][:, None, :], tracks[owner][None, :, :]
        apart = np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1]) >= separation
        adjacent &= ~(owned[:, None] & owned[None, :] & apart)
    component = -np.ones(n, dtype=int)
    result = []
    for seed in range(n):
        if component[seed] >= 0:
            continue
        members = [seed]
        component[seed] = seed
        stack = [seed]
        while stack:
            i = stack.pop()
            for j in np.flatnonzero(adjacent[i] & (component < 0)):
                component[j] = seed
                members.append(int(j))
                stack.append(int(j))
        if len(members) == 1:
            result.append((seed, -1))
        elif len(members) == 2:
            result.append((members[0], members[1]))
        elif len(members) <= EXACT_COMPONENT_SIZE:
            result.extend(_exact_pairing(members, distance, adjacent, pairing_distance))
        else:
            result.extend(_greedy_pairing(members, distance, adjacent))
    return result


def _exact_pairing(members, distance, adjacent, pairing_distance):
    weight = 2.0 * pairing_distance - distance

    @functools.cache
    def best(mask: int) -> tuple[float, tuple]:
        if mask == 0:
            return 0.0, ()
        low = (mask & -mask).bit_length() - 1
        rest = mask & ~(1 << low)
        value, pairs = best(rest)
        choice = (value, ((members[low], -1), *pairs))
        i = members[low]
        for bit in range(len(members)):
            if rest >> bit & 1 and adjacent[i, members[bit]]:
                value, pairs = best(rest & ~(1 << bit))
                value += weight[i, members[bit]]
                if value > choice[0]:
                    choice = (value, ((i, members[bit]), *pairs))
        return choice

    return list(best((1 << len(members)) - 1)[1])


def _greedy_pairing(members, distance, adjacent):
    members = np.asarray(members)
    sub = distance[np.ix_(members, members)]
    ok = adjacent[np.ix_(members, members)]
    order = np.dstack(np.unravel_index(np.argsort(sub, axis=None, kind="stable"), sub.shape))[0]
    used = np.zeros(members.size, dtype=bool)
    result = []
    for a, b in order:
        if a < b and ok[a, b] and not used[a] and not used[b]:
            used[a] = used[b] = True
            result.append((int(members[a]), int(members[b])))
    result.extend((int(members[a]), -1) for a in np.flatnonzero(~used))
    return result
