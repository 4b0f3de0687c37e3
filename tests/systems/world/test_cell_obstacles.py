"""Tests of the cell's solids and their sections by the scan planes
(systems.world.cross_section, systems.world.cell_obstacles).

Each shape's section is checked against the shape's own membership test on a grid in the plane:
every grid point inside the shape is inside the polygon (the scanners never see through a cell
object), and every corner of the polygon is within TOLERANCE of the shape (they never see it
much larger than it is; for the ellipsoid, whose distance has no closed form, within TOLERANCE
and a grid diagonal of a grid point inside it, in the plane).
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from pydrake.geometry import Box, Cylinder, HalfSpace
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder
import pytest
from scipy.spatial import cKDTree

from systems.world import cross_section as xs
from systems.world.cell_obstacles import (
    HOUSING_RADIUS,
    footprints,
    missed,
    scanner_polygons,
    sections,
    static_solids,
)
from systems.world.laser_scanner_params import LaserScannerParams

GRID = 1e-3  # m, the spacing of the membership grid
SLACK = 1e-9  # m, rounding allowed on the polygon's edges


def _pose(draw) -> np.ndarray:
    rpy = [draw(st.floats(-math.pi, math.pi)) for _ in range(3)]
    xyz = [draw(st.floats(-1.0, 1.0)), draw(st.floats(-1.0, 1.0)), draw(st.floats(0.2, 0.6))]
    return RigidTransform(RollPitchYaw(rpy), xyz).GetAsMatrix4()


def _local(X_WG: np.ndarray, points_W: np.ndarray) -> np.ndarray:
    return (points_W - X_WG[:3, 3]) @ X_WG[:3, :3]


def _inside(kind: str, dims, X_WG: np.ndarray, points_W: np.ndarray) -> np.ndarray:
    p = _local(X_WG, points_W)
    if kind == "box":
        return (np.abs(p) <= 0.5 * np.asarray(dims)).all(axis=1)
    if kind == "cylinder":
        radius, length = dims
        return (np.hypot(p[:, 0], p[:, 1]) <= radius) & (np.abs(p[:, 2]) <= 0.5 * length)
    if kind == "capsule":
        radius, length = dims
        z = np.clip(p[:, 2], -0.5 * length, 0.5 * length)
        return np.hypot(np.hypot(p[:, 0], p[:, 1]), p[:, 2] - z) <= radius
    if kind == "sphere":
        return np.linalg.norm(p, axis=1) <= dims[0]
    a, b, c = dims
    return (p[:, 0] / a) ** 2 + (p[:, 1] / b) ** 2 + (p[:, 2] / c) ** 2 <= 1.0


def _distance(kind: str, dims, X_WG: np.ndarray, points_W: np.ndarray) -> np.ndarray | None:
    """The distance (m) from each point to the shape; None for the ellipsoid (no closed form)."""
    p = _local(X_WG, points_W)
    if kind == "box":
        return np.linalg.norm(np.maximum(np.abs(p) - 0.5 * np.asarray(dims), 0.0), axis=1)
    if kind == "cylinder":
        radius, length = dims
        radial = np.maximum(np.hypot(p[:, 0], p[:, 1]) - radius, 0.0)
        return np.hypot(radial, np.maximum(np.abs(p[:, 2]) - 0.5 * length, 0.0))
    if kind == "capsule":
        radius, length = dims
        z = np.clip(p[:, 2], -0.5 * length, 0.5 * length)
        return np.maximum(np.hypot(np.hypot(p[:, 0], p[:, 1]), p[:, 2] - z) - radius, 0.0)
    if kind == "sphere":
        return np.maximum(np.linalg.norm(p, axis=1) - dims[0], 0.0)
    return None


def _pieces(kind: str, dims, X_WG: np.ndarray):
    return {
        "box": lambda: xs.box_pieces(X_WG, dims),
        "cylinder": lambda: xs.cylinder_pieces(X_WG, *dims),
        "capsule": lambda: xs.capsule_pieces(X_WG, *dims),
        "sphere": lambda: xs.sphere_pieces(X_WG, *dims),
        "ellipsoid": lambda: xs.ellipsoid_pieces(X_WG, *dims),
    }[kind]()


@st.composite
def shapes(draw):
    kind = draw(st.sampled_from(["box", "cylinder", "capsule", "sphere", "ellipsoid"]))
    size = st.floats(0.02, 0.4)
    count = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1, "ellipsoid": 3}[kind]
    return kind, tuple(draw(size) for _ in range(count)), _pose(draw), draw(st.floats(0.05, 0.95))


def _in_polygon(polygon: np.ndarray, points: np.ndarray) -> np.ndarray:
    edges = np.roll(polygon, -1, axis=0) - polygon
    rel = points[:, None, :] - polygon[None, :, :]
    cross = edges[None, :, 0] * rel[:, :, 1] - edges[None, :, 1] * rel[:, :, 0]
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    return (cross >= -SLACK * lengths[None, :]).all(axis=1)


@settings(max_examples=60, deadline=None)
@given(shapes())
def test_a_section_contains_the_shapes_section_and_stands_at_most_the_tolerance_outside(shape):
    kind, dims, X_WG, fraction = shape
    pieces = _pieces(kind, dims, X_WG)
    z_min, z_max = xs.z_range(pieces)
    height = z_min + fraction * (z_max - z_min)
    polygon = xs.section(pieces, height)
    lo, hi = xs.bounds(pieces)
    axes = [np.arange(lo[i] - 2 * GRID, hi[i] + 2 * GRID, GRID) for i in (0, 1)]
    u, v = np.meshgrid(*axes)
    plane = np.column_stack((u.ravel(), v.ravel(), np.full(u.size, height)))
    inside = plane[_inside(kind, dims, X_WG, plane)][:, :2]
    if polygon is None:
        # Only a sliver, thinner than the grid, may be missed.
        assert len(inside) <= 2
        return
    assert xs.polygon_area(polygon) > 0.0  # counter-clockwise
    assert _in_polygon(polygon, inside).all(), kind
    corners = np.column_stack((polygon, np.full(len(polygon), height)))
    distance = _distance(kind, dims, X_WG, corners)
    if distance is not None:
        assert distance.max() <= xs.TOLERANCE + 1e-9, kind
    elif len(inside):
        # The ellipsoid's section is an exact ellipse: its tangent polygon stands at most
        # TOLERANCE outside it within the plane.
        gap, _ = cKDTree(inside).query(polygon)
        assert gap.max() <= xs.TOLERANCE + GRID * math.sqrt(2), kind


def test_an_upright_box_is_cut_exactly_and_a_plane_beside_it_misses():
    X_WG = RigidTransform([1.0, -2.0, 0.5]).GetAsMatrix4()
    pieces = xs.box_pieces(X_WG, (0.4, 0.2, 1.0))
    polygon = xs.section(pieces, 0.4)
    expected = {(0.8, -2.1), (1.2, -2.1), (1.2, -1.9), (0.8, -1.9)}
    assert {tuple(np.round(p, 12)) for p in polygon} == expected
    assert xs.section(pieces, 1.0 + 1e-6) is None  # above its top
    assert {tuple(np.round(p, 12)) for p in xs.section(pieces, 1.0)} == expected  # its top face


def test_an_upright_cylinders_section_is_a_tangent_polygon_within_a_millimetre():
    radius = 0.3
    X_WG = RigidTransform([0.5, 0.5, 1.0]).GetAsMatrix4()
    polygon = xs.section(xs.cylinder_pieces(X_WG, radius, 2.0), 0.4)
    distance = np.hypot(*(polygon - [0.5, 0.5]).T)
    assert distance.min() >= radius  # its corners are outside the circle
    assert distance.max() <= radius + xs.TOLERANCE
    edges = np.roll(polygon, -1, axis=0) - polygon
    midpoints = polygon + 0.5 * edges
    np.testing.assert_allclose(np.hypot(*(midpoints - [0.5, 0.5]).T), radius, atol=1e-12)


def test_a_sphere_is_cut_in_the_circle_of_its_height():
    polygon = xs.section(xs.sphere_pieces(RigidTransform([0, 0, 0.5]).GetAsMatrix4(), 0.5), 0.2)
    rho = math.sqrt(0.5**2 - 0.3**2)
    distance = np.hypot(*polygon.T)
    assert rho <= distance.min() and distance.max() <= rho + xs.TOLERANCE


# --- Solids from a plant ------------------------------------------------------------------------


def _plant_with(shapes_by_name, half_space: bool = False):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    body = plant.AddRigidBody("fixture", SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform([0.0, 2.0, 0.0]))
    for name, (shape, X_BG) in shapes_by_name.items():
        plant.RegisterCollisionGeometry(body, X_BG, shape, name, CoulombFriction(0.5, 0.5))
    if half_space:
        plant.RegisterCollisionGeometry(
            plant.world_body(), RigidTransform(), HalfSpace(), "ground", CoulombFriction(0.5, 0.5)
        )
    plant.Finalize()
    return plant, scene_graph


def test_static_solids_are_posed_in_the_world_and_sorted_by_name():
    plant, scene_graph = _plant_with(
        {
            "pillar": (Cylinder(0.1, 2.0), RigidTransform([1.0, 0.0, 1.0])),
            "shelf": (Box(0.5, 0.5, 0.02), RigidTransform([-1.0, 0.0, 1.5])),
        }
    )
    solids = static_solids(plant, scene_graph.model_inspector(), plant.CreateDefaultContext())
    assert [s.name.split("::")[-1] for s in solids] == ["pillar", "shelf"]
    pillar, shelf = solids
    assert (pillar.z_min, pillar.z_max) == pytest.approx((0.0, 2.0))
    ((name, polygon),) = sections(solids, 0.4)
    assert name == pillar.name
    np.testing.assert_allclose(polygon.mean(axis=0), [1.0, 2.0], atol=1e-3)
    assert [s.name for s in missed(solids, [0.38, 0.42])] == [shelf.name]


def test_a_shape_without_a_bounded_section_is_an_error_naming_it():
    plant, scene_graph = _plant_with({}, half_space=True)
    with pytest.raises(ValueError, match=r"ground: a HalfSpace has no bounded cross-section"):
        static_solids(plant, scene_graph.model_inspector(), plant.CreateDefaultContext())


def test_a_scanner_does_not_see_its_own_housing_and_footprints_merge_its_planes():
    plant, scene_graph = _plant_with(
        {
            "housing": (Box(0.1, 0.1, 0.15), RigidTransform([0.0, -2.0, 0.4])),
            "column": (Box(0.3, 0.3, 3.0), RigidTransform([1.0, -2.0, 1.5])),
        }
    )
    solids = static_solids(plant, scene_graph.model_inspector(), plant.CreateDefaultContext())
    here = LaserScannerParams(mount_x=0.0, mount_y=0.0, mount_z=0.4)
    there = LaserScannerParams(mount_x=1.0, mount_y=-1.0, mount_z=0.42)
    ((column,),) = [scanner_polygons(solids, here)]  # its housing (at the origin) left out
    assert np.hypot(*column.mean(axis=0)) > HOUSING_RADIUS
    assert len(scanner_polygons(solids, there)) == 2  # another scanner sees the housing
    names = [name.split("::")[-1] for name, _ in footprints(solids, [here, there])]
    assert sorted(names) == ["column", "housing"]
