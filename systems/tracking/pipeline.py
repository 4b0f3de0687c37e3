"""Laser-scanner human tracker pipeline (NISTIR 7851 §3), plain numpy.

``LaserPersonTracker`` runs the pipeline of §3; the HumanTracker LeafSystem
(systems.tracking.tracker) calls it. Its tunables are HumanTrackerParams
(systems.tracking.params); its state is a TrackerMemory
(systems.tracking.memory). The steps, for every scan in stamp order:

(a) registration: every range becomes a point in the robot frame R (pose X_RS per scanner);
(b) background (systems.tracking.background): a return is foreground only if it is nearer
    than the recorded background by a margin; the background is recorded only on command and
    nothing learns into it;
(c) legs and people (systems.tracking.legs): clusters of foreground beams become legs, and
    legs within ``pairing_distance`` are paired into people; the tracks guide the pairing,
    so that legs of two people walking close are never paired (``pairing_tracks``);
(d) association (systems.tracking.management): Mahalanobis and Euclidean gates, then one
    globally optimal assignment;
(e) filtering (systems.tracking.tracks): a constant-velocity Kalman filter per track;
(f) track management: tentative, confirmed and coasting tracks; a track *held* in the
    protected region is never deleted by the tracker, only by re-recording the background
    (or ``LaserPersonTracker.clear_tracks``).

By default the steps run as compiled kernels (systems.tracking.kernels,
systems.tracking.track_kernels) that reproduce this numpy reference: the same decisions,
floats within a few ulp (tests.systems.tracking.test_kernels).

**Real scans.** HumanTrackerParams' defaults are the simulated cell's. The
parameters of a real scanner (systems.tracking.scanner_models, per scanner
model or from a recording's geometry) add rules that are off by default: in
(b), the background ignores the flickering edge of the range, takes its
neighbours' thresholds, keeps the returns of mostly-invalid beams and recedes
where a free-standing object has gone (systems.tracking.background); in (c),
legs need a leg's width and point count for their range
(systems.tracking.legs: ``leg_shape_ok``); in (f), after each track step,
a lost track is merged into the track that takes over its person, released
where every beam through its place shows it empty, or deleted when it left
through the edge of the view (systems.tracking.lost_tracks). A held track
whose place is occluded is never released or taken over from afar: there the
stop-safe rule stands.

**Health** (``healthy = 0`` makes the SSM stop the robot): unhealthy while no background
exists, one is being recorded or the last recording failed; while a background has fewer than
``background_min_reference_beams`` reference beams (a blinded scanner could not be told from an
empty cell; 0 accepts it, warned at the recording); while any scanner has not delivered a scan,
delivered an invalid one, had more than ``max_dropout_fraction`` NaN beams, had no return
within range on any beam, lost more than ``max_reference_loss_fraction`` of its reference beams
(blinded, covered or tilted) or been silent for ``scanner_timeout``; while there are more
confirmed people than ``max_objects`` or the track table is full; and after an exception in
processing, latched until the next background recording.

Positions are m in R, times s.

Design: docs/tracking.md (each step, the stop-safe deletion rule, health, and the evaluation).
"""

import logging
import math

import numpy as np

from systems import formats, kernel_tools
from systems.geometry2d import Pose2d
from systems.tracking.background import read_only
from systems.tracking.kernels import detect_group, unknown_fraction
from systems.tracking.legs import (
    BIG_COST,
    EXACT_COMPONENT_SIZE,
    NO_TRACKS,
    ScannerConfig,
    cluster_legs,
    merge_legs,
    pair_legs,
)
from systems.tracking.lost_tracks import manage_lost_tracks
from systems.tracking.management import update_tracks
from systems.tracking.memory import Detections, TrackerMemory
from systems.tracking.params import HumanTrackerParams, in_region
from systems.tracking.track_kernels import kernel_params
from systems.tracking.track_kernels import track_rows as track_rows_kernel
from systems.tracking.tracks import TrackTable, max_eigenvalue_2x2

_logger = logging.getLogger(__name__)

# The track_rows kernel's columns (systems.tracking.track_kernels: track_rows).
_ROW_FIELDS = np.array(
    [
        formats.TRACK[name]
        for name in (
            "valid",
            "id",
            "x",
            "y",
            "vx",
            "vy",
            "radius",
            "stamp",
            "var_x",
            "cov_xy",
            "var_y",
            "var_vx",
            "var_vy",
        )
    ],
    dtype=np.int64,
)


class LaserPersonTracker:
    """The §3 pipeline (plain numpy). One call of process() is one tracker tick.

    The mutable state is a TrackerMemory. By default the tracker owns one
    (``self.memory``); the LeafSystem passes its own from the context instead.
    """

    def __init__(
        self,
        scanners: dict[str, tuple[Pose2d, np.ndarray]],
        params: HumanTrackerParams | None = None,
    ):
        self.params = (params or HumanTrackerParams()).validate()
        if not scanners:
            raise ValueError("at least one scanner is needed")
        self.scanners = {
            name: ScannerConfig(name, X_RS, np.asarray(angles, dtype=float).ravel())
            for name, (X_RS, angles) in scanners.items()
        }
        self._kernel_params = kernel_params(self.params, BIG_COST)
        p = self.params
        # detect_group's scalar arguments, after the per-group arrays (u_R .. offsets).
        self._detect_scalars = (
            float(p.min_range),
            float(p.max_range),
            float(p.min_cluster_points),
            float(p.max_beam_gap),
            float(p.cluster_jump_distance),
            float(p.max_leg_width),
            float(p.leg_center_offset),
            float(p.leg_min_width),
            float(p.leg_min_points_width),
            float(p.leg_merge_distance),
            BIG_COST,
            float(p.pairing_distance),
            EXACT_COMPONENT_SIZE,
        )
        region = self.params.protected_region
        self._region_centre = np.array(
            [0.5 * (region[0] + region[1]), 0.5 * (region[2] + region[3])]
        )
        self._group_geometry = {}  # names of a group's scanners → (u_R, p_RS, offsets, ...)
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
        memory.legs = read_only(np.empty((0, 2)))

    # One tick. ----------------------------------------------------------

    def process(
        self, scans: dict[str, tuple[float, bool, np.ndarray]], memory: TrackerMemory | None = None
    ) -> None:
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
                raise ValueError(
                    f"scan_{name} has {ranges.size} beams, expected {self.scanners[name].num_beams}"
                )
            status.last_stamp = float(stamp)
            status.received = True
            status.ticks_since_new = 0
            status.valid = bool(valid)
            status.dropout_fraction = self._dropout_fraction(memory, name, ranges) if valid else 1.0
            background = memory.backgrounds[name]
            status.reference_loss = background.reference_loss(ranges) if background.ready else 0.0
            status.any_return = bool(
                np.any((ranges >= params.min_range) & (ranges <= params.max_range))
            )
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
                if memory.backgrounds[name].add(ranges):
                    self._report_background(name, memory.backgrounds[name])
            return
        if not all(bg.ready for bg in memory.backgrounds.values()):
            return
        for _, name, ranges in group:
            memory.backgrounds[name].observe(ranges)
        detections = self.detect(group, memory)
        for points in detections.points.values():
            points.flags.writeable = False
        detections.legs.flags.writeable = False
        memory.foreground.update(detections.points)
        memory.legs = detections.legs
        self._track(memory, detections)
        manage_lost_tracks(memory, group, self.scanners, self.params)

    def _report_background(self, name: str, background) -> None:
        """Logs what a new background can tell: its reference contour."""
        if background.failed:
            _logger.warning(
                "scanner %s: background recording failed (%.0f%% unknown beams)",
                name,
                100.0 * background.unknown_fraction,
            )
            return
        count, needed = background.num_reference, self.params.background_min_reference_beams
        share = count / background.num_beams
        if count < needed:
            _logger.warning(
                "scanner %s: the background has only %d reference beams (%.1f%%), fewer than "
                "background_min_reference_beams=%d: a blinded scanner cannot be told from an "
                "empty cell, so the tracker stays unhealthy; put a wall, a column or a post in "
                "view and re-record",
                name,
                count,
                100.0 * share,
                needed,
            )
        elif needed == 0:
            _logger.warning(
                "scanner %s: %d reference beams (%.1f%%) and background_min_reference_beams=0: "
                "with few of them a blinded scanner cannot be told from an empty cell; only a "
                "scan without any return is a fault",
                name,
                count,
                100.0 * share,
            )
        else:
            _logger.info(
                "scanner %s: background recorded, %d reference beams (%.1f%%)",
                name,
                count,
                100.0 * share,
            )

    def detect(self, group, memory: TrackerMemory | None = None) -> Detections:
        """Legs and people of a group of (stamp, name, ranges) scans, in R."""
        memory = self.memory if memory is None else memory
        if kernel_tools.enabled():
            return self._detect_compiled(group, memory)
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
        pairs = pair_legs(
            legs,
            params.pairing_distance,
            self.pairing_tracks(memory, max(item[0] for item in group)),
            params.person_radius,
            params.pairing_track_separation,
        )
        people = np.empty((len(pairs), 2))
        pair = np.zeros(len(pairs), dtype=bool)
        for k, (i, j) in enumerate(pairs):
            if j < 0:
                people[k] = legs[i]
            else:
                people[k] = 0.5 * (legs[i] + legs[j])
                pair[k] = True
        near = in_region(params.monitored_region, people, params.region_margin)
        return Detections(max(item[0] for item in group), points, legs, people[near], pair[near])

    def _detect_compiled(self, group, memory: TrackerMemory) -> Detections:
        """detect() in one compiled call (systems.tracking.kernels: detect_group)."""
        params = self.params
        names = tuple(item[1] for item in group)
        geometry = self._group_geometry.get(names)
        if geometry is None:
            configs = [self.scanners[name] for name in names]
            geometry = (
                np.ascontiguousarray(np.vstack([c.u_R for c in configs])),
                np.ascontiguousarray(np.vstack([c.p_RS for c in configs])),
                np.cumsum([0] + [c.num_beams for c in configs]).astype(np.int64),
                np.array([c.resolution for c in configs]),
                np.asarray(params.monitored_region, dtype=float),
            )
            self._group_geometry[names] = geometry
        u_R, p_RS, offsets, resolutions, region = geometry
        if len(group) == 1:
            ranges = group[0][2]
            threshold = memory.backgrounds[names[0]].threshold
        else:
            ranges = np.concatenate([item[2] for item in group])
            # Read-only like one background's threshold: detect_group compiles once.
            threshold = read_only(
                np.concatenate([memory.backgrounds[name].threshold for name in names])
            )
        points, num_points, legs, people, pair = detect_group(
            ranges,
            threshold,
            u_R,
            p_RS,
            offsets,
            resolutions,
            *self._detect_scalars,
            region,
            float(params.region_margin),
            self.pairing_tracks(memory, max(item[0] for item in group)),
            float(params.person_radius),
            float(params.pairing_track_separation),
        )
        foreground = {
            name: points[offsets[s] : offsets[s] + num_points[s]] for s, name in enumerate(names)
        }
        return Detections(max(item[0] for item in group), foreground, legs, people, pair)

    def pairing_tracks(self, memory: TrackerMemory, stamp: float) -> np.ndarray:
        """The people that guide the leg pairing of a group stamped `stamp` (K, 2): the
        confirmed tracks hit within coast_after, predicted to the stamp at constant
        velocity. A coasting track does not guide: where it is is no longer known."""
        table = memory.tracks
        if len(table) < 2 or not math.isfinite(memory.time):
            return NO_TRACKS
        seen = table.confirmed & (stamp - table.last_hit <= self.params.coast_after)
        if np.count_nonzero(seen) < 2:
            return NO_TRACKS
        dt = max(stamp - memory.time, 0.0)
        x = table.x[seen]
        return np.ascontiguousarray(x[:, :2] + dt * x[:, 2:4])

    def _track(self, memory: TrackerMemory, detections: Detections) -> None:
        update_tracks(memory, detections, self.params, self._kernel_params)

    def _dropout_fraction(self, memory: TrackerMemory, name: str, ranges: np.ndarray) -> float:
        """The fraction of _unknown_beams in ranges."""
        if not kernel_tools.enabled():
            return float(self._unknown_beams(memory, name, ranges).mean())
        background = memory.backgrounds[name]
        return unknown_fraction(
            ranges, background.ranges, background.ready, float(self.params.min_range)
        )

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
                reasons.append(
                    f"{name}: background recording failed "
                    f"({background.unknown_fraction:.0%} unknown beams)"
                )
            elif not background.ready:
                reasons.append(f"{name}: no background")
            elif background.num_reference < params.background_min_reference_beams:
                reasons.append(
                    f"{name}: background has only {background.num_reference} reference beams "
                    f"(background_min_reference_beams={params.background_min_reference_beams}): "
                    "a blinded scanner could not be told from an empty cell"
                )
        statuses = memory.status
        newest = max([s.last_stamp for s in statuses.values() if s.received], default=-math.inf)
        timeout = params.scanner_timeout
        for name, status in statuses.items():
            if not status.received:
                reasons.append(f"{name}: no scan yet")
                continue
            if not status.valid:
                reasons.append(f"{name}: scan flagged invalid")
            elif status.dropout_fraction > params.max_dropout_fraction:
                reasons.append(f"{name}: {status.dropout_fraction:.0%} dropouts")
            if status.valid and not status.any_return:
                reasons.append(f"{name}: no return on any beam (blinded or covered)")
            if status.valid and status.reference_loss > params.max_reference_loss_fraction:
                reasons.append(
                    f"{name}: {status.reference_loss:.0%} of its "
                    f"{memory.backgrounds[name].num_reference} reference beams lost "
                    "(blinded, covered or tilted)"
                )
            if status.ticks_since_new * params.scan_period > timeout:
                reasons.append(f"{name}: silent for {status.ticks_since_new} ticks")
            if newest - status.last_stamp > timeout:
                # Its scans still arrive, but late: the tracks' stamp (the newest
                # scanner's) would hide that this scanner's view is old.
                reasons.append(f"{name}: {newest - status.last_stamp:.2f} s behind")
        confirmed = int(np.count_nonzero(memory.tracks.confirmed))
        if confirmed > params.max_objects:
            reasons.append(
                f"{confirmed} confirmed tracks exceed max_objects={params.max_objects} "
                f"(the tracked_objects capacity; only the {params.max_objects} nearest are output)"
            )
        if memory.table_full:
            reasons.append(f"track table full (max_tracks={params.max_tracks})")
        return reasons

    def held_ids(self, memory: TrackerMemory | None = None) -> set[int]:
        """The ids of the confirmed tracks kept only by the stop-safe hold rule: no hit
        for coast_timeout (a track that is not held would have been deleted)."""
        memory = self.memory if memory is None else memory
        table = memory.tracks
        silent = memory.time - table.last_hit > self.params.coast_timeout
        return {int(i) for i in table.ids[table.confirmed & silent]}

    def track_rows(self, memory: TrackerMemory | None = None) -> np.ndarray:
        """Confirmed tracks as (K, 13) rows of formats.TRACK_FIELDS, nearest the
        protected region's centre first."""
        memory = self.memory if memory is None else memory
        params = self.params
        table = memory.tracks
        if kernel_tools.enabled():
            rows, ok = track_rows_kernel(
                table.x,
                table.P,
                table.ids,
                table.confirmed,
                table.last_hit,
                table.last_pair,
                float(memory.time),
                float(params.pair_memory),
                float(params.person_radius),
                float(params.single_leg_radius),
                float(params.coast_after),
                self._region_centre,
                _ROW_FIELDS,
            )
            if ok:
                return rows
        index = np.flatnonzero(table.confirmed)
        rows = np.zeros((index.size, formats.NUM_TRACK_FIELDS))
        if index.size == 0:
            return rows
        x, P = table.x[index], table.P[index]
        stamp = memory.time
        sigma = np.sqrt(max_eigenvalue_2x2(P[:, 0, 0], P[:, 0, 1], P[:, 1, 1]))
        radius = np.where(
            stamp - table.last_pair[index] <= params.pair_memory,
            params.person_radius,
            params.single_leg_radius,
        )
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
        centre = self._region_centre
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
        stamp = max(
            [s.last_stamp for s in memory.status.values() if s.received],
            default=memory.time if math.isfinite(memory.time) else 0.0,
        )
        return formats.pack_tracks(stamp, not reasons, rows[:max_objects], max_objects)

    def foreground_rows(
        self, memory: TrackerMemory | None = None, out: np.ndarray | None = None
    ) -> np.ndarray:
        """(sum of beams, 3) rows [valid, x, y] of the latest foreground points
        (written into out if given)."""
        memory = self.memory if memory is None else memory
        if out is None:
            out = np.zeros((sum(cfg.num_beams for cfg in self.scanners.values()), 3))
        else:
            out[:] = 0.0
        start = 0
        for name in self.scanners:
            points = memory.foreground[name]
            stop = start + points.shape[0]
            out[start:stop, 0] = 1.0
            out[start:stop, 1:] = points
            start = stop
        return out

    def leg_rows(self, memory: TrackerMemory | None = None, out: np.ndarray | None = None):
        """(max_leg_clusters, 3) rows [valid, x, y] of the latest legs (truncated;
        written into out if given)."""
        memory = self.memory if memory is None else memory
        if out is None:
            out = np.zeros((self.params.max_leg_clusters, 3))
        else:
            out[:] = 0.0
        legs = memory.legs[: self.params.max_leg_clusters]
        out[: legs.shape[0], 0] = 1.0
        out[: legs.shape[0], 1:] = legs
        return out
