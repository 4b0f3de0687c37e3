"""Loading the testbed models into plants, checking that a robot model has what the testbed
drives, and the cell's static solids as the simulated scanners see them."""

import functools

from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from hardware.command_line import BuildError
import robot_models
from systems.formats import NUM_ROBOT_JOINTS
from systems.world.cell_obstacles import Solid, static_solids


def check_robot_model(plant: MultibodyPlant, robot, url: str) -> None:
    """Raises BuildError listing, at once, everything the robot model at url lacks: its model
    name, root link, the frames of the monitored points and the joints."""
    problems = []
    name = plant.GetModelInstanceName(robot)
    if name != robot_models.ROBOT_MODEL_NAME:
        problems.append(f"model name {robot_models.ROBOT_MODEL_NAME!r} (it is {name!r})")
    frames = [robot_models.ROBOT_ROOT_LINK, *robot_models.ROBOT_FRAMES.values()]
    problems += [f"frame {f!r}" for f in frames if not plant.HasFrameNamed(f, robot)]
    problems += [
        f"joint {j!r}" for j in robot_models.JOINT_NAMES if not plant.HasJointNamed(j, robot)
    ]
    moving = [plant.get_joint(j) for j in plant.GetJointIndices(robot)]
    count = sum(1 for joint in moving if joint.num_positions() > 0)
    if count != NUM_ROBOT_JOINTS:
        problems.append(f"{NUM_ROBOT_JOINTS} moving joints (it has {count})")
    if problems:
        raise BuildError(
            f"scenario.robot.model_url: robot model {url} lacks " + "; ".join(problems)
        )


def add_robot(plant: MultibodyPlant, url: str = robot_models.ROBOT_URL):
    """Adds the testbed robot, welded to the world at R = W, after check_robot_model. Returns
    its model instance."""
    (robot,) = robot_models.make_parser(plant).AddModels(url=url)
    check_robot_model(plant, robot, url)
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName(robot_models.ROBOT_ROOT_LINK, robot),
        RigidTransform(),
    )
    return robot


def add_workcell(plant: MultibodyPlant, url: str = robot_models.WORKCELL_URL):
    """Adds the static workcell, welded to the world. Returns its model instance."""
    (workcell,) = robot_models.make_parser(plant).AddModels(url=url)
    if not plant.HasFrameNamed(robot_models.WORKCELL_ROOT_LINK, workcell):
        raise BuildError(
            f"scenario.workcell_url: workcell model {url} lacks frame "
            f"{robot_models.WORKCELL_ROOT_LINK!r}"
        )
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


@functools.cache
def cell_solids(
    workcell_url: str = robot_models.WORKCELL_URL, robot_url: str = robot_models.ROBOT_URL
) -> tuple[Solid, ...]:
    """The cell's static solids (systems.world.cell_obstacles): every collision geometry of the
    bodies welded to the world once the workcell and the robot are loaded as the diagram loads
    them, in W = R. Raises BuildError for geometry no scan plane can cut."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    add_robot(plant, robot_url)
    add_workcell(plant, workcell_url)
    plant.Finalize()
    try:
        solids = static_solids(plant, scene_graph.model_inspector(), plant.CreateDefaultContext())
    except ValueError as error:
        raise BuildError(f"scenario.workcell_url: {error}") from None
    return tuple(solids)
