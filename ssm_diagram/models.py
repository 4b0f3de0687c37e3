"""The scenario's cell loaded into plants: its model directives processed with Drake's parser,
the robot's own plant for kinematics and control, the check that the robot model has what the
testbed drives, and the cell's static solids as the simulated scanners see them.

A cell is its model directives (pydrake ``ModelDirective``: add_model, add_weld, add_frame,
...) and the package.xml files their ``package://`` URLs need; the shipped NIST cell is
robot_models/nist_cell.dmd.yaml. The directives are processed once per distinct cell and
process (``cell_plant``); everything that reads the cell's geometry reads it from there.
"""

import dataclasses as dc
import typing

from pydrake.common.yaml import yaml_dump_typed
from pydrake.multibody.parsing import ModelDirective, ModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder

from hardware.command_line import BuildError
import robot_models
from systems.formats import NUM_ROBOT_JOINTS
from systems.world.cell_obstacles import Solid, static_solids


@dc.dataclass
class CellModels:
    """The models of a cell: its directives and the extra packages they name."""

    directives: list[ModelDirective] = dc.field(default_factory=robot_models.nist_cell_directives)
    package_xml: list[str] = dc.field(default_factory=list)


def scenario_models(scenario) -> CellModels:
    """The models of a scenario's cell (its ``directives`` and ``package_xml``)."""
    return CellModels(list(scenario.directives), list(scenario.package_xml))


def make_cell_parser(plant: MultibodyPlant, package_xml=()):
    """A parser (robot_models.make_parser: ssm_models, no drake_models) that also knows the
    packages of `package_xml`."""
    parser = robot_models.make_parser(plant)
    for path in package_xml:
        parser.package_map().AddPackageXml(path)
    return parser


def add_cell(plant: MultibodyPlant, models: CellModels) -> None:
    """Adds the cell's models to `plant` by processing its directives. Raises BuildError with
    Drake's reason when a directive cannot be processed."""
    parser = make_cell_parser(plant, models.package_xml)
    try:
        ProcessModelDirectives(ModelDirectives(directives=list(models.directives)), plant, parser)
    except RuntimeError as error:
        reason = " ".join(str(error).split())
        raise BuildError(f"scenario.directives: {reason}") from None


def check_robot_model(plant: MultibodyPlant, robot: ModelInstanceIndex, where: str) -> None:
    """Raises BuildError listing, at once, everything the robot model lacks that the testbed
    drives: its root link, the frames of the monitored points and the joints."""
    problems = []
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
        raise BuildError(f"{where} lacks " + "; ".join(problems))


def _robot_directive(models: CellModels, robot: str):
    for directive in models.directives:
        if directive.add_model is not None and directive.add_model.name == robot:
            return directive.add_model
    names = [d.add_model.name for d in models.directives if d.add_model is not None]
    raise BuildError(
        f"scenario.robot.model must name a model the directives add (one of {names}), not {robot!r}"
    )


def robot_instance(plant: MultibodyPlant, models: CellModels, robot: str) -> ModelInstanceIndex:
    """The robot's model instance in a plant holding the cell, after check_robot_model."""
    add_model = _robot_directive(models, robot)
    instance = plant.GetModelInstanceByName(robot)
    check_robot_model(plant, instance, f"scenario.robot.model: robot model {add_model.file}")
    return instance


class CellPlant(typing.NamedTuple):
    """A finalized plant (with its SceneGraph) holding the whole cell, at its default context."""

    builder: DiagramBuilder  # owns the plant and the SceneGraph
    plant: MultibodyPlant
    scene_graph: object
    context: object


_CELLS: dict[str, CellPlant] = {}
_SOLIDS: dict[str, tuple[Solid, ...]] = {}


def cell_plant(models: CellModels) -> CellPlant:
    """The cell's plant, processed once per distinct cell in this process."""
    key = yaml_dump_typed(models)
    if key not in _CELLS:
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        add_cell(plant, models)
        plant.Finalize()
        _CELLS[key] = CellPlant(builder, plant, scene_graph, plant.CreateDefaultContext())
    return _CELLS[key]


def make_robot_plant(
    models: CellModels | None = None, robot: str = robot_models.ROBOT_MODEL_NAME
) -> MultibodyPlant:
    """A finalized continuous plant holding only the robot (for kinematics and control),
    welded to the world where the cell welds it. models: the cell's (None: the NIST cell's);
    robot: the name its directives give the robot model."""
    models = CellModels() if models is None else models
    add_model = _robot_directive(models, robot)
    welds = [
        d.add_weld
        for d in models.directives
        if d.add_weld is not None and d.add_weld.child.startswith(f"{robot}::")
    ]
    if len(welds) != 1:
        raise BuildError(
            f"scenario.directives must weld the robot model {robot!r} to the cell by one "
            f"add_weld, not {len(welds)}"
        )
    cell = cell_plant(models)
    child = welds[0].child.split("::", 1)[1]
    welded = cell.plant.GetFrameByName(child, cell.plant.GetModelInstanceByName(robot))
    X_WC = welded.CalcPoseInWorld(cell.context)
    plant = MultibodyPlant(time_step=0.0)
    parser = make_cell_parser(plant, models.package_xml)
    ProcessModelDirectives(
        ModelDirectives(directives=[ModelDirective(add_model=add_model)]), plant, parser
    )
    instance = robot_instance(plant, models, robot)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(child, instance), X_WC)
    plant.Finalize()
    return plant


def cell_solids(models: CellModels | None = None) -> tuple[Solid, ...]:
    """The cell's static solids (systems.world.cell_obstacles): every collision geometry of the
    bodies welded to the world, in W = R. Raises BuildError for geometry no scan plane can
    cut."""
    models = CellModels() if models is None else models
    key = yaml_dump_typed(models)
    if key not in _SOLIDS:
        cell = cell_plant(models)
        try:
            solids = static_solids(cell.plant, cell.scene_graph.model_inspector(), cell.context)
        except ValueError as error:
            raise BuildError(f"scenario.directives: {error}") from None
        _SOLIDS[key] = tuple(solids)
    return _SOLIDS[key]
