"""The cell's static obstacles, read from a plant's collision geometry.

``static_solids`` walks every body welded to the world (the cell's models, and any welded base
of the robot) and turns each collision geometry into convex pieces in W
(systems.world.cross_section): box, cylinder, sphere, capsule, ellipsoid and convex mesh; a
non-convex mesh is taken as its convex hull. A shape with no bounded cross-section (a half
space) raises ValueError naming it, so that no cell object is silently left out.
``sections`` cuts the solids with a scanner's plane; ``scanner_polygons`` is what one scanner
ray-casts and ``footprints`` what the scan planes take of the floor. What a simulated scanner
ray-casts, what the coverage check and the shadow families fill, and what the scanner
emulators see all come from here, so a column added to a model file is seen by every one of
them.
"""

import dataclasses as dc

import numpy as np
from pydrake.geometry import (
    Box,
    Capsule,
    Convex,
    Cylinder,
    Ellipsoid,
    Mesh,
    SceneGraphInspector,
    Sphere,
)
from pydrake.multibody.plant import MultibodyPlant

from systems.occlusion.planar.polygon import convex_hull
from systems.world import cross_section as xs

# A section that lies wholly within this distance of a scanner's origin is its own housing,
# which it looks out of, not at (m).
HOUSING_RADIUS = 0.15


@dc.dataclass(frozen=True)
class Solid:
    """One collision geometry of a welded body, as convex pieces in W."""

    name: str  # the geometry's scoped name (model::geometry)
    pieces: tuple
    z_min: float
    z_max: float
    convex_hull_of_mesh: bool = False  # a non-convex mesh, taken as its convex hull

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) corners (3,) of its axis-aligned box in W."""
        return xs.bounds(self.pieces)


def _mesh_vertices(shape) -> np.ndarray:
    hull = shape.GetConvexHull()
    return np.array([hull.vertex(i) for i in range(hull.num_vertices())], dtype=float)


def shape_pieces(shape, X_WG: np.ndarray) -> tuple[tuple, bool]:
    """(pieces, whether a mesh was replaced by its convex hull) of one shape at pose X_WG
    (4, 4). Raises ValueError for a shape without a bounded cross-section."""
    if isinstance(shape, Box):
        return xs.box_pieces(X_WG, (shape.width(), shape.depth(), shape.height())), False
    if isinstance(shape, Cylinder):
        return xs.cylinder_pieces(X_WG, shape.radius(), shape.length()), False
    if isinstance(shape, Capsule):
        return xs.capsule_pieces(X_WG, shape.radius(), shape.length()), False
    if isinstance(shape, Sphere):
        return xs.sphere_pieces(X_WG, shape.radius()), False
    if isinstance(shape, Ellipsoid):
        return xs.ellipsoid_pieces(X_WG, shape.a(), shape.b(), shape.c()), False
    if isinstance(shape, Convex | Mesh):
        vertices = _mesh_vertices(shape) @ X_WG[:3, :3].T + X_WG[:3, 3]
        return (("polytope", vertices),), isinstance(shape, Mesh)
    raise ValueError(f"a {type(shape).__name__} has no bounded cross-section")


def static_solids(plant: MultibodyPlant, inspector: SceneGraphInspector, context) -> list[Solid]:
    """Every collision geometry of the bodies welded to the world, in W, at the plant's
    context. Raises ValueError naming every geometry whose shape cannot be cut."""
    solids, problems = [], []
    for body in plant.GetBodiesWeldedTo(plant.world_body()):
        X_WB = plant.EvalBodyPoseInWorld(context, body).GetAsMatrix4()
        for geometry in plant.GetCollisionGeometriesForBody(body):
            name = inspector.GetName(geometry)
            X_BG = inspector.GetPoseInFrame(geometry).GetAsMatrix4()
            try:
                pieces, hull = shape_pieces(inspector.GetShape(geometry), X_WB @ X_BG)
            except ValueError as error:
                problems.append(f"{name}: {error}")
                continue
            solids.append(Solid(name, pieces, *xs.z_range(pieces), hull))
    if problems:
        raise ValueError("cell geometry that cannot be cut by a scan plane: " + "; ".join(problems))
    return sorted(solids, key=lambda s: s.name)


def sections(solids, height: float, origin=None) -> list[tuple[str, np.ndarray]]:
    """[(name, (K, 2) convex polygon in W)] of the solids that the plane z = height cuts. With
    a scanner's `origin` (x, y), a section wholly within HOUSING_RADIUS of it (the scanner's
    own housing) is left out."""
    out = []
    for solid in solids:
        if not solid.z_min < height < solid.z_max:
            continue
        polygon = xs.section(solid.pieces, height)
        if polygon is None:
            continue
        if origin is not None:
            reach = np.hypot(*(polygon - np.asarray(origin, float)[:2]).T).max()
            if reach <= HOUSING_RADIUS:
                continue
        out.append((solid.name, polygon))
    return out


def missed(solids, heights) -> list[Solid]:
    """The solids that no plane z = h of `heights` cuts."""
    return [s for s in solids if not any(s.z_min < h < s.z_max for h in heights)]


def scanner_polygons(solids, params) -> list[np.ndarray]:
    """The (K, 2) polygons in W that a scanner's plane cuts out of the solids, its own housing
    left out: what that scanner ray-casts. params: its LaserScannerParams (mount pose)."""
    cut = sections(solids, params.mount_z, (params.mount_x, params.mount_y))
    return [polygon for _, polygon in cut]


def footprints(solids, scanners) -> list[tuple[str, np.ndarray]]:
    """[(name, (K, 2) convex polygon in W)]: each solid that some scanner's plane cuts, as the
    convex hull of its sections by those planes (the floor it takes from people in the scan
    plane). scanners: LaserScannerParams."""
    hulls = {}
    for params in scanners:
        for name, polygon in sections(solids, params.mount_z, (params.mount_x, params.mount_y)):
            hulls.setdefault(name, []).append(polygon)
    return [(name, convex_hull(np.vstack(parts))) for name, parts in hulls.items()]
