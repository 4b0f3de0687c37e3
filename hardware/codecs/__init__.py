"""Pure conversions between the ssm_lcm messages and the port vectors.

The port vectors are the fixed-size layouts of :mod:`systems.formats`; the
messages are the lcm-gen bindings of ``hardware/lcmtypes/*.lcm``. Nothing here
touches a bus, a clock or a socket, so every function is testable on its own
and the Drake codec systems stay thin wrappers.

Conventions:

* **Clocks.** A message carries ``utime`` in integer µs on the clock of its
  producer (scanner, robot controller, tracker, SSM controller; App. C of
  NISTIR 7851: "relative time stamps from independent and unknown epochs").
  A port vector carries seconds on the diagram clock. Every conversion takes
  an explicit, keyword-only ``clock_offset`` [s] defined by::

      diagram_time = producer_time + clock_offset

  The offset is applied in integer µs (``round(clock_offset * 1e6)``) before
  the one conversion to float, so a round trip is exact to the µs while the
  diagram stamp is below 2**51 µs (~71 years; float64 resolution), even when
  the producer counts µs since the Unix epoch.
* **Encoding** (vector → message) is for data this process produced; a
  malformed vector is a programming error and raises ``ValueError``.
* **Validation** (``validate_*``) is for data that arrived from outside. It
  never raises for a malformed message: it returns a short reason string, or
  ``None`` when the message is acceptable. Decoding (message → vector)
  assumes a validated message.
* :class:`SequenceGuard` rejects replayed and out-of-order messages.
"""

# The package's modules, one message family each; this namespace is the API.

from hardware.codecs.commands import (
    SsmStatus,
    command_msg_to_vector,
    command_vector_to_msg,
    status_from_msg,
    status_to_msg,
    validate_command,
    validate_status,
)
from hardware.codecs.common import (
    DEFAULT_LIMITS,
    MICROS_PER_SECOND,
    Limits,
    Reason,
    seconds_to_utime,
    utime_to_seconds,
)
from hardware.codecs.robot_status import (
    ArmConfiguration,
    ControllerState,
    configuration_of,
    controller_state_of,
    robot_status_msg_to_vector,
    robot_status_to_msg,
    validate_robot_status,
)
from hardware.codecs.scans import (
    ScanMetadata,
    scan_metadata_of,
    scan_msg_to_vector,
    scan_vector_to_msg,
    validate_scan,
)
from hardware.codecs.sequence import (
    SequenceGuard,
)
from hardware.codecs.tracks import (
    OcclusionRegion,
    occlusions_from_msg,
    occlusions_to_msg,
    tracks_msg_to_vector,
    tracks_vector_to_msg,
    validate_occlusions,
    validate_tracks,
)

__all__ = [
    "DEFAULT_LIMITS",
    "MICROS_PER_SECOND",
    "ArmConfiguration",
    "ControllerState",
    "Limits",
    "OcclusionRegion",
    "Reason",
    "ScanMetadata",
    "SequenceGuard",
    "SsmStatus",
    "command_msg_to_vector",
    "command_vector_to_msg",
    "configuration_of",
    "controller_state_of",
    "occlusions_from_msg",
    "occlusions_to_msg",
    "robot_status_msg_to_vector",
    "robot_status_to_msg",
    "scan_metadata_of",
    "scan_msg_to_vector",
    "scan_vector_to_msg",
    "seconds_to_utime",
    "status_from_msg",
    "status_to_msg",
    "tracks_msg_to_vector",
    "tracks_vector_to_msg",
    "utime_to_seconds",
    "validate_command",
    "validate_occlusions",
    "validate_robot_status",
    "validate_scan",
    "validate_status",
    "validate_tracks",
]
