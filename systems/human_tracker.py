"""Laser-scanner human tracker (NISTIR 7851 §3).

The pipeline of §3, as plain numpy classes, then a thin Drake LeafSystem:

(a) **Registration.** Each scanner S has a pose X_RS in the robot frame R. Every
    range is turned into a point in R. All outputs are in R.
(b) **Background.** :class:`BackgroundModel` records ``background_frames``
    scans per scanner and keeps one robust range per beam. That range is a low
    quantile of the finite returns, or +inf when the beam mostly sees nothing.
    A return is foreground only if it is nearer than the background by
    ``background_margin + min(k·σ, background_sigma_margin_max)``. Beams that
    hit the background are never processed. The background is re-recorded only
    on an explicit command. Nothing ever learns into it, so a person standing
    still stays foreground for ever (§3: "This eliminates the problem where
    someone stands still ... and eventually is considered background").
(c) **Legs and people.** Foreground beams of one scanner are clustered in
    angular order. A cluster breaks at a jump distance, or at any beam between
    that is known not to be foreground. NaN beams are unknown and do not break
    a cluster. Each leg centre is the cluster centroid pushed away from the
    scanner by ``leg_center_offset``, because a scanner sees the front surface
    of a leg. Legs seen by scanners whose scans are fused (stamps within
    ``scan_fusion_window``) are merged in R. Legs are then paired into people by
    an exact maximum-weight matching within ``pairing_distance``. A person may
    have one visible leg.
(d) **Association.** The Mahalanobis gate uses the innovation covariance S,
    together with a maximum Euclidean gate. A globally optimal assignment
    (``scipy.optimize.linear_sum_assignment``) then minimises d² + ln det S.
(e) **Filtering.** Each track has a constant-velocity Kalman filter with state
    [x, y, vx, vy]. Its process noise is continuous white acceleration of
    spectral density ``acceleration_variance``; its measurement variances are
    ``measurement_std²`` for a leg pair and ``single_leg_measurement_std²`` for
    one leg. The scanners are not synchronised, so every scan is processed in
    stamp order and the tracks are predicted to that scan's own stamp.
(f) **Track management.** The rules are:

    - A new track is tentative. It becomes confirmed after ``confirm_hits``
      hits. Only confirmed tracks are output.
    - A tentative track that gets no hit for ``tentative_timeout`` is deleted.
    - A confirmed track with no hit for ``coast_after`` is *coasting*. It keeps
      predicting, at constant velocity for ``coast_cv_time``. After that its
      velocity decays to zero with time constant ``velocity_decay_time``, while
      its covariance keeps growing (the position std is capped at
      ``max_position_std``). Its output radius grows by the position std.
    - **Stop-safe deletion rule.** A confirmed track is deleted only if it is
      *not held*, and only when (i) its position has left the monitored region
      (the cell boundary), or (ii) it has had no hit for ``coast_timeout``.
      A track is *held* while its last measured position, or its current
      position, lies in the protected region. A held track is never deleted by
      the tracker. It stays at rest where it was lost, with a growing radius,
      and the SSM keeps the robot stopped. Only an explicit command clears it:
      re-recording the background (or ``LaserPersonTracker.clear_tracks``).
      Losing a person near the robot must never fail open (REFERENCES.md §5).

**Health** (``healthy = 0`` makes the SSM stop the robot). The tracker is
unhealthy while any of these holds:

- no background exists, or one is being recorded, or the last recording failed
  because too many of its beams were dropouts;
- any scanner has not delivered a scan yet, its last scan was flagged invalid,
  more than ``max_dropout_fraction`` of its beams were NaN, or it has been
  silent for ``scanner_timeout``;
- there are more confirmed people than ``max_objects``, or the track table is
  full (nobody is ever dropped silently);
- an exception was raised while processing. That fault is latched until the
  next background recording.
"""

import copy
import dataclasses as dc
import functools
import logging
import math
import time
import warnings

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem
from scipy.optimize import linear_sum_assignment

from systems import formats
from systems.geometry2d import Pose2d

_logger = logging.getLogger(__name__)

_BIG_COST = 1e9


@dc.dataclass
class HumanTrackerParams:
    """Every tunable of the laser human tracker. SI units, frame R.

    Can be loaded with ``pydrake.common.yaml.yaml_load_typed``.
    """

    # Scanners.
    scan_period: float = 1.0 / 37.5        # s; also the LeafSystem update period
    min_range: float = 0.05                # m; nearer returns are ignored
    max_range: float = 30.0                # m; farther returns are treated as no return
    scanner_timeout: float = 0.2           # s without a new scan => unhealthy
    max_dropout_fraction: float = 0.2      # fraction of NaN beams in one scan => unhealthy
    scan_fusion_window: float = 0.014      # s; scans this close in stamp are fused

    # Background (b).
    background_frames: int = 10            # scans recorded per scanner
    background_quantile: float = 0.25      # low quantile of a beam's finite returns
    background_min_return_fraction: float = 0.5  # fewer finite returns => background inf
    background_margin: float = 0.1         # m; a return must be this much nearer ...
    background_sigma_gain: float = 3.0     # ... plus k·σ of the beam's recorded returns
    background_sigma_margin_max: float = 0.1   # m; cap of k·σ (no wide blind bands)
    background_max_unknown_fraction: float = 0.2  # beams mostly NaN while recording

    # Clustering and legs (c).
    cluster_jump_distance: float = 0.15    # m between consecutive foreground points
    max_beam_gap: int = 0                  # known non-foreground beams allowed inside a cluster
    min_cluster_points: int = 2            # a 0.12 m leg at 5.5 m spans 2-3 beams at 0.5°
    max_leg_width: float = 0.35            # m; wider clusters are split into pieces
    leg_radius: float = 0.06               # m
    leg_center_offset: float = 0.05        # m along the beam (≈ π/4 · leg_radius, see below)
    leg_merge_distance: float = 0.12       # m; same leg seen by two scanners

    # People.
    pairing_distance: float = 0.6          # m; two legs within this form one person
    person_radius: float = 0.36            # m; output radius (pairing_distance/2 + leg_radius)
    single_leg_radius: float = 0.66        # m; radius with only one leg seen lately
    pair_memory: float = 0.5               # s a two-leg hit keeps person_radius

    # Kalman filter (e).
    acceleration_variance: float = 1.0     # m²/s³, white-acceleration spectral density
    measurement_std: float = 0.03          # m, two-leg person measurement
    single_leg_measurement_std: float = 0.15   # m, one-leg person measurement
    initial_velocity_std: float = 2.0      # m/s (= K_H, the ISO 13855 worst case)
    max_position_std: float = 2.0          # m; covariance cap for coasting tracks

    # Association (d).
    gate_chi2: float = 13.8                # Mahalanobis d² gate (99.9 %, 2 dof)
    gate_distance: float = 0.8             # m; maximum Euclidean gate
    gate_sigma: float = 3.0                # coasting tracks: Euclidean gate = k·σ_pos ...
    reacquire_distance: float = 1.5        # m; ... capped here
    new_track_exclusion: float = 0.3       # m; no new track this close to an existing one

    # Track management (f).
    confirm_hits: int = 2
    tentative_timeout: float = 0.1         # s
    coast_after: float = 0.06              # s without a hit => coasting
    coast_cv_time: float = 0.3             # s of constant-velocity coasting
    velocity_decay_time: float = 0.5       # s, then the velocity decays to zero
    coast_timeout: float = 1.0             # s; deletion of non-held tracks
    monitored_region: list[float] = dc.field(
        default_factory=lambda: [-3.0, 3.0, -3.0, 3.0])   # x_min, x_max, y_min, y_max in R
    protected_region: list[float] = dc.field(
        default_factory=lambda: [-2.0, 2.0, -2.0, 2.0])   # x_min, x_max, y_min, y_max in R
    region_margin: float = 0.5             # m; measurements this far outside still associate

    # Capacities and timing budget.
    max_objects: int = 10                  # tracked_objects port capacity
    max_tracks: int = 64                   # internal table (tentative + confirmed)
    max_leg_clusters: int = 40             # leg_clusters port capacity (visualisation)
    processing_latency: float = 0.005      # s; carried for the timing budget, not applied

    def validate(self) -> "HumanTrackerParams":
        """Raises ValueError naming every bad field; returns self."""
        bad = []

        def check(name, ok):
            if not ok:
                bad.append(f"{name}={getattr(self, name)!r}")

        positive = (
            "scan_period", "max_range", "scanner_timeout", "background_margin",
            "cluster_jump_distance", "max_leg_width", "leg_radius", "leg_merge_distance",
            "pairing_distance", "person_radius", "single_leg_radius", "acceleration_variance",
            "measurement_std", "single_leg_measurement_std", "initial_velocity_std",
            "max_position_std", "gate_chi2", "gate_distance", "reacquire_distance",
            "gate_sigma", "tentative_timeout", "coast_after", "velocity_decay_time",
            "coast_timeout",
        )
        for name in positive:
            value = getattr(self, name)
            check(name, isinstance(value, (int, float)) and math.isfinite(value) and value > 0)
        non_negative = (
            "min_range", "scan_fusion_window", "background_sigma_gain",
            "background_sigma_margin_max", "leg_center_offset", "new_track_exclusion",
            "coast_cv_time", "pair_memory", "region_margin", "processing_latency",
        )
        for name in non_negative:
            value = getattr(self, name)
            check(name, isinstance(value, (int, float)) and math.isfinite(value) and value >= 0)
        for name in ("max_dropout_fraction", "background_max_unknown_fraction",
                     "background_quantile", "background_min_return_fraction"):
            check(name, 0.0 <= getattr(self, name) <= 1.0)
        check("min_range", self.min_range < self.max_range)
        check("background_frames", isinstance(self.background_frames, int)
              and self.background_frames >= 1)
        check("min_cluster_points", isinstance(self.min_cluster_points, int)
              and self.min_cluster_points >= 1)
        check("max_beam_gap", isinstance(self.max_beam_gap, int) and self.max_beam_gap >= 0)
        check("confirm_hits", isinstance(self.confirm_hits, int) and self.confirm_hits >= 1)
        for name in ("max_objects", "max_tracks", "max_leg_clusters"):
            check(name, isinstance(getattr(self, name), int) and getattr(self, name) >= 1)
        check("max_tracks", self.max_tracks >= self.max_objects)
        check("reacquire_distance", self.reacquire_distance >= self.gate_distance)
        for name in ("monitored_region", "protected_region"):
            region = getattr(self, name)
            check(name, len(region) == 4 and all(math.isfinite(v) for v in region)
                  and region[0] < region[1] and region[2] < region[3])
        if not bad and not _region_contains_region(self.monitored_region,
                                                    self.protected_region):
            bad.append(f"protected_region={self.protected_region!r} (not inside "
                       f"monitored_region={self.monitored_region!r})")
        if bad:
            raise ValueError("invalid HumanTrackerParams: " + ", ".join(bad))
        return self


def _region_contains_region(outer, inner) -> bool:
    return (outer[0] <= inner[0] and inner[1] <= outer[1]
            and outer[2] <= inner[2] and inner[3] <= outer[3])


def _inside(region, p: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Which of the points p (N, 2) lie in the rectangle [x_min, x_max, y_min, y_max]."""
    return ((p[:, 0] >= region[0] - margin) & (p[:, 0] <= region[1] + margin)
            & (p[:, 1] >= region[2] - margin) & (p[:, 1] <= region[3] + margin))


def _max_eigenvalue_2x2(a, b, c):
    """The larger eigenvalue of the symmetric matrices [[a, b], [b, c]] (vectorised)."""
    half_trace = 0.5 * (a + c)
    return half_trace + np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b * b, 0.0))


# ---------------------------------------------------------------------------
# (b) Background.


class BackgroundModel:
    """The static background of one scanner: one robust range per beam.

    ``start()`` clears the model and begins recording. ``add(ranges)`` feeds one
    scan; after ``frames`` scans the model is built:

    - A beam whose non-NaN samples are finite less than ``min_return_fraction``
      of the time has background +inf: it mostly sees nothing.
    - Otherwise the background is the ``quantile`` of its finite samples, and
      σ is the beam's robust (MAD) spread.
    - A beam that was NaN in more than half the frames is *unknown*. Its
      background is +inf, so every return in it counts as foreground, which is
      stop-safe. If more than ``max_unknown_fraction`` of the beams are unknown,
      the recording has *failed* and the tracker stays unhealthy.

    ``foreground(ranges)`` is True where range < background − threshold, with
    threshold = margin + min(sigma_gain·σ, sigma_margin_max). NaN (unknown)
    and +inf (no return) are never foreground.
    """

    def __init__(self, num_beams: int, params: HumanTrackerParams):
        self.num_beams = int(num_beams)
        self.frames = int(params.background_frames)
        self.quantile = float(params.background_quantile)
        self.min_return_fraction = float(params.background_min_return_fraction)
        self.margin = float(params.background_margin)
        self.sigma_gain = float(params.background_sigma_gain)
        self.sigma_margin_max = float(params.background_sigma_margin_max)
        self.max_unknown_fraction = float(params.background_max_unknown_fraction)
        self.ranges = np.full(self.num_beams, np.inf)
        self.sigma = np.zeros(self.num_beams)
        self.threshold = np.full(self.num_beams, np.inf)   # ranges − margin − k·σ
        self.unknown_fraction = 0.0
        self.ready = False
        self.failed = False
        self.recording = False
        self._buffer = None
        self._count = 0

    def start(self) -> None:
        """Forgets the model and starts a new recording."""
        self.ranges = np.full(self.num_beams, np.inf)
        self.sigma = np.zeros(self.num_beams)
        self.threshold = np.full(self.num_beams, np.inf)
        self.ready = False
        self.failed = False
        self.recording = True
        self._buffer = np.empty((self.frames, self.num_beams))
        self._count = 0

    def add(self, ranges: np.ndarray) -> bool:
        """Adds one recorded scan; returns True when the model has just been built."""
        if not self.recording:
            return False
        ranges = np.asarray(ranges, dtype=float)
        if ranges.shape != (self.num_beams,):
            raise ValueError(f"scan has {ranges.size} beams, expected {self.num_beams}")
        self._buffer[self._count] = ranges
        self._count += 1
        if self._count < self.frames:
            return False
        self._build(self._buffer)
        self._buffer = None
        self.recording = False
        return True

    def _build(self, frames: np.ndarray) -> None:
        known = ~np.isnan(frames)
        finite = np.isfinite(frames)
        n_known = known.sum(axis=0)
        n_finite = finite.sum(axis=0)
        unknown = n_known * 2 < frames.shape[0]
        returns = ~unknown & (n_finite > 0) & (n_finite >= self.min_return_fraction * n_known)
        values = np.where(finite, frames, np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN columns
            low = np.nanquantile(values, self.quantile, axis=0, method="nearest")
            median = np.nanmedian(values, axis=0)
            sigma = 1.4826 * np.nanmedian(np.abs(values - median), axis=0)
        self.ranges = np.where(returns, low, np.inf)
        self.sigma = np.where(returns, np.nan_to_num(sigma), 0.0)
        extra = np.minimum(self.sigma_gain * self.sigma, self.sigma_margin_max)
        self.threshold = self.ranges - self.margin - extra
        self.unknown_fraction = float(unknown.mean())
        self.failed = self.unknown_fraction > self.max_unknown_fraction
        self.ready = not self.failed

    def foreground(self, ranges: np.ndarray) -> np.ndarray:
        """The beams whose return is nearer than the background (NaN/inf never are)."""
        return np.asarray(ranges, dtype=float) < self.threshold

    def __deepcopy__(self, memo):
        other = copy.copy(self)
        other.ranges = self.ranges.copy()
        other.sigma = self.sigma.copy()
        other.threshold = self.threshold.copy()
        other._buffer = None if self._buffer is None else self._buffer.copy()
        return other


# ---------------------------------------------------------------------------
# (a), (c) Points, legs and people.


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


def scan_points(config: ScannerConfig, ranges: np.ndarray, beams: np.ndarray) -> np.ndarray:
    """Points p_R (len(beams), 2) of the given beam indices."""
    return config.p_RS + ranges[beams, None] * config.u_R[beams]


def cluster_legs(config: ScannerConfig, ranges: np.ndarray, foreground: np.ndarray,
                 params: HumanTrackerParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clusters one scanner's foreground beams into leg candidates.

    Returns (points_R (n, 2), leg centres in R (m, 2), points per leg (m,)).
    """
    beams = np.flatnonzero(foreground)
    points = scan_points(config, ranges, beams)
    if beams.size < params.min_cluster_points:
        return points, np.empty((0, 2)), np.empty(0)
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
        piece = np.clip(np.floor(along * (pieces / np.maximum(width, 1e-12))[label]),
                        0, pieces[label] - 1)
        key = np.maximum.accumulate(label * (np.max(pieces) + 1) + piece)
        label = np.concatenate(([0], np.cumsum(np.diff(key) != 0)))
    counts = np.bincount(label)
    centroid = np.column_stack((np.bincount(label, points[:, 0]),
                                np.bincount(label, points[:, 1]))) / counts[:, None]
    keep = counts >= params.min_cluster_points
    centroid, counts = centroid[keep], counts[keep]
    # The scanner sees the front surface: move the centre away from the scanner.
    # For a circle sampled uniformly across its width the visible points lie on
    # average π/4·radius in front of the centre, hence the default offset.
    away = centroid - config.p_RS
    away /= np.maximum(np.hypot(away[:, 0], away[:, 1]), 1e-12)[:, None]
    return points, centroid + params.leg_center_offset * away, counts.astype(float)


def merge_legs(leg_sets: list[tuple[np.ndarray, np.ndarray]],
               merge_distance: float) -> tuple[np.ndarray, np.ndarray]:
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
        distance = np.hypot(legs[:, None, 0] - centres[None, :, 0],
                            legs[:, None, 1] - centres[None, :, 1])
        close = distance <= merge_distance
        if not np.any(close):
            rows = cols = np.empty(0, dtype=int)
        else:
            rows, cols = linear_sum_assignment(np.where(close, distance, _BIG_COST))
            ok = close[rows, cols]
            rows, cols = rows[ok], cols[ok]
        total = weights[rows] + counts[cols]
        legs[rows] = (legs[rows] * weights[rows, None]
                      + centres[cols] * counts[cols, None]) / total[:, None]
        weights[rows] = total
        rest = np.ones(centres.shape[0], dtype=bool)
        rest[cols] = False
        legs = np.vstack((legs, centres[rest]))
        weights = np.concatenate((weights, counts[rest]))
    return legs, weights


_EXACT_COMPONENT_SIZE = 12


def pair_legs(legs: np.ndarray, pairing_distance: float) -> list[tuple[int, int]]:
    """Groups legs into people: a list of (i, j), with j = −1 for a one-leg person.

    The pairing is a maximum-weight matching on the graph of legs within
    pairing_distance, with weight 2·pairing_distance − distance per pair. Every
    pair weighs more than pairing_distance, so the matching first maximises the
    number of pairs, then minimises their total length. It is solved exactly per
    connected component, or greedily (shortest first) in a component of more
    than 12 legs.
    """
    n = legs.shape[0]
    if n == 0:
        return []
    distance = np.hypot(legs[:, None, 0] - legs[None, :, 0], legs[:, None, 1] - legs[None, :, 1])
    adjacent = distance <= pairing_distance
    np.fill_diagonal(adjacent, False)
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
        elif len(members) <= _EXACT_COMPONENT_SIZE:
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
    order = np.dstack(np.unravel_index(np.argsort(sub, axis=None), sub.shape))[0]
    used = np.zeros(members.size, dtype=bool)
    result = []
    for a, b in order:
        if a < b and ok[a, b] and not used[a] and not used[b]:
            used[a] = used[b] = True
            result.append((int(members[a]), int(members[b])))
    result.extend((int(members[a]), -1) for a in np.flatnonzero(~used))
    return result


# ---------------------------------------------------------------------------
# (e), (f) Tracks.


class TrackTable:
    """Struct-of-arrays table of tracks (cheap to deep-copy)."""

    def __init__(self):
        self.x = np.empty((0, 4))          # [x, y, vx, vy] in R
        self.P = np.empty((0, 4, 4))
        self.ids = np.empty(0, dtype=np.int64)
        self.hits = np.empty(0, dtype=np.int64)
        self.confirmed = np.empty(0, dtype=bool)
        self.last_hit = np.empty(0)        # stamp of the last associated measurement
        self.last_hit_xy = np.empty((0, 2))  # filtered position at that hit
        self.last_pair = np.empty(0)       # stamp of the last two-leg measurement

    def __len__(self) -> int:
        return self.ids.size

    def keep(self, mask: np.ndarray) -> None:
        for name in ("x", "P", "ids", "hits", "confirmed", "last_hit", "last_hit_xy",
                     "last_pair"):
            setattr(self, name, getattr(self, name)[mask])

    def append(self, x, P, ids, stamp, pair):
        n = ids.size
        self.x = np.vstack((self.x, x))
        self.P = np.concatenate((self.P, P))
        self.ids = np.concatenate((self.ids, ids))
        self.hits = np.concatenate((self.hits, np.ones(n, dtype=np.int64)))
        self.confirmed = np.concatenate((self.confirmed, np.zeros(n, dtype=bool)))
        self.last_hit = np.concatenate((self.last_hit, np.full(n, stamp)))
        self.last_hit_xy = np.vstack((self.last_hit_xy, x[:, :2]))
        self.last_pair = np.concatenate((self.last_pair, np.where(pair, stamp, -np.inf)))

    def __deepcopy__(self, memo):
        other = TrackTable.__new__(TrackTable)
        for name, value in self.__dict__.items():
            setattr(other, name, value.copy())
        return other


def cv_predict(table: TrackTable, t0: float, t1: float, params: HumanTrackerParams) -> None:
    """Predicts every track from t0 to t1 (constant velocity, then decaying).

    F = [[I, g·I], [0, e·I]], where the track moves at constant velocity until
    coast_cv_time after its last hit, and after that its velocity decays as
    e = exp(−t/velocity_decay_time). Q is the continuous white-acceleration
    noise q·[[dt³/3, dt²/2], [dt²/2, dt]] ⊗ I.
    """
    dt = t1 - t0
    if dt <= 0 or len(table) == 0:
        return
    tau = params.velocity_decay_time
    cv = np.clip(table.last_hit + params.coast_cv_time - t0, 0.0, dt)
    e = np.exp(-(dt - cv) / tau)
    g = cv + tau * (1.0 - e)
    x, P = table.x, table.P
    x[:, :2] += g[:, None] * x[:, 2:]
    x[:, 2:] *= e[:, None]
    Ppp = P[:, :2, :2].copy()
    Ppv = P[:, :2, 2:].copy()
    Pvv = P[:, 2:, 2:].copy()
    g3 = g[:, None, None]
    e3 = e[:, None, None]
    cross = Ppv + np.swapaxes(Ppv, 1, 2)
    q = params.acceleration_variance
    eye = np.eye(2)
    P[:, :2, :2] = Ppp + g3 * cross + g3 * g3 * Pvv + (q * dt ** 3 / 3.0) * eye
    P[:, :2, 2:] = e3 * (Ppv + g3 * Pvv) + (q * dt * dt / 2.0) * eye
    P[:, 2:, :2] = np.swapaxes(P[:, :2, 2:], 1, 2)
    P[:, 2:, 2:] = e3 * e3 * Pvv + (q * dt) * eye
    # Cap the position std (congruence with diag(√s·I, I) keeps P positive).
    lam = _max_eigenvalue_2x2(P[:, 0, 0], P[:, 0, 1], P[:, 1, 1])
    over = lam > params.max_position_std ** 2
    if np.any(over):
        s = params.max_position_std ** 2 / lam[over]
        root = np.sqrt(s)[:, None, None]
        P[over, :2, :2] *= s[:, None, None]
        P[over, :2, 2:] *= root
        P[over, 2:, :2] *= root


@dc.dataclass
class ScannerStatus:
    """What the tracker last heard from one scanner."""

    last_stamp: float = -math.inf
    received: bool = False
    valid: bool = False
    dropout_fraction: float = 1.0
    ticks_since_new: int = 0


class TrackerMemory:
    """All mutable tracker state (background, tracks, scanner status).

    Small and cheap to deep-copy, so that it can live in one Drake abstract
    state and contexts can be cloned meaningfully.
    """

    def __init__(self, scanners: dict[str, ScannerConfig], params: HumanTrackerParams):
        self.backgrounds = {name: BackgroundModel(cfg.num_beams, params)
                            for name, cfg in scanners.items()}
        self.status = {name: ScannerStatus() for name in scanners}
        self.tracks = TrackTable()
        self.next_id = 1
        self.time = -math.inf          # stamp the tracks are predicted to
        self.record_counter = 0.0      # last value of the record_background input
        self.table_full = False
        self.faulted = False
        self.fault_count = 0
        self.foreground = {name: np.empty((0, 2)) for name in scanners}
        self.legs = np.empty((0, 2))

    def __deepcopy__(self, memo):
        other = TrackerMemory.__new__(TrackerMemory)
        other.__dict__.update(self.__dict__)
        other.backgrounds = {k: copy.deepcopy(v) for k, v in self.backgrounds.items()}
        other.status = {k: dc.replace(v) for k, v in self.status.items()}
        other.tracks = copy.deepcopy(self.tracks)
        other.foreground = {k: v.copy() for k, v in self.foreground.items()}
        other.legs = self.legs.copy()
        return other


@dc.dataclass
class Detections:
    """What one fused group of scans yields, all in R."""

    stamp: float
    points: dict[str, np.ndarray]
    legs: np.ndarray                  # (m, 2)
    people: np.ndarray                # (p, 2) person measurements
    pair: np.ndarray                  # (p,) True for two-leg people


class LaserPersonTracker:
    """The §3 pipeline (plain numpy). One call of process() is one tracker tick.

    The mutable state is a TrackerMemory. By default the tracker owns one
    (``self.memory``); the LeafSystem passes its own from the context instead.
    """

    def __init__(self, scanners: dict[str, tuple[Pose2d, np.ndarray]],
                 params: HumanTrackerParams | None = None):
        self.params = (params or HumanTrackerParams()).validate()
        if not scanners:
            raise ValueError("at least one scanner is needed")
        self.scanners = {
            name: ScannerConfig(name, X_RS, np.asarray(angles, dtype=float).ravel())
            for name, (X_RS, angles) in scanners.items()
        }
        self.memory = self.new_memory()

    def new_memory(self) -> TrackerMemory:
        return TrackerMemory(self.scanners, self.params)

    # Commands. ----------------------------------------------------------

    def start_background(self, memory: TrackerMemory | None = None) -> None:
        """Starts a new background recording; clears all tracks and any fault."""
        memory = self.memory if memory is None else memory
        for background in memory.backgrounds.values():
            background.start()
        self.clear_tracks(memory)
        memory.faulted = False

    def clear_tracks(self, memory: TrackerMemory | None = None) -> None:
        """The explicit command that clears every track, held ones included."""
        memory = self.memory if memory is None else memory
        memory.tracks = TrackTable()
        memory.table_full = False
        memory.legs = np.empty((0, 2))

    # One tick. ----------------------------------------------------------

    def process(self, scans: dict[str, tuple[float, bool, np.ndarray]],
                memory: TrackerMemory | None = None) -> None:
        """One tracker tick. scans maps scanner name → (stamp, valid, ranges).

        A scan is processed only if its stamp is newer than that scanner's last
        one; scanners missing from scans count as silent this tick. New scans
        are processed in stamp order, and those within scan_fusion_window of
        each other are fused.
        """
        memory = self.memory if memory is None else memory
        params = self.params
        fresh = []
        for name, status in memory.status.items():
            scan = scans.get(name)
            if scan is None or not scan[0] > status.last_stamp:
                status.ticks_since_new += 1
                continue
            stamp, valid, ranges = scan
            ranges = np.asarray(ranges, dtype=float)
            if ranges.shape != (self.scanners[name].num_beams,):
                raise ValueError(f"scan_{name} has {ranges.size} beams, expected "
                                 f"{self.scanners[name].num_beams}")
            status.last_stamp = float(stamp)
            status.received = True
            status.ticks_since_new = 0
            status.valid = bool(valid)
            status.dropout_fraction = (
                float(self._unknown_beams(memory, name, ranges).mean()) if valid else 1.0)
            if valid:
                fresh.append((float(stamp), name, ranges))
        fresh.sort(key=lambda item: item[0])
        group = []
        for item in fresh:
            if group and item[0] - group[0][0] > params.scan_fusion_window:
                self._process_group(memory, group)
                group = []
            group.append(item)
        if group:
            self._process_group(memory, group)

    def _process_group(self, memory: TrackerMemory, group) -> None:
        if any(bg.recording for bg in memory.backgrounds.values()):
            for _, name, ranges in group:
                memory.backgrounds[name].add(ranges)
            return
        if not all(bg.ready for bg in memory.backgrounds.values()):
            return
        detections = self.detect(group, memory)
        memory.foreground.update(detections.points)
        memory.legs = detections.legs
        self._track(memory, detections)

    def detect(self, group, memory: TrackerMemory | None = None) -> Detections:
        """Legs and people of a group of (stamp, name, ranges) scans, in R."""
        memory = self.memory if memory is None else memory
        params = self.params
        points = {}
        leg_sets = []
        for _, name, ranges in group:
            config = self.scanners[name]
            foreground = memory.backgrounds[name].foreground(ranges)
            foreground &= (ranges >= params.min_range) & (ranges <= params.max_range)
            points[name], centres, counts = cluster_legs(config, ranges, foreground, params)
            leg_sets.append((centres, counts))
        legs, _ = merge_legs(leg_sets, params.leg_merge_distance)
        pairs = pair_legs(legs, params.pairing_distance)
        people = np.empty((len(pairs), 2))
        pair = np.zeros(len(pairs), dtype=bool)
        for k, (i, j) in enumerate(pairs):
            if j < 0:
                people[k] = legs[i]
            else:
                people[k] = 0.5 * (legs[i] + legs[j])
                pair[k] = True
        near = _inside(params.monitored_region, people, params.region_margin)
        return Detections(max(item[0] for item in group), points, legs, people[near], pair[near])

    def _track(self, memory: TrackerMemory, detections: Detections) -> None:
        params = self.params
        table = memory.tracks
        stamp = max(detections.stamp, memory.time)   # never predict backwards
        if math.isfinite(memory.time):
            cv_predict(table, memory.time, stamp, params)
        memory.time = stamp
        Z = detections.people
        variance = np.where(detections.pair, params.measurement_std ** 2,
                            params.single_leg_measurement_std ** 2)
        matched_tracks, matched_meas = self._associate(table, Z, variance)
        if matched_tracks.size:
            self._update(table, matched_tracks, Z[matched_meas], variance[matched_meas])
            table.hits[matched_tracks] += 1
            table.last_hit[matched_tracks] = stamp
            table.last_hit_xy[matched_tracks] = table.x[matched_tracks, :2]
            table.last_pair[matched_tracks] = np.where(
                detections.pair[matched_meas], stamp, table.last_pair[matched_tracks])
        # New tentative tracks from unmatched measurements inside the cell.
        new = np.ones(Z.shape[0], dtype=bool)
        new[matched_meas] = False
        new &= _inside(params.monitored_region, Z)
        if np.any(new) and len(table):
            gap = np.hypot(Z[:, None, 0] - table.x[None, :, 0], Z[:, None, 1] - table.x[None, :, 1])
            new &= np.all(gap > params.new_track_exclusion, axis=1)
        new_index = np.flatnonzero(new)
        memory.table_full = False
        room = params.max_tracks - len(table)
        if new_index.size > room:
            memory.table_full = True
            new_index = new_index[:max(room, 0)]
        if new_index.size:
            n = new_index.size
            x = np.zeros((n, 4))
            x[:, :2] = Z[new_index]
            P = np.zeros((n, 4, 4))
            P[:, 0, 0] = P[:, 1, 1] = variance[new_index]
            P[:, 2, 2] = P[:, 3, 3] = params.initial_velocity_std ** 2
            ids = np.arange(memory.next_id, memory.next_id + n, dtype=np.int64)
            memory.next_id += n
            table.append(x, P, ids, stamp, detections.pair[new_index])
        # Confirmation and the stop-safe deletion rule (module docstring, (f)).
        table.confirmed |= table.hits >= params.confirm_hits
        silent = stamp - table.last_hit
        held = (_inside(params.protected_region, table.last_hit_xy)
                | _inside(params.protected_region, table.x[:, :2]))
        left = ~_inside(params.monitored_region, table.x[:, :2])
        delete = np.where(table.confirmed,
                          ~held & (left | (silent > params.coast_timeout)),
                          silent > params.tentative_timeout)
        if np.any(delete):
            table.keep(~delete)

    def _associate(self, table: TrackTable, Z: np.ndarray, variance: np.ndarray):
        params = self.params
        if len(table) == 0 or Z.shape[0] == 0:
            return np.empty(0, dtype=int), np.empty(0, dtype=int)
        P = table.P
        a = P[:, None, 0, 0] + variance[None, :]
        b = np.broadcast_to(P[:, None, 0, 1], a.shape)
        c = P[:, None, 1, 1] + variance[None, :]
        det = a * c - b * b
        nu_x = Z[None, :, 0] - table.x[:, None, 0]
        nu_y = Z[None, :, 1] - table.x[:, None, 1]
        d2 = (c * nu_x * nu_x - 2.0 * b * nu_x * nu_y + a * nu_y * nu_y) / det
        sigma = np.sqrt(_max_eigenvalue_2x2(P[:, 0, 0], P[:, 0, 1], P[:, 1, 1]))
        gate = np.clip(params.gate_sigma * sigma, params.gate_distance, params.reacquire_distance)
        valid = (d2 <= params.gate_chi2) & (np.hypot(nu_x, nu_y) <= gate[:, None])
        if not np.any(valid):
            return np.empty(0, dtype=int), np.empty(0, dtype=int)
        cost = np.where(valid, d2 + np.log(det), _BIG_COST)
        rows, cols = linear_sum_assignment(cost)
        ok = valid[rows, cols]
        return rows[ok], cols[ok]

    @staticmethod
    def _update(table: TrackTable, k: np.ndarray, z: np.ndarray, variance: np.ndarray) -> None:
        x = table.x[k]
        P = table.P[k]
        R = variance[:, None, None] * np.eye(2)
        S = P[:, :2, :2] + R
        det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
        S_inv = np.empty_like(S)
        S_inv[:, 0, 0] = S[:, 1, 1] / det
        S_inv[:, 1, 1] = S[:, 0, 0] / det
        S_inv[:, 0, 1] = -S[:, 0, 1] / det
        S_inv[:, 1, 0] = -S[:, 1, 0] / det
        gain = P[:, :, :2] @ S_inv                           # (J, 4, 2)
        x = x + (gain @ (z - x[:, :2])[:, :, None])[:, :, 0]
        I_KH = np.broadcast_to(np.eye(4), P.shape).copy()
        I_KH[:, :, :2] -= gain
        P = I_KH @ P @ np.swapaxes(I_KH, 1, 2) + gain @ R @ np.swapaxes(gain, 1, 2)
        table.x[k] = x
        table.P[k] = 0.5 * (P + np.swapaxes(P, 1, 2))

    # Outputs. -----------------------------------------------------------

    def _unknown_beams(self, memory: TrackerMemory, name: str, ranges: np.ndarray) -> np.ndarray:
        """Beams that tell nothing: NaN, and, where the background has a return, no return
        (inf) or a return nearer than min_range (a person only ever shortens a beam)."""
        unknown = np.isnan(ranges)
        background = memory.backgrounds[name]
        if background.ready:
            lost = ~np.isfinite(ranges) | (ranges < self.params.min_range)
            unknown |= lost & np.isfinite(background.ranges)
        return unknown

    def health(self, memory: TrackerMemory | None = None) -> list[str]:
        """Why the tracker is unhealthy; empty when healthy."""
        memory = self.memory if memory is None else memory
        params = self.params
        reasons = []
        if memory.faulted:
            reasons.append("fault (latched until the background is re-recorded)")
        for name, background in memory.backgrounds.items():
            if background.recording:
                reasons.append(f"{name}: recording background")
            elif background.failed:
                reasons.append(f"{name}: background recording failed "
                               f"({background.unknown_fraction:.0%} unknown beams)")
            elif not background.ready:
                reasons.append(f"{name}: no background")
        for name, status in memory.status.items():
            if not status.received:
                reasons.append(f"{name}: no scan yet")
                continue
            if not status.valid:
                reasons.append(f"{name}: scan flagged invalid")
            elif status.dropout_fraction > params.max_dropout_fraction:
                reasons.append(f"{name}: {status.dropout_fraction:.0%} dropouts")
            if status.ticks_since_new * params.scan_period > params.scanner_timeout:
                reasons.append(f"{name}: silent for {status.ticks_since_new} ticks")
            newest = max(s.last_stamp for s in memory.status.values() if s.received)
            if newest - status.last_stamp > params.scanner_timeout:
                # Its scans still arrive, but late: the tracks' stamp (the newest
                # scanner's) would hide that this scanner's view is old.
                reasons.append(f"{name}: {newest - status.last_stamp:.2f} s behind")
        confirmed = int(np.count_nonzero(memory.tracks.confirmed))
        if confirmed > params.max_objects:
            reasons.append(f"{confirmed} people exceed max_objects={params.max_objects}")
        if memory.table_full:
            reasons.append(f"track table full (max_tracks={params.max_tracks})")
        return reasons

    def track_rows(self, memory: TrackerMemory | None = None) -> np.ndarray:
        """Confirmed tracks as (K, 13) rows of formats.TRACK_FIELDS, nearest the
        protected region's centre first."""
        memory = self.memory if memory is None else memory
        params = self.params
        table = memory.tracks
        index = np.flatnonzero(table.confirmed)
        rows = np.zeros((index.size, formats.NUM_TRACK_FIELDS))
        if index.size == 0:
            return rows
        x, P = table.x[index], table.P[index]
        stamp = memory.time
        sigma = np.sqrt(_max_eigenvalue_2x2(P[:, 0, 0], P[:, 0, 1], P[:, 1, 1]))
        radius = np.where(stamp - table.last_pair[index] <= params.pair_memory,
                          params.person_radius, params.single_leg_radius)
        radius = radius + np.where(stamp - table.last_hit[index] > params.coast_after, sigma, 0.0)
        T = formats.TRACK
        rows[:, T["valid"]] = 1.0
        rows[:, T["id"]] = table.ids[index]
        rows[:, T["x"]], rows[:, T["y"]] = x[:, 0], x[:, 1]
        rows[:, T["vx"]], rows[:, T["vy"]] = x[:, 2], x[:, 3]
        rows[:, T["radius"]] = radius
        rows[:, T["stamp"]] = stamp
        rows[:, T["var_x"]] = P[:, 0, 0]
        rows[:, T["cov_xy"]] = P[:, 0, 1]
        rows[:, T["var_y"]] = P[:, 1, 1]
        rows[:, T["var_vx"]] = P[:, 2, 2]
        rows[:, T["var_vy"]] = P[:, 3, 3]
        region = params.protected_region
        centre = np.array([0.5 * (region[0] + region[1]), 0.5 * (region[2] + region[3])])
        order = np.argsort(np.hypot(x[:, 0] - centre[0], x[:, 1] - centre[1]), kind="stable")
        return rows[order]

    def tracked_objects(self, memory: TrackerMemory | None = None) -> np.ndarray:
        """The tracked_objects vector (formats.pack_tracks layout)."""
        memory = self.memory if memory is None else memory
        rows = self.track_rows(memory)
        reasons = self.health(memory)
        max_objects = self.params.max_objects
        # The header stamp is the newest scan received (the rows carry the stamp
        # their estimates are predicted to), so it keeps advancing while the
        # tracker is recording or a scanner is failing.
        stamp = max([s.last_stamp for s in memory.status.values() if s.received],
                    default=memory.time if math.isfinite(memory.time) else 0.0)
        return formats.pack_tracks(stamp, not reasons, rows[:max_objects], max_objects)

    def foreground_rows(self, memory: TrackerMemory | None = None) -> np.ndarray:
        """(sum of beams, 3) rows [valid, x, y] of the latest foreground points."""
        memory = self.memory if memory is None else memory
        capacity = sum(cfg.num_beams for cfg in self.scanners.values())
        out = np.zeros((capacity, 3))
        points = np.vstack([memory.foreground[name] for name in self.scanners])
        out[:points.shape[0], 0] = 1.0
        out[:points.shape[0], 1:] = points
        return out

    def leg_rows(self, memory: TrackerMemory | None = None) -> np.ndarray:
        """(max_leg_clusters, 3) rows [valid, x, y] of the latest legs (truncated)."""
        memory = self.memory if memory is None else memory
        out = np.zeros((self.params.max_leg_clusters, 3))
        legs = memory.legs[:self.params.max_leg_clusters]
        out[:legs.shape[0], 0] = 1.0
        out[:legs.shape[0], 1:] = legs
        return out


# ---------------------------------------------------------------------------
# The Drake system.


class HumanTracker(LeafSystem):
    """The laser human tracker of NISTIR 7851 §3 (see the module docstring).

    .. pydrake_system::

        name: HumanTracker
        input_ports:
        - scan_<name> (one per scanner)
        - record_background (optional)
        output_ports:
        - tracked_objects
        - background_ranges_<name> (one per scanner)
        - foreground_points
        - leg_clusters

    - ``scan_<name>``: formats.scan_size(N) vector [stamp, valid, ranges...];
      +inf means no return, and NaN is a dropout (unknown, never free).
    - ``record_background``: a 1-vector counter. Each increment clears every
      track and starts a new background recording. If the port is unconnected
      it reads 0, and the tracker stays unhealthy until a background exists.
    - ``tracked_objects``: formats.tracks_size(max_objects), packed with
      formats.pack_tracks. Only confirmed tracks are listed, nearest the
      protected region's centre first.
    - ``background_ranges_<name>``: N recorded ranges (inf while none).
    - ``foreground_points``: (total beams × 3) rows [valid, x, y] in R.
    - ``leg_clusters``: (max_leg_clusters × 3) rows [valid, x, y] in R.

    The system runs a periodic unrestricted update every ``update_period``
    (default params.scan_period). On each tick it processes every scanner whose
    input stamp is new, in stamp order. All tracker state lives in the context:
    one abstract state (a TrackerMemory of small numpy arrays) plus discrete
    state for the outputs. Contexts therefore clone correctly. Every output is
    a state output port, with no direct feedthrough. An exception during an
    update is logged; the tracker state is then restored from before the tick
    and marked faulted, which makes the output unhealthy until the background is
    re-recorded.
    """

    def __init__(self, scanners: dict[str, tuple[Pose2d, np.ndarray]],
                 params: HumanTrackerParams | None = None,
                 update_period: float | None = None):
        """
        Args:
            scanners: name → (X_RS, beam angles in S, rad). Ports are named
                after the names.
            params: the tunables (validated).
            update_period: the tick period; defaults to params.scan_period.
        """
        super().__init__()
        self._tracker = LaserPersonTracker(scanners, params)
        self._params = self._tracker.params
        period = float(update_period or self._params.scan_period)
        self._scan_ports = {}
        for name, config in self._tracker.scanners.items():
            self._scan_ports[name] = self.DeclareVectorInputPort(
                f"scan_{name}", formats.scan_size(config.num_beams))
        self._record_port = self.DeclareVectorInputPort("record_background", 1)
        self._memory_index = self.DeclareAbstractState(Value(self._tracker.new_memory()))
        initial_tracks = formats.pack_tracks(0.0, False, np.empty((0, formats.NUM_TRACK_FIELDS)),
                                             self._params.max_objects)
        self._tracks_index = self.DeclareDiscreteState(initial_tracks)
        self.DeclareStateOutputPort("tracked_objects", self._tracks_index)
        self._background_index = {}
        for name, config in self._tracker.scanners.items():
            index = self.DeclareDiscreteState(np.full(config.num_beams, np.inf))
            self._background_index[name] = index
            self.DeclareStateOutputPort(f"background_ranges_{name}", index)
        self._foreground_index = self.DeclareDiscreteState(
            self._tracker.foreground_rows(self._tracker.new_memory()).ravel())
        self.DeclareStateOutputPort("foreground_points", self._foreground_index)
        self._legs_index = self.DeclareDiscreteState(
            np.zeros(3 * self._params.max_leg_clusters))
        self.DeclareStateOutputPort("leg_clusters", self._legs_index)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    @property
    def tracker(self) -> LaserPersonTracker:
        """The numpy pipeline (stateless configuration; state is in the context)."""
        return self._tracker

    def get_memory(self, context) -> TrackerMemory:
        """The tracker state in a context (read only)."""
        return context.get_abstract_state(self._memory_index).get_value()

    def _update(self, context, state) -> None:
        memory = state.get_mutable_abstract_state(self._memory_index).get_value()
        try:
            if self._record_port.HasValue(context):
                counter = float(self._record_port.Eval(context)[0])
                if math.isfinite(counter) and counter != memory.record_counter:
                    if counter > memory.record_counter:
                        self._tracker.start_background(memory)
                    memory.record_counter = counter
            scans = {name: formats.unpack_scan(port.Eval(context))
                     for name, port in self._scan_ports.items()}
            self._tracker.process(scans, memory)
        except Exception:
            _logger.exception("HumanTracker update failed; reporting unhealthy")
            memory = copy.deepcopy(self.get_memory(context))
            for status in memory.status.values():
                status.ticks_since_new += 1
            memory.faulted = True
            memory.fault_count += 1
            state.get_mutable_abstract_state(self._memory_index).set_value(memory)
        self._write_outputs(memory, state)

    def _write_outputs(self, memory: TrackerMemory, state) -> None:
        tracker = self._tracker
        try:
            tracks = tracker.tracked_objects(memory)
        except Exception:
            _logger.exception("HumanTracker output failed; reporting unhealthy")
            tracks = formats.pack_tracks(0.0, False, np.empty((0, formats.NUM_TRACK_FIELDS)),
                                         self._params.max_objects)
        state.get_mutable_discrete_state(self._tracks_index).set_value(tracks)
        try:   # visualisation outputs only
            for name, index in self._background_index.items():
                state.get_mutable_discrete_state(index).set_value(
                    memory.backgrounds[name].ranges)
            state.get_mutable_discrete_state(self._foreground_index).set_value(
                tracker.foreground_rows(memory).ravel())
            state.get_mutable_discrete_state(self._legs_index).set_value(
                tracker.leg_rows(memory).ravel())
        except Exception:
            _logger.exception("HumanTracker visualisation outputs failed")


# ---------------------------------------------------------------------------
# Benchmark (called by ssm-bench; no assertions on time anywhere).


def _lms291_angles() -> np.ndarray:
    return np.deg2rad(-90.0 + 0.5 * np.arange(361))


def _render(X_RS: Pose2d, angles: np.ndarray, circles: np.ndarray, max_range: float,
            noise: float, rng: np.random.Generator) -> np.ndarray:
    """Ranges of a 2D scanner against circles (n, 3) [x, y, radius] in R."""
    u = X_RS.rotate(np.column_stack((np.cos(angles), np.sin(angles))))
    d = circles[None, :, :2] - X_RS.translation()
    along = u @ d[0].T                                          # (beams, circles)
    disc = along ** 2 - (np.sum(d[0] * d[0], axis=-1) - circles[:, 2] ** 2)[None, :]
    hit = np.where(disc >= 0, along - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    hit = np.where(hit > 0, hit, np.inf)
    ranges = hit.min(axis=1)
    ranges = ranges + rng.normal(0.0, noise, ranges.shape)
    ranges[ranges > max_range] = np.inf
    return ranges


def benchmark_tracker(num_people: int, num_ticks: int = 400, seed: int = 0,
                      params: HumanTrackerParams | None = None) -> dict:
    """Times one tracker tick (two scanners × 361 beams) with num_people walkers.

    The cell is the §3 layout: two LMS291-like scanners 5 m apart facing each
    other, two 0.3 m columns and four thin conveyor legs, with a wall box.
    Returns {"median_ms", "p99_ms", "max_ms", "num_people", "num_ticks",
    "mean_confirmed", "system_median_ms", "system_p99_ms"}. The tracker-only
    figures time LaserPersonTracker.process. The system figures time one
    periodic step of the HumanTracker LeafSystem in a Simulator (which
    includes the state copies).
    """
    from pydrake.systems.analysis import Simulator

    params = params or HumanTrackerParams(max_objects=max(10, num_people))
    rng = np.random.default_rng(seed)
    angles = _lms291_angles()
    scanners = {"a": (Pose2d(-2.5, 0.0, 0.0), angles), "b": (Pose2d(2.5, 0.0, math.pi), angles)}
    static = np.array([[-1.2, 2.2, 0.15], [1.2, -2.2, 0.15],
                       [0.8, 1.6, 0.02], [1.6, 1.6, 0.02], [0.8, 2.0, 0.02], [1.6, 2.0, 0.02]])
    # Walls as big circles far away would distort nothing; a box of walls is
    # approximated by four large circles so every beam has a finite return.
    walls = np.array([[0.0, 1e3 + 3.5, 1e3], [0.0, -1e3 - 3.5, 1e3],
                      [1e3 + 4.5, 0.0, 1e3], [-1e3 - 4.5, 0.0, 1e3]])
    T = params.scan_period
    phase = {"a": 0.0, "b": 0.37 * T}
    # The walkers follow one another round an ellipse (perimeter ≈ 10 m), evenly
    # spaced so that they never overlap, at 1.2 m/s.
    offsets = np.arange(num_people) / max(num_people, 1)

    def people_at(t):
        phase_angle = 2 * math.pi * (offsets + 1.2 * t / 10.1)
        p = np.column_stack((1.8 * np.cos(phase_angle), 1.4 * np.sin(phase_angle)))
        forward = np.column_stack((-1.8 * np.sin(phase_angle), 1.4 * np.cos(phase_angle)))
        forward /= np.hypot(forward[:, 0], forward[:, 1])[:, None]
        lateral = np.column_stack((-forward[:, 1], forward[:, 0]))
        swing = 0.15 * np.sin(2 * math.pi * t + phase_angle)[:, None]
        legs = np.vstack((p + 0.1 * lateral + swing * forward, p - 0.1 * lateral - swing * forward))
        return np.column_stack((legs, np.full(legs.shape[0], 0.06)))

    def scans_at(tick, with_people):
        out = {}
        for name, (X_RS, beam_angles) in scanners.items():
            t = tick * T + phase[name]
            scene = np.vstack((static, walls) + ((people_at(t),) if with_people else ()))
            out[name] = (t, True, _render(X_RS, beam_angles, scene, params.max_range, 0.01, rng))
        return out

    tracker = LaserPersonTracker(scanners, params)
    tracker.start_background()
    tick = 0
    while any(bg.recording for bg in tracker.memory.backgrounds.values()):
        tracker.process(scans_at(tick, False))
        tick += 1
    inputs = [scans_at(tick + k, True) for k in range(num_ticks)]
    elapsed, confirmed = [], []
    for scans in inputs:
        t0 = time.perf_counter()
        tracker.process(scans)
        elapsed.append(time.perf_counter() - t0)
        confirmed.append(np.count_nonzero(tracker.memory.tracks.confirmed))

    system = HumanTracker(scanners, params)
    context = system.CreateDefaultContext()
    system.GetInputPort("record_background").FixValue(context, [1.0])
    simulator = Simulator(system, context)
    system_elapsed = []
    for k in range(params.background_frames + 2 + min(num_ticks, 200)):
        scans = scans_at(k, k > params.background_frames + 1)
        for name, (stamp, valid, ranges) in scans.items():
            system.GetInputPort(f"scan_{name}").FixValue(
                context, formats.pack_scan(stamp, valid, ranges))
        t0 = time.perf_counter()
        simulator.AdvanceTo(k * T + 0.5 * T)
        system_elapsed.append(time.perf_counter() - t0)
    system_ms = 1e3 * np.array(system_elapsed[params.background_frames + 2:])
    ms = 1e3 * np.array(elapsed)
    return {
        "num_people": int(num_people),
        "num_ticks": int(num_ticks),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
        "mean_confirmed": float(np.mean(confirmed)),
        "system_median_ms": float(np.median(system_ms)) if system_ms.size else math.nan,
        "system_p99_ms": float(np.percentile(system_ms, 99)) if system_ms.size else math.nan,
    }
