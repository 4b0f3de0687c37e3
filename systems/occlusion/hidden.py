"""Occluded space reasoned over time: where an unseen person could be.

`HiddenSpace` keeps, on a grid over the floor (systems.occlusion.floor), the set H of cells
where some part of a person could be: the places nobody has seen empty since a person could
last have reached them. Every update, with the time dt since the previous one,

    H <- dilate(H, v dt)  ∩  floor-or-entrance-band  \\  seen-empty,   then   H <- H ∪ band,

where v is the design envelope's speed K_H, *seen-empty* are the cells that some scanner sees
through whole in the current scan (every point of the cell nearer than the range of every beam
whose sector it overlaps, and inside the field of view), and the *band* are the cells just
outside the floor's entrances (a person may always be there). Before the background is recorded
H is every cell on the floor, so every shadow is occupied; when it is recorded, with the cell
clear (NISTIR 7851's procedure, and this reasoning's assumption), H is the band alone.

Why H always holds every person (by induction over updates): a point of a person that was in H
at the previous update has moved at most v dt, so it lies in the dilation; it is on the floor
(nobody appears out of the floor, the second assumption) or just outside an entrance; and it is
not in a cell that a scanner sees through whole, since the scanner would see it there. A person
who comes in passes through the band. So H never loses anybody, and what leaves H is exactly
what the scanners have seen empty. The dilation's footprint is every cell whose square lies
within v dt of the centre cell's square, so it covers any motion of v dt from anywhere in a cell.

What follows:

- a shadow whose boundary has been watched continuously since the background was recorded
  holds nobody (H never reaches into it), and its region costs nothing;
- a person who walks into a shadow is held there, and the part of the shadow they may be in
  spreads at v (the grid's cells make the spread up to one cell per update faster: conservative);
- a shadow that touches an entrance, the edge of the field of view, or space that is not seen,
  can always hold somebody.

`restrict` applies H to the occluded regions of systems.occlusion.compute: a region with no cell
of H is dropped, and a region that H fills only in part is clipped to the convex hull of its H
cells (which contains that part). The SSM's virtual humans are then the nearest points of what
remains. Design: docs/occluded_space.md. All positions are metres in R, angles radians.
"""

import math

import numpy as np

from systems import kernel_tools
from systems.occlusion import hidden_kernel
from systems.occlusion.floor import Floor, FloorGrid
from systems.occlusion.planar.polygon import (
    clip_by_convex,
    convex_hull,
    points_in_polygon,
    polygon_area,
)


def dilate(mask: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """The binary dilation of `mask` by the odd square `footprint` (centred), as the union of
    the mask shifted by each of the footprint's offsets (cells beyond the edge are empty)."""
    out = mask.copy()
    rows, columns = mask.shape
    n = footprint.shape[0] // 2
    for di, dj in np.argwhere(footprint) - n:
        if di == 0 and dj == 0:
            continue
        r0, r1 = max(di, 0), rows + min(di, 0)
        c0, c1 = max(dj, 0), columns + min(dj, 0)
        if r1 > r0 and c1 > c0:
            out[r0:r1, c0:c1] |= mask[r0 - di : r1 - di, c0 - dj : c1 - dj]
    return out


SQUARE = np.ones((3, 3), dtype=bool)


def dilation_footprint(reach: float, cell: float) -> np.ndarray:
    """The cells whose squares lie within `reach` of the centre cell's square (odd square
    boolean array)."""
    n = math.ceil(reach / cell) + 1
    k = np.arange(-n, n + 1)
    gap = np.maximum(np.abs(k) - 1, 0) * cell
    return np.hypot(gap[:, None], gap[None, :]) <= reach + 1e-12


class ScannerCells:
    """One scanner's fixed view of the grid: per cell, the bracket of beams whose sectors its
    square overlaps, and the distance to its farthest corner."""

    def __init__(self, grid: FloorGrid, origin, angles, max_range: float):
        angles = np.asarray(angles, dtype=float).reshape(-1)
        if angles.size > 1 and angles[1] < angles[0]:
            raise ValueError("beam angles must be increasing (reverse a clockwise scan)")
        self.n = angles.size
        self.max_range = float(max_range)
        origin = np.asarray(origin, dtype=float).reshape(2)
        corners = grid.corners().reshape(-1, 4, 2) - origin
        self.far = np.hypot(corners[..., 0], corners[..., 1]).max(axis=1)
        middle = 0.5 * (angles[0] + angles[-1])
        bearing = np.arctan2(corners[..., 1], corners[..., 0]) - middle
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        lo, hi = bearing.min(axis=1), bearing.max(axis=1)
        relative = angles - middle
        first = np.searchsorted(relative, lo, side="right") - 1
        last = np.searchsorted(relative, hi, side="left")
        centres = grid.centres().reshape(-1, 2) - origin
        holds_origin = np.all(np.abs(centres) <= 0.5 * grid.cell, axis=1)
        self.seeable = (
            (first >= 0)
            & (last <= self.n - 1)
            & (hi - lo < math.pi)
            & ~holds_origin
            & (self.far < self.max_range)
        )
        first = np.clip(first, 0, self.n - 1)
        last = np.clip(last, first, self.n - 1)
        span = last - first + 1
        self.level = np.floor(np.log2(span)).astype(np.intp)
        self.first = first.astype(np.intp)
        self.second = (last - (1 << self.level) + 1).astype(np.intp)
        spacing = float(np.max(np.diff(angles))) if self.n > 1 else 0.0
        # Between two beams the visible region is bounded by the chord of their returns,
        # which is nowhere nearer than cos(spacing) times the nearer return.
        self.chord_factor = math.cos(min(spacing, 0.5 * math.pi))
        self.levels = int(np.floor(np.log2(max(self.n, 1)))) + 1
        self._table = np.empty((self.levels, self.n))

    def seen_empty(self, ranges, cells=None) -> np.ndarray:
        """(cells,) whether the scan with these ranges (in the beam order given) sees through
        each cell whole (or each of the flat cell indices `cells`). +inf is no return within
        max range; NaN, -inf, zero and negative ranges are unknown (nothing behind them is
        seen)."""
        r = np.asarray(ranges, dtype=float).reshape(-1)
        if r.size != self.n:
            raise ValueError(f"{r.size} ranges for {self.n} beams")
        table = self._table
        row = table[0]
        np.copyto(row, r)
        row[~(row > 0.0)] = 0.0  # NaN, -inf, zero, negative: unknown
        np.minimum(row, self.max_range, out=row)
        width = 1
        for level in range(1, self.levels):
            prev = table[level - 1]
            cur = table[level]
            cur[: self.n - 2 * width + 1] = np.minimum(
                prev[: self.n - 2 * width + 1], prev[width : self.n - width + 1]
            )
            cur[self.n - 2 * width + 1 :] = 0.0
            width *= 2
        if cells is None:
            level, first, second = self.level, self.first, self.second
            return self.seeable & (
                self.far < np.minimum(table[level, first], table[level, second]) * self.chord_factor
            )
        level, first, second = self.level[cells], self.first[cells], self.second[cells]
        nearest = np.minimum(table[level, first], table[level, second])
        return self.seeable[cells] & (self.far[cells] < nearest * self.chord_factor)


class HiddenSpace:
    """The set of cells where an unseen person could be (module docstring)."""

    def __init__(self, floor: Floor, scanners, speed: float, cell: float = 0.05):
        """Args:
        floor: the floor people can reach.
        scanners: [(origin (2,) in R, increasing beam bearings in R (N,), max range)].
        speed: v, the largest speed of any point of a person (m/s), K_H.
        cell: the grid's cell size (m).
        """
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be > 0, not {speed}")
        if not (math.isfinite(cell) and cell > 0):
            raise ValueError(f"cell must be > 0, not {cell}")
        self.speed = float(speed)
        self.grid = FloorGrid.of(floor, cell)
        self.allowed = self.grid.floor | self.grid.entrance_band
        self.band = self.grid.entrance_band
        self.views = [ScannerCells(self.grid, o, a, m) for o, a, m in scanners]
        self._centres = self.grid.centres()
        self._footprints: dict[int, np.ndarray] = {}
        self._offsets: dict[int, np.ndarray] = {}
        self._band_grown: dict[int, np.ndarray] = {}
        self._cells: dict[bytes, tuple] = {}
        self._stack_views()
        self.occupied = self.allowed.copy()
        self.cleared = False

    def _stack_views(self) -> None:
        """The scanners' per-cell arrays stacked for the compiled update, and its scratch."""
        views = self.views
        count = len(views)
        beams = max((v.n for v in views), default=1)
        self._beams = np.array([v.n for v in views], dtype=np.intp)
        self._levels = np.array([v.levels for v in views], dtype=np.intp)
        self._max_ranges = np.array([v.max_range for v in views], dtype=float)
        self._chord = np.array([v.chord_factor for v in views], dtype=float)
        self._seeable = np.array([v.seeable for v in views], dtype=bool).reshape(count, -1)
        self._far = np.array([v.far for v in views], dtype=float).reshape(count, -1)
        self._level = np.array([v.level for v in views], dtype=np.intp).reshape(count, -1)
        self._first = np.array([v.first for v in views], dtype=np.intp).reshape(count, -1)
        self._second = np.array([v.second for v in views], dtype=np.intp).reshape(count, -1)
        self._ranges = np.zeros((count, beams))
        self._tables = np.zeros((count, int(self._levels.max(initial=1)), beams))

    def clear(self) -> None:
        """The cell is clear (the background is being recorded): only the band is occupied."""
        self.occupied = self.band.copy()
        self.cleared = True

    def reset(self) -> None:
        """Nothing is known: every cell on the floor may be occupied."""
        self.occupied = self.allowed.copy()
        self.cleared = False

    def seen_empty(self, scans) -> np.ndarray:
        """(rows, columns) cells some scanner sees through whole; scans as in `update`."""
        seen = np.zeros(self.grid.shape[0] * self.grid.shape[1], dtype=bool)
        for view, ranges in zip(self.views, scans, strict=True):
            seen |= view.seen_empty(ranges)
        return seen.reshape(self.grid.shape)

    def _footprint(self, dt: float) -> tuple[int, np.ndarray]:
        reach = self.speed * dt
        key = math.ceil(reach / self.grid.cell * 64.0)
        footprint = self._footprints.get(key)
        if footprint is None:
            footprint = dilation_footprint(key * self.grid.cell / 64.0, self.grid.cell)
            self._footprints[key] = footprint
            self._offsets[key] = (np.argwhere(footprint) - footprint.shape[0] // 2).astype(np.intp)
            self._band_grown[key] = dilate(self.band, footprint)
        return key, footprint

    def _dilate(self, dt: float) -> np.ndarray:
        """dilate(H) over the allowed cells: the band's dilation is fixed (cached per
        footprint), the rest is dilated in the window around it."""
        key, footprint = self._footprint(dt)
        grown = self._band_grown[key].copy()
        inner = self.occupied & ~self.band
        rows, columns = np.nonzero(inner.any(axis=1))[0], np.nonzero(inner.any(axis=0))[0]
        if rows.size:
            pad = footprint.shape[0] // 2
            r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, inner.shape[0])
            c0, c1 = max(columns[0] - pad, 0), min(columns[-1] + pad + 1, inner.shape[1])
            window = (slice(r0, r1), slice(c0, c1))
            grown[window] |= dilate(inner[window], footprint)
        grown &= self.allowed
        return grown

    def update(self, scans, dt: float) -> np.ndarray:
        """Advances H by dt (s) with one scan per scanner (ranges in increasing-bearing
        order); returns H (rows, columns)."""
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be >= 0, not {dt}")
        if kernel_tools.enabled():
            return self._advance_compiled(scans, dt)
        grown = self._dilate(dt)
        flat = grown.reshape(-1)
        cells = np.flatnonzero(flat)
        seen = np.zeros(cells.size, dtype=bool)
        for view, ranges in zip(self.views, scans, strict=True):
            seen |= view.seen_empty(ranges, cells)
        flat[cells[seen]] = False
        grown |= self.band
        self.occupied = grown
        return grown

    def _advance_compiled(self, scans, dt: float) -> np.ndarray:
        """update's compiled path (systems.occlusion.hidden_kernel.advance)."""
        key, _ = self._footprint(dt)
        scans = list(scans)
        if len(scans) != len(self.views):
            raise ValueError(f"{len(scans)} scans for {len(self.views)} scanners")
        for s, (view, ranges) in enumerate(zip(self.views, scans, strict=True)):
            r = np.asarray(ranges, dtype=float).reshape(-1)
            if r.size != view.n:
                raise ValueError(f"{r.size} ranges for {view.n} beams")
            self._ranges[s, : view.n] = r
        out = np.empty_like(self.occupied)
        hidden_kernel.advance(
            self.occupied,
            self.band,
            self._band_grown[key],
            self.allowed,
            self._offsets[key],
            self._ranges,
            self._beams,
            self._max_ranges,
            self._levels,
            self._seeable,
            self._far,
            self._level,
            self._first,
            self._second,
            self._chord,
            self._tables,
            out,
        )
        self.occupied = out
        return out

    def cells_of(self, polygon) -> tuple[slice, slice, np.ndarray, np.ndarray]:
        """The cells of `polygon`: (row slice, column slice, the window's cells whose centre
        lies inside it, the window's cells any part of which may lie in it)."""
        poly = np.ascontiguousarray(polygon, dtype=float).reshape(-1, 2)
        key = poly.tobytes()
        cached = self._cells.get(key)
        if cached is not None:
            return cached
        if len(self._cells) > 256:
            self._cells.clear()
        cells = self._cells_of(poly)
        self._cells[key] = cells
        return cells

    def _cells_of(self, poly: np.ndarray) -> tuple[slice, slice, np.ndarray, np.ndarray]:
        g = self.grid
        rows, columns = g.shape
        lo = np.floor((poly.min(axis=0) - g.origin) / g.cell).astype(int) - 1
        hi = np.floor((poly.max(axis=0) - g.origin) / g.cell).astype(int) + 2
        c0, r0 = max(lo[0], 0), max(lo[1], 0)
        c1, r1 = max(min(hi[0], columns), c0), max(min(hi[1], rows), r0)
        window = (slice(r0, r1), slice(c0, c1))
        if r1 == r0 or c1 == c0:
            empty = np.zeros((r1 - r0, c1 - c0), dtype=bool)
            return (*window, empty, empty)
        centres = self._centres[window]
        if kernel_tools.enabled():
            inside = np.empty((r1 - r0, c1 - c0), dtype=bool)
            touched = np.empty_like(inside)
            hidden_kernel.window_cells(
                poly, centres, g.origin, g.cell, rows, columns, r0, c0, inside, touched
            )
            return (*window, inside, touched)
        inside = points_in_polygon(centres.reshape(-1, 2), poly).reshape(centres.shape[:2])
        # The cells of points along every edge, every half cell: a sliver thinner than a
        # cell holds no centre but crosses the cells of its edges.
        ends = np.roll(poly, -1, axis=0)
        steps = np.maximum(np.ceil(np.hypot(*(ends - poly).T) / (0.5 * g.cell)), 1).astype(int)
        edge = np.repeat(np.arange(poly.shape[0]), steps + 1)
        start = np.repeat(np.cumsum(steps + 1) - (steps + 1), steps + 1)
        t = ((np.arange(edge.size) - start) / steps[edge])[:, None]
        points = poly[edge] + t * (ends[edge] - poly[edge])
        i, j = g.index_of(points)
        keep = (i >= r0) & (i < r1) & (j >= c0) & (j < c1)
        touched = inside.copy()
        touched[i[keep] - r0, j[keep] - c0] = True
        touched = dilate(touched, SQUARE)
        return (*window, inside, touched)

    def restrict(self, regions):
        """The occluded regions [(kind, polygon)] that H reaches, each clipped to the convex
        hull of its cells in H (module docstring); regions H does not reach are dropped."""
        out = []
        for kind, polygon in regions:
            rows, columns, inside, mask = self.cells_of(polygon)
            allowed = self.allowed[rows, columns]
            occupied = self.occupied[rows, columns]
            held = mask & allowed & occupied
            if not held.any():
                continue
            if not (inside & allowed & ~occupied).any():
                out.append((kind, polygon))  # every cell within it may hold somebody
                continue
            clipped = clip_by_convex(polygon, self._hull_of(rows, columns, held))
            if clipped.shape[0] >= 3 and abs(polygon_area(clipped)) > 0.0:
                out.append((kind, clipped))
        return out

    def _hull_of(self, rows: slice, columns: slice, held: np.ndarray) -> np.ndarray:
        """The convex hull of the squares of the held cells of a window: only the first and
        the last held cell of each row can have a corner on it."""
        r, c = np.nonzero(held)
        first = np.full(held.shape[0], held.shape[1])
        last = np.full(held.shape[0], -1)
        np.minimum.at(first, r, c)
        np.maximum.at(last, r, c)
        used = last >= 0
        ends = np.concatenate((first[used], last[used]))
        lines = np.concatenate((np.flatnonzero(used), np.flatnonzero(used)))
        centres = self._centres[rows, columns][lines, ends]
        h = 0.5 * self.grid.cell
        corners = centres[:, None, :] + np.array([[-h, -h], [h, -h], [h, h], [-h, h]])[None]
        return convex_hull(corners.reshape(-1, 2))

    def occupied_area(self) -> float:
        """The floor area of H (m²), the band excluded."""
        return float((self.occupied & self.grid.floor & ~self.band).sum()) * self.grid.cell**2
