"""The ``ssm_models`` Drake package: the testbed robot and its workcell.

Two models, both primitive geometry only, loadable with no network:

- ``package://ssm_models/testbed_robot.urdf``: the 7-axis under-slung robot of
  NISTIR 7851 §2, a 6-axis arm hanging from a carriage on an overhead linear
  rail. Root link ``rail_base`` (weld it to the world); its frame is the robot
  frame R (x along the rail, z up, origin on the floor under mid-rail).
- ``package://ssm_models/workcell.sdf``: floor, rail columns and beam, a
  conveyor and the two laser scanners (§3). Root link ``workcell_base`` (weld it
  to the world at the same pose as ``rail_base``).
- ``nist_cell.dmd.yaml``: the two, welded to the world, as Drake model
  directives: the cell a scenario's ``directives:`` defaults to.

This module also carries the pure-Python facts other code needs without a
plant: the nominal arm posture, the names of the four robot points of §4 and of
the scanners' mount frames (whose poses ``scanner_mounts`` reads from the
workcell model). The obstacles the scanners see are read from the models'
collision geometry (ssm_diagram.models.cell_solids), never listed here. All values
are SI (metres, radians) in R; tests.robot_models.test_robot_models checks them against
the model files.
"""

import contextlib
import functools
import math
import os
from pathlib import Path
from typing import NamedTuple

from pydrake.multibody.parsing import LoadModelDirectives, Parser
from pydrake.multibody.plant import MultibodyPlant

PACKAGE_NAME = "ssm_models"
PACKAGE_DIR = Path(__file__).resolve().parent
PACKAGE_XML = str(PACKAGE_DIR / "package.xml")

ROBOT_URL = f"package://{PACKAGE_NAME}/testbed_robot.urdf"
WORKCELL_URL = f"package://{PACKAGE_NAME}/workcell.sdf"
# The NIST cell as Drake model directives (the robot and the workcell, welded to the world).
CELL_DIRECTIVES = str(PACKAGE_DIR / "nist_cell.dmd.yaml")
ROBOT_MODEL_NAME = "testbed_robot"
WORKCELL_MODEL_NAME = "workcell"
ROBOT_ROOT_LINK = "rail_base"
WORKCELL_ROOT_LINK = "workcell_base"


def nist_cell_directives() -> list:
    """The NIST cell's model directives (pydrake ModelDirective), read from CELL_DIRECTIVES."""
    return list(LoadModelDirectives(CELL_DIRECTIVES).directives)


def add_ssm_models(parser) -> None:
    """Registers the ``ssm_models`` package with a pydrake ``Parser``.

    Idempotent for this package; raises (from Drake) if the parser already
    maps ``ssm_models`` to some other directory.
    """
    package_map = parser.package_map()
    if (
        package_map.Contains(PACKAGE_NAME)
        and Path(package_map.GetPath(PACKAGE_NAME)).resolve() == PACKAGE_DIR
    ):
        return
    package_map.AddPackageXml(PACKAGE_XML)


_NETWORK_POLICY_VARIABLE = "DRAKE_ALLOW_NETWORK"


@contextlib.contextmanager
def package_map_declarations_allowed():
    """Lets Drake build a default ``PackageMap`` while its networking is denied.

    Every default ``PackageMap`` (hence every ``Parser``, and the parser inside
    ``RobotDiagramBuilder``) declares the remote ``drake_models`` package. When
    ``DRAKE_ALLOW_NETWORK`` excludes ``package_map`` (as ``make test`` does,
    with ``meshcat``) and drake_models is not in the download cache, that
    declaration throws, so no parser can even be constructed. Declaring a
    remote package downloads nothing (Drake fetches only on the first
    ``GetPath``), so inside this context ``package_map`` is added to the policy;
    on exit the variable is restored. Remove ``drake_models`` from any map
    built here (``make_parser`` does) so that nothing can fetch it later.
    """
    old = os.environ.get(_NETWORK_POLICY_VARIABLE)
    components = [c for c in (old or "").split(":") if c and c != "none"]
    if old is None or "package_map" in components:
        yield
        return
    os.environ[_NETWORK_POLICY_VARIABLE] = ":".join([*components, "package_map"])
    try:
        yield
    finally:
        os.environ[_NETWORK_POLICY_VARIABLE] = old


def make_parser(plant, scene_graph=None):
    """A pydrake ``Parser`` that knows ``ssm_models`` and cannot use drake_models.

    Works whatever ``DRAKE_ALLOW_NETWORK`` says, and never touches the network:
    ``drake_models`` is removed from the parser's package map, so a
    ``package://drake_models/...`` reference fails at once. The local
    ``drake`` package (the toy models inside the wheel) is kept.
    """
    with package_map_declarations_allowed():
        parser = Parser(plant, scene_graph)
    package_map = parser.package_map()
    if package_map.Contains("drake_models"):
        package_map.Remove("drake_models")
    add_ssm_models(parser)
    return parser


# --- Robot --------------------------------------------------------------------

# Joint names in the order of the plant's positions (rail first, as §4 reports).
JOINT_NAMES = ("rail", "joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6")

# The nominal posture: arm folded out towards +y with the tool pointing straight
# down (joint_2 + joint_3 + joint_5 = 0). At rail = 0 the TCP is at about
# (0, 0.65, 1.20), well above the scan plane. Values in m (rail) and rad.
NOMINAL_ARM_POSITIONS = {
    "rail": 0.0,
    "joint_1": 0.0,
    "joint_2": 1.378,
    "joint_3": -1.81,
    "joint_4": 0.0,
    "joint_5": 0.432,
    "joint_6": 0.0,
}

# The §7 validation posture (Fig. 7): the arm reaches out towards +y with the tool
# pointing straight down (joint_2 + joint_3 + joint_5 = 0), so that the gripper, which
# carries the IMS target, is the robot point nearest a mannequin approaching from +y.
# At rail = 0 the TCP is at about (0, 1.26, 0.95), the forearm point at y = 1.11 and the
# elbow point at y = 0.87. The validation scenarios ssm_diagram/scenarios/nist_*.yaml, which
# ssm-validate runs, spell it out (interface.nominal_arm_positions); the other scenarios keep
# NOMINAL_ARM_POSITIONS.
VALIDATION_ARM_POSITIONS = {
    "rail": 0.0,
    "joint_1": 0.0,
    "joint_2": 1.0,
    "joint_3": -0.5,
    "joint_4": 0.0,
    "joint_5": -0.5,
    "joint_6": 0.0,
}

# The four points of the coarse robot model (§4), in the order of
# systems.formats.ROBOT_CIRCLE_NAMES. "tool" and "carriage" are bodies;
# "forearm_point" and "elbow_point" are fixed frames.
ROBOT_FRAMES = {
    "tcp": "tool",
    "forearm": "forearm_point",
    "elbow": "elbow_point",
    "base": "carriage",
}

# --- Workcell -----------------------------------------------------------------


class MountPose(NamedTuple):
    """A scanner's laser centre in R and its heading (yaw of its x axis), rad."""

    x: float
    y: float
    z: float
    yaw: float


# The frames of workcell.sdf at the scanners' laser centres: scanner A at the -x column
# facing +x, scanner B at the +x column facing -x, 5.0 m apart, at different heights so that
# the two lasers do not interfere (§3).
SCANNER_MOUNT_FRAMES = ("scanner_a_mount", "scanner_b_mount")


@functools.cache
def scanner_mounts() -> dict[str, MountPose]:
    """Frame name -> laser centre and heading in R of each of SCANNER_MOUNT_FRAMES, read from
    workcell.sdf welded at R = W (as nist_cell.dmd.yaml welds it)."""
    plant = MultibodyPlant(time_step=0.0)
    (workcell,) = make_parser(plant).AddModels(url=WORKCELL_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(WORKCELL_ROOT_LINK, workcell))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    mounts = {}
    for name in SCANNER_MOUNT_FRAMES:
        X_WS = plant.GetFrameByName(name, workcell).CalcPoseInWorld(context)
        x_axis = X_WS.rotation().matrix()[:, 0]
        mounts[name] = MountPose(*map(float, X_WS.translation()), math.atan2(x_axis[1], x_axis[0]))
    return mounts


__all__ = [
    "CELL_DIRECTIVES",
    "JOINT_NAMES",
    "NOMINAL_ARM_POSITIONS",
    "PACKAGE_DIR",
    "PACKAGE_NAME",
    "PACKAGE_XML",
    "ROBOT_FRAMES",
    "ROBOT_MODEL_NAME",
    "ROBOT_ROOT_LINK",
    "ROBOT_URL",
    "SCANNER_MOUNT_FRAMES",
    "VALIDATION_ARM_POSITIONS",
    "WORKCELL_MODEL_NAME",
    "WORKCELL_ROOT_LINK",
    "WORKCELL_URL",
    "MountPose",
    "add_ssm_models",
    "make_parser",
    "nist_cell_directives",
    "package_map_declarations_allowed",
    "scanner_mounts",
]
