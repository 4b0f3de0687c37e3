"""The occlusion detector LeafSystem (NISTIR 7851 §3, Fig. 4, and Appendix A).

The computation is plain numpy, in layers that each do one thing:

- systems.occlusion.planar.polygon: polygon primitives (area, inside test, hull);
- systems.occlusion.planar.graph: the combined planar graph and its faces;
- systems.occlusion.rings: the ring of one scan and its node reduction;
- systems.occlusion.compute: ``compute_occlusion``, the labelled static and
  dynamic regions (the algorithm and its conservative fallback are described
  in docs/occlusion.md);
- systems.occlusion.port: fitting the regions to the port, conservatively;
- systems.occlusion.scan.compiled (with its kernel systems.occlusion.scan.kernel):
  the same computation, and the packing of the port, in one compiled call per
  scan, which the detector makes; the rare cases it does not handle go the
  step-by-step way (``compute_occlusion``), with the same result;
- systems.occlusion.types: ``OcclusionParams``, ``ScannerView``,
  ``OcclusionResult``;
- systems.occlusion.hidden: ``HiddenSpace``, where an unseen person could be
  (given the scenario's floor, systems.occlusion.floor), which drops the regions
  nobody can be in and clips the others to where somebody can
  (docs/occluded_space.md).

The ``occlusion_regions`` vector layout is in systems.formats. The names of
the layout and of the computation's public interface stay importable from here.

All positions are metres in the robot frame R, angles radians.
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from systems.formats import (
    scan_size,
    unpack_occlusion_regions,
    unpack_scan,
)
from systems.occlusion.compute import compute_occlusion
from systems.occlusion.floor import Floor
from systems.occlusion.hidden import HiddenSpace
from systems.occlusion.port import pack_occlusion_regions, pack_occlusion_result
from systems.occlusion.rings import OcclusionCache
from systems.occlusion.scan.compiled import CompiledScans
from systems.occlusion.types import OcclusionParams, ScannerView


class OcclusionDetector(LeafSystem):
    """Periodically computes the occluded regions of the protected area.

    .. pydrake_system::

        name: OcclusionDetector
        input_ports:
        - scan_<name> (one per scanner)
        - background_ranges_<name> (one per scanner, optional)
        output_ports:
        - occlusion_regions

    ``scan_<name>`` is a scan vector [stamp, valid, ranges...] (systems.formats).
    ``background_ranges_<name>`` is that scanner's N background ranges; when it
    is not connected the background is empty (all +inf), so every occlusion
    by an object is reported as dynamic. ``occlusion_regions`` is a state
    output, updated at the given period, in the occlusion_regions layout of
    systems.formats.
    Its stamp is the newest scan stamp.

    With a `floor` and ``params.over_time``, the detector also keeps the
    `HiddenSpace` of the floor (its state lives in the system, like the
    background cache: a context is one run), cleared when the background is
    recorded, and reports only the part of each region where an unseen person
    could be.
    """

    def __init__(
        self,
        scanners: dict,
        params: OcclusionParams,
        period: float,
        floor: Floor | None = None,
        person_speed: float | None = None,
    ):
        """Args:
        scanners: name -> (X_RS as (x, y, yaw) in R or a Pose2d, beam angles
            in S (N,), max_range).
        params: the OcclusionParams (validated here).
        period: the update period (s).
        floor: the floor people can reach; None reports every occluded region.
        person_speed: K_H, the speed at which the hidden space grows (m/s);
            needed with a floor.
        """
        super().__init__()
        self._params = params.validate()
        if not (math.isfinite(period) and period > 0):
            raise ValueError("period must be > 0")
        self._cache = OcclusionCache()
        self._scanners = []
        templates = []
        for name, (X_RS, angles_S, max_range) in scanners.items():
            if hasattr(X_RS, "yaw"):
                x, y, yaw = X_RS.x, X_RS.y, X_RS.yaw
            else:
                x, y, yaw = (float(v) for v in X_RS)
            angles = yaw + np.asarray(angles_S, dtype=float).reshape(-1)
            origin = np.array([x, y])
            template = ScannerView(origin, angles, np.zeros(angles.size), max_range)  # validates
            templates.append(template)
            scan_port = self.DeclareVectorInputPort(f"scan_{name}", scan_size(angles.size))
            bg_port = self.DeclareVectorInputPort(f"background_ranges_{name}", angles.size)
            self._scanners.append((origin, angles, float(max_range), scan_port, bg_port))
        # The compiled per-scan path: ranges stacked in the views' beam order
        # (a clockwise scan is reversed, as ScannerView does).
        self._compiled = CompiledScans(self._params, templates, self._cache)
        self._reversed = [a.size > 1 and a[1] < a[0] for _, a, _, _, _ in self._scanners]
        self._ranges = np.empty(sum(t.angles.size for t in templates))
        self._background_ranges = None
        self._background_views = None
        self._period = float(period)
        self._hidden = None
        if floor is not None and self._params.over_time:
            if person_speed is None:
                raise ValueError("a floor needs the person_speed its hidden space grows at")
            views = [(t.origin, t.angles, t.max_range) for t in templates]
            self._hidden = HiddenSpace(
                floor.validate(), views, person_speed, self._params.hidden_cell
            )
        self._hidden_background = None
        initial = pack_occlusion_regions(0.0, False, [], params.max_regions, params.max_vertices)
        self._state_index = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=period, offset_sec=0.0, update=self._update
        )
        self.DeclareStateOutputPort("occlusion_regions", self._state_index)

    def params(self) -> OcclusionParams:
        return self._params

    def hidden_space(self) -> HiddenSpace | None:
        """The floor's HiddenSpace (None without a floor or with over_time off)."""
        return self._hidden

    def _update(self, context, discrete_state):
        scans, backgrounds, stamp = [], [], -math.inf
        at = 0
        for (_, angles, _, scan_port, bg_port), rev in zip(
            self._scanners, self._reversed, strict=True
        ):
            scan_stamp, valid, ranges = unpack_scan(scan_port.Eval(context))
            stamp = max(stamp, scan_stamp)
            n = angles.size
            if not valid:
                ranges = np.full(n, np.nan)
            if bg_port.HasValue(context):
                bg = np.asarray(bg_port.Eval(context), dtype=float)
            else:
                bg = np.full(n, np.inf)
            self._ranges[at : at + n] = ranges[::-1] if rev else ranges
            at += n
            scans.append(ranges)
            backgrounds.append(bg)
        if not math.isfinite(stamp):
            stamp = 0.0
        vector = self._compiled.port_vector(self._ranges, self._background(backgrounds), stamp)
        if vector is None:
            views = [
                ScannerView(origin, angles, ranges, max_range)
                for (origin, angles, max_range, _, _), ranges in zip(
                    self._scanners, scans, strict=True
                )
            ]
            result = compute_occlusion(
                views, self._background(backgrounds), self._params, cache=self._cache
            )
            vector = pack_occlusion_result(stamp, result, self._params)
        if self._hidden is not None:
            vector = self._restrict(vector, backgrounds)
        discrete_state.get_mutable_vector(int(self._state_index)).SetFromVector(vector)

    def _restrict(self, vector, backgrounds):
        """Updates the hidden space with this tick's scans and keeps only the part of each
        region where somebody could be; a fallback result (valid = 0) is kept whole."""
        hidden = self._hidden
        views = self._background(backgrounds)
        if views is not self._hidden_background:
            self._hidden_background = views
            if any(np.isfinite(v.ranges).any() for v in views):
                hidden.clear()  # the background is recorded with the cell clear
            else:
                hidden.reset()
        at, scans = 0, []
        for _, angles, _, _, _ in self._scanners:
            scans.append(self._ranges[at : at + angles.size])
            at += angles.size
        hidden.update(scans, self._period)
        stamp, valid, regions = unpack_occlusion_regions(vector, self._params.max_vertices)
        if not valid:
            return vector
        kept = hidden.restrict(regions)
        whole = len(kept) == len(regions)
        if whole and all(a[1] is b[1] for a, b in zip(kept, regions, strict=True)):
            return vector  # every region may hold somebody whole: the vector stands
        return pack_occlusion_regions(
            stamp, True, kept, self._params.max_regions, self._params.max_vertices
        )

    def _background(self, backgrounds):
        """The background ScannerViews, the same list while the background ranges stay the same."""
        held = self._background_ranges
        if held is None or not all(
            np.array_equal(a, b, equal_nan=True) for a, b in zip(held, backgrounds, strict=True)
        ):
            self._background_ranges = [b.copy() for b in backgrounds]
            self._background_views = [
                ScannerView(origin, angles, bg, max_range)
                for (origin, angles, max_range, _, _), bg in zip(
                    self._scanners, self._background_ranges, strict=True
                )
            ]
        return self._background_views
