"""The cell's static laser shadows: floor no scanner sees, and the obstacle that casts it.

Plain numpy, scan plane only. The inputs are the scanners (where each stands, which way it
looks, its field of view and range: :class:`Scanner2D`) and the static obstacles in the scan
plane (named polygons in R). A point is *seen* by a scanner when it lies in the scanner's field
of view, within its range, and the segment from the scanner to it crosses no obstacle; it is
*hidden* when no scanner sees it. :func:`find_shadows` samples a floor region on a grid, keeps
the hidden samples outside the obstacles, and groups them into connected shadows, each with its
samples, the samples on its edge, and the obstacle that blocks most of its sight lines (None for
floor that is only out of every scanner's field of view or range).

A leg or a person is a disc: :func:`hidden_discs` asks whether every point of each disc is
hidden (tested on a polygon circumscribing the disc, and its centre), which is what it takes
for no beam to hit it.

:func:`tracker_scanners` and :func:`cell_obstacles` read today's sources (a scenario's
``!LaserTracker`` and robot_models.WORKCELL_OBSTACLES_2D, the polygons the simulated scanners
cast their rays against); any other source of scanners and 2D obstacle shapes works the same.
Design: docs/campaign.md (the shadow families).
"""

import dataclasses as dc
import math

import numpy as np
from scipy import ndimage

import robot_models

DISC_SIDES = 16  # sides of the polygon that stands for a disc in hidden_discs
_EPS = 1e-12


@dc.dataclass(frozen=True)
class Scanner2D:
    """A scanner in the scan plane: its laser centre and heading in R, and what it covers."""

    name: str
    x: float  # m
    y: float  # m
    yaw: float  # rad, the heading of the scanner's x axis
    angle_min: float  # rad in the scanner frame, the first beam
    angle_max: float  # rad in the scanner frame, the last beam
    max_range: float  # m


@dc.dataclass(frozen=True)
class Obstacle:
    """A static obstacle's footprint in the scan plane: a simple polygon in R."""

    name: str
    vertices: tuple[tuple[float, float], ...]

    def as_array(self) -> np.ndarray:
        """The vertices as an (K, 2) float array."""
        return np.asarray(self.vertices, float).reshape(-1, 2)


@dc.dataclass(frozen=True)
class Shadow:
    """One connected shadow: hidden floor samples (m, in R) and what hides them."""

    obstacle: str | None  # the obstacle that blocks most of its sight lines; None: out of view
    points: np.ndarray  # (N, 2) the grid samples inside it
    boundary: np.ndarray  # (M, 2) the samples of points with a neighbour outside it
    edge: np.ndarray  # (L, 2) the samples of points on the region's border (open to outside)
    spacing: float  # m, the grid spacing

    @property
    def area(self) -> float:
        """m², the samples' count times the grid cell."""
        return float(len(self.points) * self.spacing**2)

    @property
    def reaches_edge(self) -> bool:
        """Whether the shadow runs out of the sampled region (continues beyond it)."""
        return len(self.edge) > 0


def tracker_scanners(tracker) -> tuple[Scanner2D, ...]:
    """The scanners of a ``!LaserTracker`` (ssm_diagram.scenario_devices.LaserTracker): their
    true mounts (where the simulated scanners stand), beams and range."""
    scanners = []
    for name in tracker.scanner_names():
        params = tracker.scanners[name]
        angles, max_range = tracker.beams(name)
        scanners.append(
            Scanner2D(
                name=name,
                x=float(params.mount_x),
                y=float(params.mount_y),
                yaw=float(params.mount_yaw),
                angle_min=float(np.min(angles)),
                angle_max=float(np.max(angles)),
                max_range=float(max_range),
            )
        )
    return tuple(scanners)


def cell_obstacles() -> tuple[Obstacle, ...]:
    """The cell's obstacles in the scan plane (robot_models.WORKCELL_OBSTACLES_2D)."""
    return tuple(
        Obstacle(o.name, tuple((float(x), float(y)) for x, y in o.vertices))
        for o in robot_models.WORKCELL_OBSTACLES_2D
    )


def _edges(obstacles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(starts (E, 2), ends (E, 2), owner index (E,)) of every obstacle's edges."""
    starts, ends, owners = [], [], []
    for k, obstacle in enumerate(obstacles):
        v = obstacle.as_array()
        starts.append(v)
        ends.append(np.roll(v, -1, axis=0))
        owners.append(np.full(len(v), k))
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int)
    return np.concatenate(starts), np.concatenate(ends), np.concatenate(owners)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def inside_obstacles(points, obstacles) -> np.ndarray:
    """(N,) whether each point lies inside an obstacle (even-odd rule, per obstacle)."""
    points = np.asarray(points, float).reshape(-1, 2)
    inside = np.zeros(len(points), bool)
    for obstacle in obstacles:
        v = obstacle.as_array()
        w = np.roll(v, -1, axis=0)
        py = points[:, 1:2]
        straddles = (v[None, :, 1] > py) != (w[None, :, 1] > py)
        dy = np.where(w[:, 1] == v[:, 1], 1.0, w[:, 1] - v[:, 1])
        x_cross = v[None, :, 0] + (py - v[None, :, 1]) * (w[None, :, 0] - v[None, :, 0]) / dy
        inside |= np.sum(straddles & (x_cross > points[:, 0:1]), axis=1) % 2 == 1
    return inside


def in_view(points, scanner: Scanner2D) -> np.ndarray:
    """(N,) whether each point lies in the scanner's field of view and within its range."""
    points = np.asarray(points, float).reshape(-1, 2)
    d = points - (scanner.x, scanner.y)
    distance = np.hypot(d[:, 0], d[:, 1])
    if scanner.angle_max - scanner.angle_min >= 2 * math.pi - 1e-9:
        within = np.ones(len(points), bool)
    else:
        bearing = np.arctan2(d[:, 1], d[:, 0]) - scanner.yaw - scanner.angle_min
        bearing = np.mod(bearing + 1e-9, 2 * math.pi) - 1e-9
        within = bearing <= scanner.angle_max - scanner.angle_min + 1e-9
    return within & (distance <= scanner.max_range) & (distance > 0.0)


def first_blocker(points, scanner: Scanner2D, obstacles) -> np.ndarray:
    """(N,) the index of the obstacle the segment from the scanner to each point meets first,
    -1 where it meets none (a segment only touching a vertex or an edge does not count)."""
    points = np.asarray(points, float).reshape(-1, 2)
    a, b, owner = _edges(obstacles)
    if len(a) == 0:
        return np.full(len(points), -1)
    o = np.array([scanner.x, scanner.y])
    q = points[:, None, :] - o  # (N, 1, 2) the sight line
    e = (b - a)[None, :, :]  # (1, E, 2)
    d1 = _cross(e, o - a)  # (1, E): which side of each edge's line the scanner is on
    d2 = _cross(e, points[:, None, :] - a)  # (N, E): and the point
    d3 = _cross(q, a - o)  # (N, E): which side of the sight line each edge end is on
    d4 = _cross(q, b - o)
    crosses = (d1 * d2 < -_EPS) & (d3 * d4 < -_EPS)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crosses, d1 / (d1 - d2), np.inf)  # the fraction of the sight line
    nearest = np.argmin(t, axis=1)
    blocked = np.isfinite(t[np.arange(len(points)), nearest])
    return np.where(blocked, owner[nearest], -1)


def sight(points, scanners, obstacles) -> tuple[np.ndarray, np.ndarray]:
    """(seen (N, S), blocker (N, S)): whether scanner s sees point n, and the index of the
    obstacle that blocks the view where the point is in the scanner's field (-1: none, or out
    of its field)."""
    points = np.asarray(points, float).reshape(-1, 2)
    seen = np.zeros((len(points), len(scanners)), bool)
    blocker = np.full((len(points), len(scanners)), -1)
    for s, scanner in enumerate(scanners):
        view = in_view(points, scanner)
        first = first_blocker(points, scanner, obstacles)
        seen[:, s] = view & (first < 0)
        blocker[:, s] = np.where(view, first, -1)
    return seen, blocker


def hidden(points, scanners, obstacles) -> np.ndarray:
    """(N,) whether no scanner sees each point."""
    seen, _ = sight(points, scanners, obstacles)
    return ~np.any(seen, axis=1)


def disc_samples(centres, radius: float, sides: int = DISC_SIDES) -> np.ndarray:
    """(N, sides + 1, 2): each disc's centre and the corners of a polygon circumscribing it."""
    centres = np.asarray(centres, float).reshape(-1, 2)
    angles = 2 * math.pi * np.arange(sides) / sides
    outer = radius / math.cos(math.pi / sides) if radius > 0 else 0.0
    ring = outer * np.stack((np.cos(angles), np.sin(angles)), axis=1)
    offsets = np.concatenate((np.zeros((1, 2)), ring))
    return centres[:, None, :] + offsets[None, :, :]


def hidden_discs(centres, radius: float, scanners, obstacles) -> np.ndarray:
    """(N,) whether no scanner sees any point of each disc (and none lies in an obstacle)."""
    samples = disc_samples(centres, radius)
    flat = samples.reshape(-1, 2)
    ok = hidden(flat, scanners, obstacles) & ~inside_obstacles(flat, obstacles)
    return np.all(ok.reshape(samples.shape[:2]), axis=1)


def find_shadows(
    scanners,
    obstacles,
    region: tuple[float, float, float, float],
    spacing: float = 0.05,
    clearance: float = 0.0,
) -> list[Shadow]:
    """The shadows of the floor region (x_min, x_max, y_min, y_max), largest first.

    Samples the region every `spacing`; a sample belongs to a shadow when the disc of radius
    `clearance` about it is hidden from every scanner and clear of the obstacles (clearance 0:
    the point itself). Samples joined through their 8 neighbours form one shadow.
    """
    x_min, x_max, y_min, y_max = region
    xs = np.arange(x_min, x_max + 0.5 * spacing, spacing)
    ys = np.arange(y_min, y_max + 0.5 * spacing, spacing)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    grid = np.stack((gx.ravel(), gy.ravel()), axis=1)
    mask = hidden(grid, scanners, obstacles) & ~inside_obstacles(grid, obstacles)
    if clearance > 0:  # a disc is hidden only if its centre is: test the discs of those
        mask[mask] = hidden_discs(grid[mask], clearance, scanners, obstacles)
    mask = mask.reshape(gx.shape)
    labels, count = ndimage.label(mask, structure=np.ones((3, 3), bool))
    _, blocker = sight(grid, scanners, obstacles)
    blocker = blocker.reshape(*gx.shape, len(scanners))
    interior = ndimage.binary_erosion(mask, structure=np.ones((3, 3), bool), border_value=1)
    border = np.zeros(gx.shape, bool)
    border[[0, -1], :] = border[:, [0, -1]] = True
    shadows = []
    for label in range(1, count + 1):
        member = labels == label
        votes = blocker[member]
        votes = votes[votes >= 0]
        obstacle = None
        if votes.size:
            obstacle = obstacles[int(np.bincount(votes).argmax())].name
        points = np.stack((gx[member], gy[member]), axis=1)
        rim = member & ~interior
        edge = member & border
        shadows.append(
            Shadow(
                obstacle=obstacle,
                points=points,
                boundary=np.stack((gx[rim], gy[rim]), axis=1),
                edge=np.stack((gx[edge], gy[edge]), axis=1),
                spacing=float(spacing),
            )
        )
    shadows.sort(key=lambda s: -len(s.points))
    return shadows
