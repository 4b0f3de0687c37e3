"""Loading the testbed models into plants."""

from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

import robot_models


def add_robot(plant: MultibodyPlant, url: str = robot_models.ROBOT_URL):
    """Adds the testbed robot, welded to the world at R = W. Returns its model instance."""
    (robot,) = robot_models.make_parser(plant).AddModels(url=url)
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName(robot_models.ROBOT_ROOT_LINK, robot),
        RigidTransform(),
    )
    return robot


def add_workcell(plant: MultibodyPlant, url: str = robot_models.WORKCELL_URL):
    """Adds the static workcell, welded to the world. Returns its model instance."""
    (workcell,) = robot_models.make_parser(plant).AddModels(url=url)
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName(robot_models.WORKCELL_ROOT_LINK, workcell),
        RigidTransform(),
    )
    return workcell


def make_robot_plant(url: str = robot_models.ROBOT_URL) -> MultibodyPlant:
    """A finalized continuous plant holding only the robot (for kinematics and control)."""
    plant = MultibodyPlant(time_step=0.0)
    add_robot(plant, url)
    plant.Finalize()
    return plant
