"""Tests of the ssm_models package: robot_models/{testbed_robot.urdf, workcell.sdf}.

Everything here loads through a Parser whose package map holds ssm_models and
nothing else, so a test that passes cannot have fetched drake_models.
"""

import math
import os
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
import pytest

import robot_models as rm
from ssm_diagram.models import cell_solids
from systems.world.cell_obstacles import missed, sections

SCAN_PLANE_CLEARANCE = 0.6  # m; no robot geometry may come lower in normal operation


def _make_parser(plant: MultibodyPlant, scene_graph=None) -> Parser:
    """A strict Parser (warnings are errors) that knows ssm_models and no other package.

    Strictness matters: Drake replaces an invalid inertia by a default one with
    only a warning.
    """
    parser = rm.make_parser(plant, scene_graph)
    parser.SetStrictParsing()
    parser.package_map().Remove("drake")
    return parser


class _Station:
    """A finalized plant + scene graph with the robot (and maybe the workcell)."""

    def __init__(self, *, with_workcell: bool, time_step: float = 0.0):
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
        self.parser = _make_parser(self.plant)
        (self.robot,) = self.parser.AddModels(url=rm.ROBOT_URL)
        self.plant.WeldFrames(
            self.plant.world_frame(), self.plant.GetFrameByName(rm.ROBOT_ROOT_LINK, self.robot)
        )
        self.workcell = None
        if with_workcell:
            (self.workcell,) = self.parser.AddModels(url=rm.WORKCELL_URL)
            self.plant.WeldFrames(
                self.plant.world_frame(),
                self.plant.GetFrameByName(rm.WORKCELL_ROOT_LINK, self.workcell),
            )
        self.plant.Finalize()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self.inspector = self.scene_graph.model_inspector()

    def set_arm(self, **overrides: float) -> None:
        positions = dict(rm.NOMINAL_ARM_POSITIONS, **overrides)
        self.plant.SetPositions(
            self.plant_context, self.robot, [positions[name] for name in rm.JOINT_NAMES]
        )

    def frame_position(self, frame_name: str) -> np.ndarray:
        frame = self.plant.GetFrameByName(frame_name, self.robot)
        return frame.CalcPoseInWorld(self.plant_context).translation()

    def collision_geometries(self, model_instance):
        """Yields (body, geometry_id, X_WG) for every collision geometry of a model."""
        for body_index in self.plant.GetBodyIndices(model_instance):
            body = self.plant.get_body(body_index)
            X_WB = self.plant.EvalBodyPoseInWorld(self.plant_context, body)
            for geometry_id in self.plant.GetCollisionGeometriesForBody(body):
                yield body, geometry_id, X_WB @ self.inspector.GetPoseInFrame(geometry_id)

    def query_object(self):
        return self.scene_graph.get_query_output_port().Eval(
            self.scene_graph.GetMyContextFromRoot(self.context)
        )


def _z_extent(shape, X_WG: RigidTransform) -> tuple[float, float]:
    """The world height range (z_min, z_max) a primitive shape occupies."""
    center = X_WG.translation()
    R = X_WG.rotation().matrix()
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        reach = float(np.abs(R[2, :]) @ half)
    elif isinstance(shape, Cylinder):
        axis_z = abs(R[2, 2])
        reach = axis_z * shape.length() / 2 + shape.radius() * math.sqrt(max(0.0, 1 - axis_z**2))
    elif isinstance(shape, Sphere):
        reach = shape.radius()
    else:
        raise TypeError(f"non-primitive collision shape {shape}")
    return float(center[2] - reach), float(center[2] + reach)


@pytest.fixture(scope="module")
def robot_only():
    return _Station(with_workcell=False)


@pytest.fixture(scope="module")
def station():
    return _Station(with_workcell=True)


# --- Package ------------------------------------------------------------------


def test_models_load_with_only_ssm_models_package(station):
    assert station.parser.package_map().GetPackageNames() == [rm.PACKAGE_NAME]
    assert Path(station.parser.package_map().GetPath(rm.PACKAGE_NAME)) == rm.PACKAGE_DIR
    assert station.plant.GetModelInstanceName(station.robot) == rm.ROBOT_MODEL_NAME
    assert station.plant.GetModelInstanceName(station.workcell) == rm.WORKCELL_MODEL_NAME
    for name in ("testbed_robot.urdf", "workcell.sdf"):
        text = (rm.PACKAGE_DIR / name).read_text()
        assert "drake_models" not in text
        assert "package://" not in text  # primitives only: no meshes to resolve


def test_add_ssm_models_is_idempotent():
    plant = MultibodyPlant(0.0)
    parser = rm.make_parser(plant)
    rm.add_ssm_models(parser)
    rm.add_ssm_models(parser)
    assert Path(parser.package_map().GetPath(rm.PACKAGE_NAME)) == rm.PACKAGE_DIR


@pytest.mark.parametrize("policy", ["meshcat", "none", "lcm:meshcat", None])
def test_make_parser_works_under_any_network_policy_and_restores_it(monkeypatch, policy):
    if policy is None:
        monkeypatch.delenv("DRAKE_ALLOW_NETWORK", raising=False)
    else:
        monkeypatch.setenv("DRAKE_ALLOW_NETWORK", policy)
    plant = MultibodyPlant(0.0)  # the Parser does not keep its plant alive
    parser = rm.make_parser(plant)
    assert os.environ.get("DRAKE_ALLOW_NETWORK") == policy
    names = parser.package_map().GetPackageNames()
    assert rm.PACKAGE_NAME in names
    assert "drake_models" not in names
    parser.AddModels(url=rm.ROBOT_URL)


def test_a_drake_models_reference_fails_fast():
    plant = MultibodyPlant(0.0)
    parser = rm.make_parser(plant)
    with pytest.raises(RuntimeError, match="unknown package 'drake_models'"):
        parser.AddModels(
            url="package://drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf"
        )


# --- Robot structure ----------------------------------------------------------


def test_robot_has_seven_actuated_axes(robot_only):
    plant = robot_only.plant
    assert plant.num_positions(robot_only.robot) == 7
    assert plant.num_velocities(robot_only.robot) == 7
    assert plant.num_actuators(robot_only.robot) == 7
    actuated = {
        plant.get_joint_actuator(index).joint().name()
        for index in plant.GetJointActuatorIndices(robot_only.robot)
    }
    assert actuated == set(rm.JOINT_NAMES)
    starts = [
        plant.GetJointByName(name, robot_only.robot).position_start() for name in rm.JOINT_NAMES
    ]
    assert starts == sorted(starts), "positions must be ordered rail, joint_1, ..., joint_6"


def test_rail_is_prismatic_with_at_least_4_m_of_travel_at_2_m_per_s(robot_only):
    rail = robot_only.plant.GetJointByName("rail", robot_only.robot)
    assert isinstance(rail, PrismaticJoint)
    np.testing.assert_allclose(rail.translation_axis(), [1, 0, 0])
    assert rail.parent_body().name() == "rail_base"
    assert rail.child_body().name() == "carriage"
    assert rail.position_upper_limits()[0] - rail.position_lower_limits()[0] >= 4.0
    assert rail.velocity_upper_limits()[0] == pytest.approx(2.0)
    assert rail.velocity_lower_limits()[0] == pytest.approx(-2.0)


def test_arm_joint_axes_follow_the_industrial_layout(robot_only):
    expected = {
        "joint_1": [0, 0, -1],  # turret about the (downward) vertical
        "joint_2": [1, 0, 0],  # shoulder
        "joint_3": [1, 0, 0],  # elbow
        "joint_4": [0, 0, -1],  # forearm roll (along the forearm at q = 0)
        "joint_5": [1, 0, 0],  # wrist pitch
        "joint_6": [0, 0, -1],  # tool roll
    }
    for name, axis in expected.items():
        joint = robot_only.plant.GetJointByName(name, robot_only.robot)
        assert isinstance(joint, RevoluteJoint), name
        np.testing.assert_allclose(joint.revolute_axis(), axis, err_msg=name)
    chain = ["carriage", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6"]
    for parent, child, name in zip(chain, chain[1:], rm.JOINT_NAMES[1:], strict=False):
        joint = robot_only.plant.GetJointByName(name, robot_only.robot)
        assert (joint.parent_body().name(), joint.child_body().name()) == (parent, child)


def test_every_joint_has_finite_limits_and_every_actuator_an_effort_limit(robot_only):
    plant = robot_only.plant
    for name in rm.JOINT_NAMES:
        joint = plant.GetJointByName(name, robot_only.robot)
        lower, upper = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        assert np.isfinite([lower, upper]).all() and lower < upper, name
        v_lower, v_upper = joint.velocity_lower_limits()[0], joint.velocity_upper_limits()[0]
        assert np.isfinite([v_lower, v_upper]).all() and v_lower < 0 < v_upper, name
        if name != "rail":
            assert 1.5 <= v_upper <= 5.0, f"{name}: {v_upper} rad/s is not an industrial speed"
        assert lower <= rm.NOMINAL_ARM_POSITIONS[name] <= upper, name
    for index in plant.GetJointActuatorIndices(robot_only.robot):
        effort = plant.get_joint_actuator(index).effort_limit()
        assert np.isfinite(effort) and effort > 0


def test_bodies_have_positive_mass_and_physically_valid_inertia(robot_only):
    plant = robot_only.plant
    total = 0.0
    for body_index in plant.GetBodyIndices(robot_only.robot):
        body = plant.get_body(body_index)
        inertia = body.default_spatial_inertia()
        assert body.default_mass() > 0, body.name()
        assert inertia.IsPhysicallyValid(), body.name()
        # Positive-definite and obeying the triangle inequality, about the COM too.
        assert inertia.CalcRotationalInertia().CouldBePhysicallyValid(), body.name()
        about_com = inertia.Shift(inertia.get_com()).CalcRotationalInertia()
        assert about_com.CouldBePhysicallyValid(), body.name()
        eigenvalues = np.linalg.eigvalsh(inertia.CalcRotationalInertia().CopyToFullMatrix3())
        assert eigenvalues.min() > 0, body.name()
        total += body.default_mass()
    assert 200 < total < 1500  # a big industrial arm on a carriage


def test_robot_frames_exist(robot_only):
    for frame_name in rm.ROBOT_FRAMES.values():
        assert robot_only.plant.HasFrameNamed(frame_name, robot_only.robot), frame_name


# --- Robot posture ------------------------------------------------------------


def test_nominal_tcp_reaches_out_in_plus_y_well_above_the_scan_plane(robot_only):
    robot_only.set_arm()
    tcp = robot_only.frame_position(rm.ROBOT_FRAMES["tcp"])
    assert tcp[2] > SCAN_PLANE_CLEARANCE
    assert 1.0 <= tcp[2] <= 1.4
    assert 0.4 <= tcp[1] <= 0.9
    assert tcp[0] == pytest.approx(0.0, abs=1e-9)
    X_WT = robot_only.plant.GetFrameByName("tool", robot_only.robot).CalcPoseInWorld(
        robot_only.plant_context
    )
    # The tool (and its calibration tube) points straight down.
    np.testing.assert_allclose(X_WT.rotation().matrix()[:, 2], [0, 0, -1], atol=1e-3)


def test_nominal_points_have_distinct_xy(robot_only):
    robot_only.set_arm()
    xy = {key: robot_only.frame_position(name)[:2] for key, name in rm.ROBOT_FRAMES.items()}
    for a in ("elbow", "forearm"):
        for b in ("base", "tcp"):
            assert np.linalg.norm(xy[a] - xy[b]) > 0.1, (a, b)
    assert np.linalg.norm(xy["elbow"] - xy["forearm"]) > 0.1


def test_base_point_follows_the_rail(robot_only):
    robot_only.set_arm(rail=1.5)
    np.testing.assert_allclose(robot_only.frame_position(rm.ROBOT_FRAMES["base"])[:2], [1.5, 0])
    np.testing.assert_allclose(robot_only.frame_position(rm.ROBOT_FRAMES["tcp"])[0], 1.5)


@pytest.mark.parametrize("rail", [-2.1, 0.0, 2.1])
@pytest.mark.parametrize("joint_1", [0.0, 1.0, -2.0])
def test_nominal_arm_collision_geometry_stays_above_0_6_m(robot_only, rail, joint_1):
    robot_only.set_arm(rail=rail, joint_1=joint_1)
    lowest = min(
        _z_extent(robot_only.inspector.GetShape(geometry_id), X_WG)[0]
        for _, geometry_id, X_WG in robot_only.collision_geometries(robot_only.robot)
    )
    assert lowest > SCAN_PLANE_CLEARANCE


def test_hanging_arm_can_lower_the_calibration_tube_into_the_scan_plane(robot_only):
    # §3: the tube in the gripper is lowered until it crosses the laser plane.
    robot_only.set_arm(**{name: 0.0 for name in rm.JOINT_NAMES})
    tool = robot_only.plant.GetBodyByName("tool", robot_only.robot)
    (tube,) = [
        geometry_id
        for body, geometry_id, _ in robot_only.collision_geometries(robot_only.robot)
        if body.index() == tool.index()
        and "calibration_tube" in robot_only.inspector.GetName(geometry_id)
    ]
    X_WG = tool.EvalPoseInWorld(robot_only.plant_context) @ robot_only.inspector.GetPoseInFrame(
        tube
    )
    z_min, z_max = _z_extent(robot_only.inspector.GetShape(tube), X_WG)
    heights = [mount.z for mount in rm.scanner_mounts().values()]
    assert z_min < min(heights) and z_max > max(heights)
    assert robot_only.inspector.GetShape(tube).radius() == pytest.approx(0.05)


@pytest.mark.parametrize("rail", [-2.1, -1.0, 0.0, 1.0, 2.1])
def test_robot_does_not_touch_the_workcell_along_the_rail(station, rail):
    station.set_arm(rail=rail)
    pairs = station.query_object().ComputePointPairPenetration()
    names = [(station.inspector.GetName(p.id_A), station.inspector.GetName(p.id_B)) for p in pairs]
    assert names == []


# --- Workcell -----------------------------------------------------------------


def test_workcell_is_all_welded_with_a_floor_at_z_0(station):
    plant = station.plant
    assert plant.num_positions(station.workcell) == 0
    assert plant.num_velocities(station.workcell) == 0
    floors = [
        (geometry_id, X_WG)
        for _, geometry_id, X_WG in station.collision_geometries(station.workcell)
        if station.inspector.GetName(geometry_id).endswith("::floor")
    ]
    assert len(floors) == 1
    geometry_id, X_WG = floors[0]
    _, top = _z_extent(station.inspector.GetShape(geometry_id), X_WG)
    assert top == pytest.approx(0.0, abs=1e-12)
    for body_index in plant.GetBodyIndices(station.workcell):
        assert plant.get_body(body_index).default_spatial_inertia().IsPhysicallyValid()


def test_workcell_layout(station):
    def box_center(name):
        for _, geometry_id, X_WG in station.collision_geometries(station.workcell):
            if station.inspector.GetName(geometry_id) == f"{rm.WORKCELL_MODEL_NAME}::{name}":
                return X_WG.translation(), station.inspector.GetShape(geometry_id)
        raise AssertionError(name)

    for name, x in (("column_a", -2.5), ("column_b", 2.5)):
        center, box = box_center(name)
        np.testing.assert_allclose(center[:2], [x, 0.0])
        assert box.height() >= 3.0
    center, beam = box_center("rail_beam")
    assert center[2] == pytest.approx(3.0)
    assert beam.width() >= 4.0
    center, belt = box_center("conveyor_belt")
    assert center[1] == pytest.approx(-1.6)
    assert center[0] - belt.width() / 2 == pytest.approx(-1.5)
    assert center[0] + belt.width() / 2 == pytest.approx(1.5)


def _scan_plane_sections():
    """{name: (K, 2) polygon} of the cell's solids at each scanner's height."""
    solids = cell_solids()
    return {
        name: {n.removeprefix(f"{rm.WORKCELL_MODEL_NAME}::"): p for n, p in sections(solids, m.z)}
        for name, m in rm.scanner_mounts().items()
    }


def test_the_scan_planes_cut_the_columns_and_the_conveyor_legs_and_nothing_else():
    """What the simulated scanners see is read from the workcell's collision geometry."""
    for name, cut in _scan_plane_sections().items():
        assert set(cut) == {"column_a", "column_b"} | {f"conveyor_leg_{k}" for k in range(1, 5)}
        for obstacle, vertices in cut.items():
            edges = np.roll(vertices, -1, axis=0) - vertices
            turns = (
                edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
                - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
            )
            assert (turns > 0).all(), f"{name}: {obstacle} is not strictly convex and CCW"
        for column, x in (("column_a", -2.5), ("column_b", 2.5)):
            lo, hi = cut[column].min(axis=0), cut[column].max(axis=0)
            np.testing.assert_allclose([*lo, *hi], [x - 0.15, -0.15, x + 0.15, 0.15], atol=1e-12)
    heights = [m.z for m in rm.scanner_mounts().values()]
    unseen = {
        s.name.removeprefix(f"{rm.WORKCELL_MODEL_NAME}::") for s in missed(cell_solids(), heights)
    }
    assert unseen == {"floor", "rail_beam", "conveyor_belt"}


def test_scanner_mounts_match_the_sdf_frames(station):
    assert set(rm.scanner_mounts()) == set(rm.SCANNER_MOUNT_FRAMES)
    for name, mount in rm.scanner_mounts().items():
        X_WS = station.plant.GetFrameByName(name, station.workcell).CalcPoseInWorld(
            station.plant_context
        )
        np.testing.assert_allclose(X_WS.translation(), [mount.x, mount.y, mount.z], atol=1e-12)
        R = X_WS.rotation().matrix()
        np.testing.assert_allclose(
            R[:, 0], [math.cos(mount.yaw), math.sin(mount.yaw), 0], atol=1e-12, err_msg=name
        )
        np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-12, err_msg=name)


def test_scanners_face_each_other_5_m_apart_at_offset_heights():
    a, b = rm.scanner_mounts()["scanner_a_mount"], rm.scanner_mounts()["scanner_b_mount"]
    assert 4.8 <= math.hypot(b.x - a.x, b.y - a.y) <= 5.2
    for mount in (a, b):
        assert 0.35 <= mount.z <= 0.45  # about 0.4 m above the floor (§3)
    assert 0.02 <= abs(a.z - b.z) <= 0.1
    assert a.x < -2.0 and math.cos(a.yaw) == pytest.approx(1.0)  # -x column, looking +x
    assert b.x > 2.0 and math.cos(b.yaw) == pytest.approx(-1.0)  # +x column, looking -x


def test_no_obstacle_contains_a_scanner_or_blocks_the_line_between_them():
    a, b = rm.scanner_mounts()["scanner_a_mount"], rm.scanner_mounts()["scanner_b_mount"]
    samples = np.linspace([a.x, a.y], [b.x, b.y], 501)
    cut = _scan_plane_sections()
    for obstacle, vertices in {**cut["scanner_a_mount"], **cut["scanner_b_mount"]}.items():
        edges = np.roll(vertices, -1, axis=0) - vertices
        # A point is inside a CCW convex polygon iff it is left of every edge.
        rel = samples[:, None, :] - vertices[None, :, :]
        cross = edges[None, :, 0] * rel[:, :, 1] - edges[None, :, 1] * rel[:, :, 0]
        assert not (cross > 0).all(axis=1).any(), obstacle


# --- Dynamics -----------------------------------------------------------------


def test_zero_actuation_discrete_simulation_is_stable():
    station = _Station(with_workcell=False, time_step=1e-3)
    station.set_arm()
    station.plant.get_actuation_input_port(station.robot).FixValue(
        station.plant_context, np.zeros(7)
    )
    simulator = Simulator(station.diagram, station.context)
    simulator.AdvanceTo(0.2)
    state = station.plant.GetPositionsAndVelocities(station.plant_context, station.robot)
    assert np.isfinite(state).all()
    assert np.abs(state[7:]).max() < 50.0
    # The arm sags under gravity, but the rail (horizontal, damped) barely moves.
    assert abs(state[0]) < 0.05
    assert not np.allclose(state[:7], [rm.NOMINAL_ARM_POSITIONS[n] for n in rm.JOINT_NAMES])
