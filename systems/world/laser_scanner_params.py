"""The parameters of a simulated 2D laser scanner (SICK LMS 291 class) and its beam layout.

Loaded from a scenario with yaml_load_typed; systems.world.laser_scanner simulates the scanner,
systems.world.laser_raycast casts its beams.
"""

import dataclasses as dc
import math
import typing

import numpy as np

from systems.config_checks import (
    Checks,
    Validation,
    finite,
    in_range,
    integer,
    non_empty,
    non_negative,
    positive,
)
from systems.geometry2d import Pose2d


@dc.dataclass
class LaserScannerParams:
    """Parameters of one simulated scanner; loadable with yaml_load_typed.

    Defaults follow the SICK LMS 291 used by NISTIR 7851 §3. Design: docs/laser_scanner.md
    (where each default comes from).
    """

    # The scanner's name: its ports are scan_<name>, background_ranges_<name>.
    name: str = "scanner"
    # The field of view (degrees), centred ahead: 180° from -90° to +90°.
    fov_deg: float = 180.0
    # The angle between beams (degrees); 0.5° gives 361 beams over 180°.
    resolution_deg: float = 0.5
    # The scan rate (Hz): the LMS 291's 0.5° scans are interlaced over two 75 Hz mirror turns.
    rate_hz: float = 37.5
    # Farther returns read +inf, no return (m); the LMS 291's range for dark targets.
    max_range: float = 30.0
    # Closer returns are not measurable and read NaN (m).
    min_range: float = 0.05
    # The Gaussian 1-sigma range noise (m).
    range_noise_sigma: float = 0.01
    # The per-beam chance of a NaN, a lost return.
    dropout_probability: float = 0.0
    # The scan noise of scan k is drawn from rng(seed, k), independent of the simulation's
    # history.
    seed: int = 0
    # X_WS, the pose of the scanner frame S in W: x (m).
    mount_x: float = 0.0
    # X_WS: y (m).
    mount_y: float = 0.0
    # The scan-plane height (m): which of the cell's solids the scanner sees, and their sections
    # (systems.world.cell_obstacles); legs cross every plane below about 0.8 m.
    mount_z: float = 0.4
    # X_WS: yaw (rad).
    mount_yaw: float = 0.0
    # The time from the end of a scan to its arrival at the tracker (s): 732 bytes at 500 kBd.
    # Not applied by the scanner: the diagram builder inserts the delay, and the timing budget
    # reads it.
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

    CHECKS: typing.ClassVar[Checks] = (
        non_empty("name"),
        in_range("fov_deg", low=0.0, high=360.0, bounds="(]"),
        positive("resolution_deg", "rate_hz", "max_range"),
        non_negative("min_range", "range_noise_sigma", "transmission_latency"),
        in_range("dropout_probability", low=0.0, high=1.0),
        integer("seed", low=0),
        finite("mount_x", "mount_y", "mount_z", "mount_yaw"),
    )

    def validate(self, where: str = "scanner") -> "LaserScannerParams":
        """Raises ValueError naming every bad field under `where`; returns self if all good."""
        v = Validation(self, where)
        if v.ok("fov_deg", "resolution_deg"):
            steps = self.fov_deg / self.resolution_deg
            v.require(
                abs(steps - round(steps)) < 1e-6 and round(steps) >= 1,
                "resolution_deg",
                f"a whole fraction of fov_deg ({self.fov_deg!r})",
            )
        if v.ok("min_range", "max_range"):
            v.require(
                self.max_range > self.min_range,
                "max_range",
                f"> min_range ({self.min_range!r})",
            )
        return v.finish()


def beam_angles(params: LaserScannerParams) -> np.ndarray:
    """The N beam angles (rad) in S, from -fov/2 counter-clockwise."""
    n = params.num_beams()
    fov = math.radians(params.fov_deg)
    return -0.5 * fov + math.radians(params.resolution_deg) * np.arange(n)
