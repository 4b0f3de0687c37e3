"""Loading the testbed models into plants."""

from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

import robot_models


def add_robot(plant: MultibodyPlant, parser=None):
    """Adds the testbed robot, welded to the world at R = W. Returns its model instance."""
    parser = parser or robot_models.make_parser(plant)
    (robot,) = parser.AddModels(url=robot_models.ROBOT_URL)
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName(robot_models.ROBOT_ROOT_LINK, robot), RigidTransform())
    return robot


def add_workcell(plant: MultibodyPlant, parser=None):
    """Adds the static workcell, welded to the world. Returns its model instance."""
    parser = parser or robot_models.make_parser(plant)
    (workcell,) = parser.AddModels(url=robot_models.WORKCELL_URL)
    plant.WeldFrames(plant.world_frame(),
                     plant.GetFrameByName(robot_models.WORKCELL_ROOT_LINK, workcell),
                     RigidTransform())
    return workcell


def make_robot_plant() -> MultibodyPlant:
    """A finalized continuous plant holding only the robot (for kinematics and control)."""
    plant = MultibodyPlant(time_step=0.0)
    add_robot(plant)
    plant.Finalize()
    return plant
