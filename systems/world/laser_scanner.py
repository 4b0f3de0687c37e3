"""A simulated 2D laser scanner (SICK LMS 291 class) by analytic ray casting.

Drake has no ray-cast query (drake#15260), so the scan plane is modelled
directly: obstacles are circles (people's legs, poles, tubes) and polygons
(the workcell's columns and conveyor legs, in the world frame W), and every
beam is intersected with them in closed form, all beams at once in numpy
(``cast_rays``, the reference). The LeafSystem casts its fixed scanner's rays
against the static polygons once (``prepare_static_scene``) and the circles
in a compiled kernel (``cast_rays_static``), with the same ranges bit for bit.
The ray casting lives in systems.world.laser_raycast and the parameters in
systems.world.laser_scanner_params; this module adds the noise and the LeafSystem.

Frames: S is the scanner frame (x forward, y to the left, counter-clockwise
angles positive), W the world frame. X_WS is the mount pose in the scan plane.

Scan layout (see systems.formats): [stamp, valid, range_0 .. range_{N-1}],
beam i at angle_min + i * resolution in S; +inf means no return within
max_range, NaN means the measurement is unknown (dropout, or an object closer
than min_range) and must never be read as free space.

Only the scan *plane* is modelled. The scanners of NISTIR 7851 §3 sit about
0.4 m above the floor (at slightly different heights to avoid interference);
legs are vertical cylinders reaching the floor, so they cross any plane below
about 0.8 m and are passed in as circles regardless of the mount height z.

Design: docs/laser_scanner.md (the model and the defaults of its parameters).
"""

import dataclasses as dc

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems import formats, kernel_tools
from systems.kernel_tools import jit
from systems.world.laser_raycast import (
    StaticScene,
    cast_rays,
    cast_rays_static,
    pack_polygons,
    prepare_static_scene,
)
from systems.world.laser_scanner_params import LaserScannerParams, beam_angles
from systems.world.scan_noise import ScanNoise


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
    reproducible and independent of the simulation's history (with the compiled
    kernels, a ScanNoise generator in the same state, systems.world.scan_noise).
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
        self._noise = ScanNoise(params.seed)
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
        rng = (
            self._noise.rng(index) if kernel_tools.enabled() else scan_rng(self._params.seed, index)
        )
        ranges = simulate_scan(self._params, circles, self._polygons, rng, self._scene)
        # Written in place: the formats.pack_scan layout [stamp, valid, ranges...].
        out = discrete_state.get_mutable_vector(self._scan_index).get_mutable_value()
        out[0] = t
        out[1] = 1.0
        out[len(formats.SCAN_HEADER) :] = ranges
