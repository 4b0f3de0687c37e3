"""The compiled kernels of the occluded-space set (systems.occlusion.hidden).

``advance`` is one whole update of H: the dilation of the occupied cells by the footprint, the
union with the entrance band's cached dilation, the cut to the allowed cells, the cells some
scanner sees through whole, and the band again. ``window_cells`` is ``HiddenSpace.cells_of``'s
cell test of one polygon. Both are the numpy reference's operations in the same order, on the
same float64 values, so their boolean results are the same bit for bit
(tests.systems.occlusion.test_hidden_kernel compares them).
"""

import numpy as np

from systems.kernel_tools import jit
from systems.occlusion.planar import ring_kernels


@jit
def _fill_min_table(ranges, n, max_range, levels, table):
    """Sparse table of the minimum over every run of 2**level beams starting at each beam:
    table[0] are the ranges (NaN, -inf, zero and negative as 0, capped at max_range)."""
    for b in range(n):
        r = ranges[b]
        if not (r > 0.0):
            r = 0.0
        table[0, b] = min(r, max_range)
    width = 1
    for level in range(1, levels):
        stop = n - 2 * width + 1
        for b in range(n):
            if b < stop:
                table[level, b] = min(table[level - 1, b], table[level - 1, b + width])
            else:
                table[level, b] = 0.0
        width *= 2


@jit
def advance(
    occupied,
    band,
    band_grown,
    allowed,
    offsets,
    ranges,
    beams,
    max_ranges,
    levels,
    seeable,
    far,
    level,
    first,
    second,
    chord,
    tables,
    out,
):
    """Writes the next H into out (rows, columns).

    occupied, band, band_grown, allowed: (rows, columns) bool; offsets: (K, 2) the
    footprint's (row, column) offsets; per scanner s: ranges[s, :beams[s]], max_ranges[s],
    levels[s] and, per flat cell, seeable, far, level, first, second[s]; chord[s] the chord
    factor; tables: (scanners, max levels, max beams) scratch.
    """
    rows, columns = occupied.shape
    for i in range(rows):
        for j in range(columns):
            out[i, j] = band_grown[i, j]
    for i in range(rows):
        for j in range(columns):
            if occupied[i, j] and not band[i, j]:
                for k in range(offsets.shape[0]):
                    ii = i + offsets[k, 0]
                    jj = j + offsets[k, 1]
                    if 0 <= ii < rows and 0 <= jj < columns:
                        out[ii, jj] = True
    scanners = beams.shape[0]
    for s in range(scanners):
        _fill_min_table(ranges[s], beams[s], max_ranges[s], levels[s], tables[s])
    for i in range(rows):
        for j in range(columns):
            if not out[i, j]:
                continue
            if not allowed[i, j]:
                out[i, j] = False
                continue
            c = i * columns + j
            for s in range(scanners):
                if not seeable[s, c]:
                    continue
                t = tables[s, level[s, c]]
                nearest = min(t[first[s, c]], t[second[s, c]])
                if far[s, c] < nearest * chord[s]:
                    out[i, j] = False
                    break
    for i in range(rows):
        for j in range(columns):
            if band[i, j]:
                out[i, j] = True


@jit
def window_cells(poly, centres, origin, cell, rows, columns, r0, c0, inside, touched):
    """Fills inside (the window's cells whose centre is in poly) and touched (those any part
    of which may be in it: inside, the cells of points every half cell along each edge, and
    their 8 neighbours) for the window at (r0, c0) of a (rows, columns) grid.

    centres: (window rows, window columns, 2) the window's cell centres.
    """
    wr, wc = inside.shape
    flat = np.empty((wr * wc, 2))
    for a in range(wr):
        for b in range(wc):
            flat[a * wc + b, 0] = centres[a, b, 0]
            flat[a * wc + b, 1] = centres[a, b, 1]
    inside_flat = ring_kernels.points_in_polygon(flat, poly)
    marked = np.zeros((wr, wc), np.bool_)
    for a in range(wr):
        for b in range(wc):
            inside[a, b] = inside_flat[a * wc + b]
            marked[a, b] = inside[a, b]
    k = poly.shape[0]
    for e in range(k):
        f = e + 1 if e + 1 < k else 0
        ax, ay = poly[e, 0], poly[e, 1]
        dx, dy = poly[f, 0] - ax, poly[f, 1] - ay
        steps = max(int(np.ceil(np.hypot(dx, dy) / (0.5 * cell))), 1)
        for m in range(steps + 1):
            t = m / steps
            px = ax + t * dx
            py = ay + t * dy
            j = min(max(int(np.floor((px - origin[0]) / cell)), 0), columns - 1)
            i = min(max(int(np.floor((py - origin[1]) / cell)), 0), rows - 1)
            if r0 <= i < r0 + wr and c0 <= j < c0 + wc:
                marked[i - r0, j - c0] = True
    for a in range(wr):
        for b in range(wc):
            hit = False
            for da in range(-1, 2):
                for db in range(-1, 2):
                    aa, bb = a + da, b + db
                    if 0 <= aa < wr and 0 <= bb < wc and marked[aa, bb]:
                        hit = True
            touched[a, b] = hit
