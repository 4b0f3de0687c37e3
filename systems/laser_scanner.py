"""A simulated 2D laser scanner (SICK LMS 291 class) by analytic ray casting.

Drake has no ray-cast query (drake#15260), so the scan plane is modelled
directly: obstacles are circles (people's legs, poles, tubes) and polygons
(the workcell's columns and conveyor legs, in the world frame W), and every
beam is intersected with them in closed form, all beams at once in numpy
(``cast_rays``, the reference). The LeafSystem casts its fixed scanner's rays
against the static polygons once (``prepare_static_scene``) and the circles
in a compiled kernel (``cast_rays_static``), with the same ranges bit for bit.

Frames: S is the scanner frame (x forward, y to the left, counter-clockwise
angles positive), W the world frame. X_WS is the mount pose in the scan plane.

Scan layout (see systems/formats.py): [stamp, valid, range_0 .. range_{N-1}],
beam i at angle_min + i * resolution in S; +inf means no return within
max_range, NaN means the measurement is unknown (dropout, or an object closer
than min_range) and must never be read as free space.

Only the scan *plane* is modelled. The scanners of NISTIR 7851 §3 sit about
0.4 m above the floor (at slightly different heights to avoid interference);
legs are vertical cylinders reaching the floor, so they cross any plane below
about 0.8 m and are passed in as circles regardless of the mount height z.
"""

import dataclasses as dc
import math
import statistics
import time

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems import formats, kernel_tools
from systems.geometry2d import Pose2d
from systems.kernel_tools import jit


@dc.dataclass
class LaserScannerParams:
    """Parameters of one simulated scanner; loadable with yaml_load_typed.

    Defaults follow the SICK LMS 291 used by NISTIR 7851 §3:

    - fov_deg = 180, resolution_deg = 0.5, i.e. 361 beams from -90° to +90°.
    - rate_hz = 37.5: the mirror turns at 75 Hz, a 1° scan comes every turn
      (75 Hz) and a 0.5° scan is interlaced over two turns (37.5 Hz). This is
      the sensor's upper bound; over a slow serial link the delivered rate is
      lower (5-32 Hz at 0.5°, REFERENCES.md §3), which the rate field models.
    - max_range = 30.0 m: the LMS 291's quoted range for dark (10 %
      remission) targets such as clothing; its absolute maximum is about 80 m
      in cm mode. The NIST cell is ~5 m across, so the value only decides
      whether far beams read +inf.
    - min_range = 0.05 m: closer returns are not measurable and read NaN.
    - range_noise_sigma = 0.01 m: Gaussian 1-sigma range noise (LMS1xx quote
      12 mm statistical error, REFERENCES.md §3).
    - dropout_probability: per-beam chance of a NaN (lost return).
    - seed: the scan noise of scan k is drawn from rng(seed, k), so a scan
      does not depend on hidden Python state or on simulation history.
    - mount_x, mount_y (m), mount_yaw (rad): X_WS, the pose of S in W;
      mount_z (m) is the scan-plane height, carried for the configuration
      and the display (only legs are simulated, see the module docstring).
    - transmission_latency = 0.015 s: the time from the end of a scan to its
      arrival at the tracker. Derivation for a 0.5° scan over the LMS's
      RS-422 link at 500 kBd: 361 beams x 2 bytes + ~10 bytes of telegram
      header and CRC = 732 bytes; at 10 bits per byte (8N1) that is 7320 bits
      / 500 000 bit/s = 14.6 ms. (At 38.4 kBd over RS-232 it would be 190 ms.)
      This system does NOT apply it: the diagram builder inserts a delay,
      and the field is carried here for the timing budget.
    """

    name: str = "scanner"
    fov_deg: float = 180.0
    resolution_deg: float = 0.5
    rate_hz: float = 37.5
    max_range: float = 30.0
    min_range: float = 0.05
    range_noise_sigma: float = 0.01
    dropout_probability: float = 0.0
    seed: int = 0
    mount_x: float = 0.0
    mount_y: float = 0.0
    mount_z: float = 0.4
    mount_yaw: float = 0.0
    transmission_latency: float = 0.015

    def num_beams(self) -> int:
        """The number of beams N of one scan."""
        steps = round(self.fov_deg / self.resolution_deg)
        return steps if self.fov_deg >= 360.0 - 1e-9 else steps + 1

    def X_WS(self) -> Pose2d:
        """The mount pose of the scanner frame S in W."""
        return Pose2d(self.mount_x, self.mount_y, self.mount_yaw)

    def period(self) -> float:
        """The scan period 1 / rate_hz (s)."""
        return 1.0 / self.rate_hz

    def validate(self, where: str = "scanner") -> "LaserScannerParams":
        """Raises ValueError naming every bad field under `where`; returns self if all good."""
        bad = []

        def check(ok, field, why):
            if not ok:
                bad.append(f"{field}={getattr(self, field)!r} ({why})")

        def finite(field):
            value = getattr(self, field)
            return isinstance(value, int | float) and math.isfinite(value)

        for field in (
            "fov_deg",
            "resolution_deg",
            "rate_hz",
            "max_range",
            "min_range",
            "range_noise_sigma",
            "dropout_probability",
            "mount_x",
            "mount_y",
            "mount_z",
            "mount_yaw",
            "transmission_latency",
        ):
            check(finite(field), field, "must be a finite number")
        if not bad:
            check(0.0 < self.fov_deg <= 360.0, "fov_deg", "must be in (0, 360]")
            check(self.resolution_deg > 0.0, "resolution_deg", "must be > 0")
            if self.resolution_deg > 0.0:
                steps = self.fov_deg / self.resolution_deg
                check(
                    abs(steps - round(steps)) < 1e-6 and round(steps) >= 1,
                    "resolution_deg",
                    "must divide fov_deg into a whole number of steps",
                )
            check(self.rate_hz > 0.0, "rate_hz", "must be > 0")
            check(self.min_range >= 0.0, "min_range", "must be >= 0")
            check(self.max_range > self.min_range, "max_range", "must exceed min_range")
            check(self.range_noise_sigma >= 0.0, "range_noise_sigma", "must be >= 0")
            check(
                0.0 <= self.dropout_probability <= 1.0, "dropout_probability", "must be in [0, 1]"
            )
            check(self.transmission_latency >= 0.0, "transmission_latency", "must be >= 0")
        check(
            isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0,
            "seed",
            "must be an integer >= 0",
        )
        check(isinstance(self.name, str) and len(self.name) > 0, "name", "must be a non-empty str")
        if bad:
            raise ValueError(f"{where}: " + "; ".join(bad))
        return self


def beam_angles(params: LaserScannerParams) -> np.ndarray:
    """The N beam angles (rad) in S, from -fov/2 counter-clockwise."""
    n = params.num_beams()
    fov = math.radians(params.fov_deg)
    return -0.5 * fov + math.radians(params.resolution_deg) * np.arange(n)


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _inside_any_polygon(point, a, e, polygon_of_edge, closed) -> bool:
    """Whether point is inside (even-odd) or on the boundary of a polygon.

    a, e: (E, 2) edge starts and vectors of all polygons; polygon_of_edge:
    (E,) polygon index; closed: (P,) whether the polygon has an interior.
    """
    rel = point - a
    cross = e[:, 0] * rel[:, 1] - e[:, 1] * rel[:, 0]
    length2 = e[:, 0] ** 2 + e[:, 1] ** 2
    along = e[:, 0] * rel[:, 0] + e[:, 1] * rel[:, 1]
    on_edge = (np.abs(cross) <= 1e-12 * np.sqrt(length2)) & (along >= 0.0) & (along <= length2)
    if np.any(on_edge):
        return True
    b_y = a[:, 1] + e[:, 1]
    straddles = (a[:, 1] > point[1]) != (b_y > point[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[:, 0] + (point[1] - a[:, 1]) * e[:, 0] / e[:, 1]
    counts = np.bincount(polygon_of_edge[straddles & (x_cross > point[0])], minlength=closed.size)
    return bool(np.any((counts % 2 == 1) & closed))


@dc.dataclass(frozen=True)
class PackedPolygons:
    """All polygon edges in flat arrays, see pack_polygons()."""

    starts: np.ndarray  # (E, 2) edge start points in W
    edges: np.ndarray  # (E, 2) edge vectors
    owners: np.ndarray  # (E,) index of the polygon of each edge
    closed: np.ndarray  # (P,) True if the polygon has an interior (K >= 3)


def pack_polygons(polygons) -> PackedPolygons:
    """Packs a list of (K, 2) vertex arrays once, for repeated cast_rays()."""
    starts, ends, owners, closed = [], [], [], []
    for k, vertices in enumerate(polygons):
        vertices = np.asarray(vertices, dtype=float).reshape(-1, 2)
        if vertices.shape[0] < 2 or not np.all(np.isfinite(vertices)):
            raise ValueError(f"polygon {k} needs at least 2 finite vertices")
        if vertices.shape[0] == 2:
            starts.append(vertices[:1])
            ends.append(vertices[1:])
        else:
            starts.append(vertices)
            ends.append(np.concatenate((vertices[1:], vertices[:1])))
        owners.append(np.full(starts[-1].shape[0], k))
        closed.append(vertices.shape[0] >= 3)
    if not starts:
        return PackedPolygons(
            np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int), np.zeros(0, bool)
        )
    a = np.concatenate(starts)
    return PackedPolygons(a, np.concatenate(ends) - a, np.concatenate(owners), np.array(closed))


def cast_rays(origin_W, angles_W, circles, polygons, max_range: float) -> np.ndarray:
    """Exact distances from origin_W along each beam to the nearest obstacle.

    Args:
        origin_W: (2,) beam origin in W.
        angles_W: (N,) beam directions in W (rad).
        circles: (M, 3) rows [x, y, radius] in W (M may be 0).
        polygons: a list of (K, 2) vertex arrays in W, K >= 2, closed
            implicitly (the last vertex joins the first). Convex or not,
            either winding; a (2, 2) array is a single wall segment. May be
            a PackedPolygons from pack_polygons() to skip re-packing.
        max_range: hits farther than this read +inf.

    Returns:
        (N,) ranges; +inf where the beam hits nothing within max_range.

    Beams starting inside an obstacle: if the origin lies inside or on the
    boundary of any circle or polygon, every beam reads 0.0 (the window is
    covered; the scanner sees nothing beyond). A ray grazing a circle
    (tangent) counts as a hit at the tangent point. A beam running exactly
    along a polygon edge is caught by the neighbouring edges at its vertex.
    """
    origin_W = np.asarray(origin_W, dtype=float).reshape(2)
    angles_W = np.asarray(angles_W, dtype=float).ravel()
    dx = np.cos(angles_W)
    dy = np.sin(angles_W)
    best = np.full(angles_W.shape, np.inf)

    circles = np.asarray(circles, dtype=float).reshape(-1, 3)
    if circles.shape[0]:
        fx = origin_W[0] - circles[:, 0]
        fy = origin_W[1] - circles[:, 1]
        c = fx * fx + fy * fy - circles[:, 2] ** 2  # (M,), <= 0: origin inside
        if np.any(c <= 0.0):
            return np.zeros(angles_W.shape)
        b = dx[:, None] * fx[None, :] + dy[:, None] * fy[None, :]  # (N, M): f . d
        disc = b * b - c[None, :]
        # With c > 0 both roots share the sign of -b; the near root
        # -b - sqrt(disc) is written as c / (-b + sqrt(disc)) to avoid
        # cancellation. Tangent rays (disc == 0) hit at t = -b.
        hit = (disc >= 0.0) & (b < 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = c[None, :] / (-b + np.sqrt(np.where(hit, disc, 0.0)))
        best = np.minimum(best, np.where(hit, t, np.inf).min(axis=1))

    packed = polygons if isinstance(polygons, PackedPolygons) else pack_polygons(polygons)
    if packed.starts.shape[0]:
        a, e = packed.starts, packed.edges
        if _inside_any_polygon(origin_W, a, e, packed.owners, packed.closed):
            return np.zeros(angles_W.shape)
        ax = a[:, 0] - origin_W[0]
        ay = a[:, 1] - origin_W[1]
        # origin + t d = a + s e  =>  t = (ao x e) / (d x e), s = (ao x d) / (d x e)
        denom = _cross(dx[:, None], dy[:, None], e[None, :, 0], e[None, :, 1])  # (N, E)
        t_num = _cross(ax, ay, e[:, 0], e[:, 1])[None, :]
        s_num = _cross(ax[None, :], ay[None, :], dx[:, None], dy[:, None])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = t_num / denom
            s = s_num / denom
        eps = 1e-12
        hit = (denom != 0.0) & (t >= 0.0) & (s >= -eps) & (s <= 1.0 + eps)
        best = np.minimum(best, np.where(hit, t, np.inf).min(axis=1))

    best[best > max_range] = np.inf
    return best


@dc.dataclass(frozen=True)
class StaticScene:
    """What a fixed scanner's rays see of the static polygons, computed once.

    dx, dy: the beams' directions in W; polygon_ranges: cast_rays() against
    the polygons alone, before max_range (None when the origin is covered by
    a polygon, so that every beam reads 0). angle0 and resolution: beam i
    points at angle0 + i·resolution in W (used to skip the beams that cannot
    reach a circle).
    """

    origin: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    polygon_ranges: np.ndarray | None
    angle0: float = 0.0
    resolution: float = 0.0


def prepare_static_scene(params: LaserScannerParams, polygons) -> StaticScene:
    """The StaticScene of a scanner at its mount pose (cast_rays' polygon part, once)."""
    origin = np.array([params.mount_x, params.mount_y], dtype=float)
    angles_W = beam_angles(params) + params.mount_yaw
    packed = polygons if isinstance(polygons, PackedPolygons) else pack_polygons(polygons)
    ranges = cast_rays(origin, angles_W, np.zeros((0, 3)), packed, np.inf)
    covered = bool(packed.starts.shape[0]) and _inside_any_polygon(
        origin, packed.starts, packed.edges, packed.owners, packed.closed
    )
    return StaticScene(
        origin,
        np.cos(angles_W),
        np.sin(angles_W),
        None if covered else ranges,
        float(angles_W[0]),
        math.radians(params.resolution_deg),
    )


# A circle seen under a half-angle wider than asin(this) is tested on every beam.
_CULL_MAX_SINE = 0.9


@jit
def _circle_ranges(dx, dy, fx, fy, c, radius, angle0, resolution):
    """min over circles of cast_rays' circle hit distance, per beam (+inf: no hit).

    Each circle is tested only on the beams within its angular extent seen
    from the origin, asin(r/d), widened by two beams: the others have
    disc = r² − d²·sin²φ < 0 with a margin of at least ≈ 4·d·r·resolution,
    far above rounding, so skipping them changes no range. Circles seen under
    more than asin(0.9) are tested on every beam.
    """
    n, m = dx.size, fx.size
    best = np.full(n, np.inf)
    two_pi = 2.0 * np.pi
    for j in range(m):
        d = np.hypot(fx[j], fy[j])
        sine = radius[j] / d if d > 0.0 else 1.0
        if sine > _CULL_MAX_SINE or not resolution > 0.0:
            windows = ((0, n - 1), (0, -1), (0, -1))
        else:
            half = np.arcsin(sine) + 2.0 * resolution + 1e-9
            delta = (np.arctan2(-fy[j], -fx[j]) - angle0) % two_pi
            windows = (
                (
                    max(0, int(np.ceil((delta - two_pi - half) / resolution))),
                    min(n - 1, int(np.floor((delta - two_pi + half) / resolution))),
                ),
                (
                    max(0, int(np.ceil((delta - half) / resolution))),
                    min(n - 1, int(np.floor((delta + half) / resolution))),
                ),
                (
                    max(0, int(np.ceil((delta + two_pi - half) / resolution))),
                    min(n - 1, int(np.floor((delta + two_pi + half) / resolution))),
                ),
            )
        for lo, hi in windows:
            for i in range(lo, hi + 1):
                b = dx[i] * fx[j] + dy[i] * fy[j]
                disc = b * b - c[j]
                if disc >= 0.0 and b < 0.0:
                    t = c[j] / (-b + np.sqrt(disc))
                    best[i] = min(best[i], t)
    return best


@jit
def _noisy_ranges(truth, noise, uniforms, sigma, dropout, min_range, max_range, out):
    """simulate_scan's noise, min/max range and dropouts on the true ranges, into out."""
    for i in range(truth.size):
        t = truth[i]
        r = t
        if np.isfinite(t):
            r = max(t + noise[i] * sigma, min_range)
        if r > max_range:
            r = np.inf
        if np.isfinite(t) and t < min_range:
            r = np.nan
        if uniforms[i] < dropout:
            r = np.nan
        out[i] = r


@jit
def _static_ranges(origin, dx, dy, circles, polygon_ranges, covered, angle0, resolution, max_range):
    """cast_rays_static's ranges (the numpy expressions of cast_rays, per element)."""
    n, m = dx.size, circles.shape[0]
    best = np.full(n, np.inf)
    if m:
        fx = np.empty(m)
        fy = np.empty(m)
        c = np.empty(m)
        for j in range(m):
            fx[j] = origin[0] - circles[j, 0]
            fy[j] = origin[1] - circles[j, 1]
            c[j] = fx[j] * fx[j] + fy[j] * fy[j] - circles[j, 2] * circles[j, 2]
            if c[j] <= 0.0:
                return np.zeros(n)
        best = _circle_ranges(dx, dy, fx, fy, c, circles[:, 2], angle0, resolution)
    if covered:
        return np.zeros(n)
    for i in range(n):
        best[i] = min(best[i], polygon_ranges[i])
        if best[i] > max_range:
            best[i] = np.inf
    return best


def cast_rays_static(scene: StaticScene, circles, max_range: float) -> np.ndarray:
    """cast_rays() for the scanner of `scene`, its polygons done once: the same ranges."""
    # C-ordered, so a strided view of circles does not compile another kernel.
    circles = np.ascontiguousarray(circles, dtype=float).reshape(-1, 3)
    covered = scene.polygon_ranges is None
    return _static_ranges(
        scene.origin,
        scene.dx,
        scene.dy,
        circles,
        scene.dx if covered else scene.polygon_ranges,
        covered,
        scene.angle0,
        scene.resolution,
        float(max_range),
    )


def simulate_scan(
    params: LaserScannerParams,
    circles,
    polygons,
    rng: np.random.Generator,
    scene: StaticScene | None = None,
) -> np.ndarray:
    """One noisy scan (N ranges, in S) of circles and polygons given in W.

    The true ranges come from cast_rays() at the mount pose. Then:
    true ranges below min_range (including 0 for a covered window) read NaN;
    hits get N(0, range_noise_sigma) noise, clipped to >= min_range, and a
    noisy value beyond max_range reads +inf; each beam (hit or not) drops out
    to NaN with dropout_probability. The rng always draws N normals and N
    uniforms, so the noise of beam i does not depend on the scene. With
    `scene` (prepare_static_scene of these params and polygons) the polygon
    part of the ray casting is not repeated; the ranges are the same.
    """
    n = params.num_beams()
    if scene is not None:
        truth = cast_rays_static(scene, circles, params.max_range)
        if kernel_tools.enabled():
            ranges = np.empty(n)
            _noisy_ranges(
                truth,
                rng.standard_normal(n),
                rng.random(n),
                float(params.range_noise_sigma),
                float(params.dropout_probability),
                float(params.min_range),
                float(params.max_range),
                ranges,
            )
            return ranges
    else:
        angles_W = beam_angles(params) + params.mount_yaw
        truth = cast_rays(
            [params.mount_x, params.mount_y], angles_W, circles, polygons, params.max_range
        )
    noise = rng.standard_normal(n) * params.range_noise_sigma
    drop = rng.random(n) < params.dropout_probability
    ranges = truth.copy()
    hit = np.isfinite(truth)
    ranges[hit] = np.maximum(truth[hit] + noise[hit], params.min_range)
    ranges[ranges > params.max_range] = np.inf
    ranges[hit & (truth < params.min_range)] = np.nan
    ranges[drop] = np.nan
    return ranges


def scan_rng(seed: int, scan_index: int) -> np.random.Generator:
    """The generator for scan number scan_index of a scanner seeded seed."""
    return np.random.default_rng([int(seed), int(scan_index)])


class LaserScanner(LeafSystem):
    """A periodic 2D laser scanner looking at legs and static polygons.

    .. pydrake_system::

        name: LaserScanner
        input_ports:
        - legs (optional)
        output_ports:
        - scan

    ``legs`` is max_legs rows of formats.LEG_FIELDS ([valid, x, y, radius] in
    W), flattened; rows with valid <= 0.5 are ignored, and an unconnected port
    means no legs. ``scan`` is formats.scan_size(N) long, a state output
    updated by a periodic discrete update every 1 / rate_hz starting at t = 0:
    [stamp, valid, ranges...] with stamp the time the scan was taken. Before
    the first update it reads valid = 0 with NaN ranges. The noise of scan k
    (k = round(t * rate_hz)) comes from scan_rng(seed, k), so scans are
    reproducible and independent of the simulation's history.
    transmission_latency is not applied here.
    """

    def __init__(
        self, params: LaserScannerParams, max_legs: int, static_polygons=(), static_circles=None
    ):
        """Args:
        params: the scanner parameters (validated here).
        max_legs: the number of rows of the legs input.
        static_polygons: the workcell's static obstacles in W, a list of
            (K, 2) vertex arrays.
        static_circles: optional static round obstacles, (M, 3) [x, y, r].
        """
        super().__init__()
        params.validate()
        if max_legs < 0:
            raise ValueError(f"max_legs={max_legs} must be >= 0")
        self._params = dc.replace(params)
        self._max_legs = int(max_legs)
        self._polygons = pack_polygons(static_polygons)
        self._scene = prepare_static_scene(params, self._polygons)
        self._static_circles = (
            np.zeros((0, 3))
            if static_circles is None
            else np.asarray(static_circles, float).reshape(-1, 3).copy()
        )
        self._num_beams = params.num_beams()
        self._legs_port = self.DeclareVectorInputPort(
            "legs", BasicVector(self._max_legs * formats.NUM_LEG_FIELDS)
        )
        initial = formats.pack_scan(0.0, False, np.full(self._num_beams, np.nan))
        self._scan_index = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.period(), offset_sec=0.0, update=self._update_scan
        )
        self._scan_port = self.DeclareStateOutputPort("scan", self._scan_index)
        self.set_name(f"laser_scanner_{params.name}")

    def params(self) -> LaserScannerParams:
        """A copy of the parameters."""
        return dc.replace(self._params)

    def num_beams(self) -> int:
        return self._num_beams

    def beam_angles(self) -> np.ndarray:
        """The beam angles in S."""
        return beam_angles(self._params)

    def _legs(self, context) -> np.ndarray:
        if self._max_legs == 0 or not self._legs_port.HasValue(context):
            return np.zeros((0, 3))
        rows = np.asarray(self._legs_port.Eval(context)).reshape(
            self._max_legs, formats.NUM_LEG_FIELDS
        )
        rows = rows[rows[:, 0] > 0.5]
        return rows[:, 1:4]

    def _update_scan(self, context, discrete_state):
        t = context.get_time()
        index = round(t * self._params.rate_hz)
        legs = self._legs(context)
        circles = (
            np.concatenate((self._static_circles, legs)) if self._static_circles.size else legs
        )
        ranges = simulate_scan(
            self._params, circles, self._polygons, scan_rng(self._params.seed, index), self._scene
        )
        # Written in place: the formats.pack_scan layout [stamp, valid, ranges...].
        out = discrete_state.get_mutable_vector(self._scan_index).get_mutable_value()
        out[0] = t
        out[1] = 1.0
        out[len(formats.SCAN_HEADER) :] = ranges


def _square(center, side):
    h = 0.5 * side
    cx, cy = center
    return np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])


def benchmark_raycast(repeats: int = 200, seed: int = 0) -> dict:
    """Times cast_rays for 361 beams against 10 circles and 10 squares.

    Returns figures for ssm-bench: median and 90th-percentile microseconds
    per scan, and the scene size; and the median of the simulated scanner's
    path (cast_rays_static: the squares cast once, the circles compiled).
    Nothing here asserts on the time.
    """
    rng = np.random.default_rng(seed)
    params = LaserScannerParams()
    angles = beam_angles(params)
    circles = np.column_stack(
        (rng.uniform(0.5, 4.0, 10), rng.uniform(-2.0, 2.0, 10), np.full(10, 0.06))
    )
    polygons = [
        _square((x, y), 0.2)
        for x, y in zip(rng.uniform(0.5, 4.0, 10), rng.uniform(-2.0, 2.0, 10), strict=True)
    ]
    packed = pack_polygons(polygons)
    origin = np.zeros(2)

    def timed(obstacles):
        cast_rays(origin, angles, circles, obstacles, params.max_range)  # warm up
        samples = []
        for _ in range(repeats):
            start = time.perf_counter()
            cast_rays(origin, angles, circles, obstacles, params.max_range)
            samples.append((time.perf_counter() - start) * 1e6)
        samples.sort()
        return float(statistics.median(samples)), float(samples[int(0.9 * (len(samples) - 1))])

    median, p90 = timed(polygons)
    median_packed, p90_packed = timed(packed)
    # The simulated scanner's path: the polygons cast once, the circles compiled.
    scene = prepare_static_scene(params, packed)
    cast_rays_static(scene, circles, params.max_range)  # warm up
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        cast_rays_static(scene, circles, params.max_range)
        samples.append((time.perf_counter() - start) * 1e6)
    return {
        "beams": int(angles.size),
        "circles": 10,
        "polygons": 10,
        "repeats": int(repeats),
        "median_us_per_scan": median,
        "p90_us_per_scan": p90,
        "median_us_per_scan_prepacked": median_packed,
        "p90_us_per_scan_prepacked": p90_packed,
        "median_us_per_scan_static_scene": float(statistics.median(samples)),
    }
