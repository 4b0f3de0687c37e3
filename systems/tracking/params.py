"""The tunables of the laser human tracker (NISTIR 7851 §3), and its regions.

HumanTrackerParams is plain data (loadable with yaml_load_typed); the
pipeline is described in systems.tracking.pipeline.
"""

import dataclasses as dc
import typing

import numpy as np

from systems.config_checks import (
    Checks,
    Validation,
    boolean,
    finite,
    in_range,
    integer,
    non_negative,
    positive,
    shape,
)


@dc.dataclass
class HumanTrackerParams:
    """Every tunable of the laser human tracker. SI units, frame R.

    Can be loaded with ``pydrake.common.yaml.yaml_load_typed``. Design: docs/tracking.md.
    """

    # Scanners.
    # The scan period (s); also the LeafSystem's update period.
    scan_period: float = 1.0 / 37.5
    # Nearer returns are ignored (m).
    min_range: float = 0.05
    # Farther returns are treated as no return (m).
    max_range: float = 30.0
    # A scanner without a new scan for this long is unhealthy (s): six scan periods, so that
    # the first STOP after a scanner falls silent (this, plus a tracker tick and a controller
    # tick, less the age of the last scan) comes within 0.2 s.
    scanner_timeout: float = 0.16
    # A scan with more than this fraction of NaN beams makes its scanner unhealthy.
    max_dropout_fraction: float = 0.2
    # A scan that loses more than this fraction of its scanner's reference beams (the
    # background's steady returns: a wall, a column) makes the scanner unhealthy: blinded,
    # tilted or covered.
    max_reference_loss_fraction: float = 0.5
    # Scans this close in stamp are fused (s).
    scan_fusion_window: float = 0.014

    # Background (b).
    # Scans recorded per scanner.
    background_frames: int = 10
    # The low quantile of a beam's finite returns that becomes its background range.
    background_quantile: float = 0.25
    # A beam with fewer finite returns than this fraction has an infinite background.
    background_min_return_fraction: float = 0.5
    # A return must be this much nearer than the background to be foreground (m) ...
    background_margin: float = 0.1
    # ... plus this many standard deviations σ of the beam's recorded returns ...
    background_sigma_gain: float = 3.0
    # ... with k·σ capped at this, so that no wide blind bands form (m).
    background_sigma_margin_max: float = 0.1
    # A recording with more than this fraction of mostly-NaN beams fails.
    background_max_unknown_fraction: float = 0.2
    # A beam that returned within range in at least this fraction of the recorded frames is a
    # reference beam (the reference contour).
    background_reference_return_fraction: float = 0.9
    # A background with fewer reference beams than this keeps the scanner unhealthy: with
    # nothing to lose, a blinded scanner would look like an empty cell (0: accepted, warned).
    background_min_reference_beams: int = 10

    # Clustering and legs (c).
    # A jump of more than this between consecutive foreground points breaks a cluster (m).
    cluster_jump_distance: float = 0.15
    # Known non-foreground beams allowed inside a cluster.
    max_beam_gap: int = 0
    # The fewest points of a leg cluster: a 0.12 m leg at 5.5 m spans 2-3 beams at 0.5°.
    min_cluster_points: int = 2
    # Wider clusters are split into pieces (m).
    max_leg_width: float = 0.35
    # The radius of a leg (m).
    leg_radius: float = 0.06
    # How far a leg centre is pushed from the cluster centroid along the beam, since a scanner
    # sees the front surface of a leg (m); about π/4 · leg_radius.
    leg_center_offset: float = 0.05
    # Legs of two scanners closer than this are the same leg (m).
    leg_merge_distance: float = 0.12

    # People.
    # Two legs within this form one person (m).
    pairing_distance: float = 0.6
    # The output radius of a two-leg person, pairing_distance/2 + leg_radius (m).
    person_radius: float = 0.36
    # The output radius of a person with only one leg seen lately (m).
    single_leg_radius: float = 0.66
    # How long a two-leg hit keeps person_radius (s).
    pair_memory: float = 0.5
    # Track-guided pairing: a leg within person_radius of a tracked person's prediction
    # belongs to the nearest one, and legs of two tracked people at least this far apart
    # are never paired, however near the legs (two people walking close); 0 pairs by the
    # legs' distances alone (m).
    pairing_track_separation: float = 0.3

    # Kalman filter (e).
    # The spectral density of the white acceleration process noise (m²/s³).
    acceleration_variance: float = 1.0
    # The measurement standard deviation of a two-leg person (m).
    measurement_std: float = 0.03
    # The measurement standard deviation of a one-leg person (m).
    single_leg_measurement_std: float = 0.15
    # The initial velocity standard deviation (m/s), K_H: the ISO 13855 worst case.
    initial_velocity_std: float = 2.0
    # The cap of a coasting track's position standard deviation (m).
    max_position_std: float = 2.0

    # Association (d).
    # The Mahalanobis d² gate (99.9 %, 2 degrees of freedom).
    gate_chi2: float = 13.8
    # The largest Euclidean gate (m).
    gate_distance: float = 0.8
    # Coasting tracks: the Euclidean gate is gate_sigma times the position σ ...
    gate_sigma: float = 3.0
    # ... capped at this (m).
    reacquire_distance: float = 1.5
    # No new track starts this close to an existing one (m).
    new_track_exclusion: float = 0.3

    # Track management (f).
    # Hits that confirm a tentative track.
    confirm_hits: int = 2
    # A tentative track without a hit for this long is deleted (s).
    tentative_timeout: float = 0.1
    # A confirmed track without a hit for this long is coasting (s).
    coast_after: float = 0.06
    # How long a coasting track keeps a constant velocity (s) ...
    coast_cv_time: float = 0.3
    # ... after which its velocity decays to zero with this time constant (s).
    velocity_decay_time: float = 0.5
    # A track that is not held is deleted after this long without a hit (s).
    coast_timeout: float = 1.0
    # The cell boundary: tracks start only inside it and are deleted (unless held) when they
    # leave it; x_min, x_max, y_min, y_max in R (m).
    monitored_region: list[float] = dc.field(default_factory=lambda: [-3.0, 3.0, -3.0, 3.0])
    # The region in which a track is held, never deleted by the tracker; x_min, x_max, y_min,
    # y_max in R (m), inside monitored_region.
    protected_region: list[float] = dc.field(default_factory=lambda: [-2.0, 2.0, -2.0, 2.0])
    # Measurements this far outside the monitored region still associate (m).
    region_margin: float = 0.5

    # Real scans: systems.tracking.scanner_models sets these; 0 or False leaves each rule out.
    # Beams with no background return ignore returns this near max_range (m).
    background_edge_band: float = 0.0
    # A return is foreground only if nearer than the background of its k neighbouring beams on
    # either side too (beams).
    background_neighbour_beams: int = 0
    # A free-standing background object read farther than for this long recedes (s).
    background_recede_time: float = 0.0
    # Mostly-unknown beams keep the background of the returns they had.
    background_sparse_returns: bool = False
    # Narrower clusters are not legs (m).
    leg_min_width: float = 0.0
    # A leg has at least as many beams as this width spans at its range (m).
    leg_min_points_width: float = 0.0
    # A new track within takeover_speed times a lost track's silent time takes it over (m/s) ...
    takeover_speed: float = 0.0
    # ... up to this distance, and at least leg pairing's (m).
    takeover_distance: float = 0.0
    # Tracks outside every scanner's view are not held.
    release_outside_view: bool = False
    # How long a lost track's place must be seen empty before it is released (s).
    release_empty_time: float = 0.0

    # Capacities and timing budget.
    # The capacity of the tracked_objects port.
    max_objects: int = 10
    # The capacity of the internal track table, tentative and confirmed.
    max_tracks: int = 64
    # The capacity of the leg_clusters port (visualisation).
    max_leg_clusters: int = 40
    # The processing latency (s), carried for the timing budget, not applied.
    processing_latency: float = 0.005

    CHECKS: typing.ClassVar[Checks] = (
        positive(
            "scan_period",
            "max_range",
            "scanner_timeout",
            "background_margin",
            "cluster_jump_distance",
            "max_leg_width",
            "leg_radius",
            "leg_merge_distance",
            "pairing_distance",
            "person_radius",
            "single_leg_radius",
            "acceleration_variance",
            "measurement_std",
            "single_leg_measurement_std",
            "initial_velocity_std",
            "max_position_std",
            "gate_chi2",
            "gate_distance",
            "reacquire_distance",
            "gate_sigma",
            "tentative_timeout",
            "coast_after",
            "velocity_decay_time",
            "coast_timeout",
        ),
        non_negative(
            "min_range",
            "scan_fusion_window",
            "background_sigma_gain",
            "background_sigma_margin_max",
            "leg_center_offset",
            "new_track_exclusion",
            "coast_cv_time",
            "pair_memory",
            "pairing_track_separation",
            "region_margin",
            "processing_latency",
            "background_edge_band",
            "background_recede_time",
            "leg_min_width",
            "leg_min_points_width",
            "takeover_speed",
            "takeover_distance",
            "release_empty_time",
        ),
        in_range(
            "max_dropout_fraction",
            "background_max_unknown_fraction",
            "background_quantile",
            "background_min_return_fraction",
            "background_reference_return_fraction",
            "max_reference_loss_fraction",
            low=0.0,
            high=1.0,
        ),
        integer("background_min_reference_beams", low=0),
        integer(
            "background_frames",
            "min_cluster_points",
            "confirm_hits",
            "max_objects",
            "max_tracks",
            "max_leg_clusters",
            low=1,
        ),
        integer("max_beam_gap", "background_neighbour_beams", low=0),
        boolean("background_sparse_returns", "release_outside_view"),
        shape("monitored_region", "protected_region", dims=(4,)),
        finite("monitored_region", "protected_region"),
    )

    def validate(self, where: str = "tracker") -> "HumanTrackerParams":
        """Raises ValueError naming every bad field under `where`; returns self."""
        v = Validation(self, where)
        if v.ok("min_range", "max_range"):
            v.require(
                self.min_range < self.max_range, "min_range", f"< max_range ({self.max_range!r})"
            )
        if v.ok("background_edge_band", "max_range"):
            v.require(
                self.background_edge_band < self.max_range,
                "background_edge_band",
                f"< max_range ({self.max_range!r})",
            )
        if v.ok("max_objects", "max_tracks"):
            v.require(
                self.max_tracks >= self.max_objects,
                "max_tracks",
                f">= max_objects ({self.max_objects!r})",
            )
        if v.ok("gate_distance", "reacquire_distance"):
            v.require(
                self.reacquire_distance >= self.gate_distance,
                "reacquire_distance",
                f">= gate_distance ({self.gate_distance!r})",
            )
        for name in ("monitored_region", "protected_region"):
            region = getattr(self, name)
            if v.ok(name):
                v.require(
                    region[0] < region[1] and region[2] < region[3],
                    name,
                    "[x_min, x_max, y_min, y_max] with x_min < x_max and y_min < y_max",
                )
        if v.ok("monitored_region", "protected_region"):
            v.require(
                _region_contains_region(self.monitored_region, self.protected_region),
                "protected_region",
                f"inside monitored_region ({self.monitored_region!r})",
            )
        return v.finish()


def _region_contains_region(outer, inner) -> bool:
    return (
        outer[0] <= inner[0]
        and inner[1] <= outer[1]
        and outer[2] <= inner[2]
        and inner[3] <= outer[3]
    )


def in_region(region, p: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Which of the points p (N, 2) lie in the rectangle [x_min, x_max, y_min, y_max]."""
    return (
        (p[:, 0] >= region[0] - margin)
        & (p[:, 0] <= region[1] + margin)
        & (p[:, 1] >= region[2] - margin)
        & (p[:, 1] <= region[3] + margin)
    )
