"""The whole per-scan occlusion computation in one compiled call (numba).

``scan_regions`` runs, for the current scans of all scanners, every step of
systems/occlusion_compute.py after the (cached) background rings: the current
rings and their reduction (occlusion_rings.rings_for), the combined planar
graph (planar_graph.node_segments, planar_faces), the interior points, the
labels (occlusion_compute._label_faces) and the merged output regions
(occlusion_compute._dissolve, _ring_output), on the kernels of
systems/planar_graph_kernels.py and systems/ring_kernels.py. ``pack_regions``
writes the result into the occlusion_regions port when every region already
fits it (occlusion_port.fit_regions would return it unchanged).

The outputs are bit-identical to the numpy reference: the same floating-point
operations in the same order. arctan2 and mod are numba's, which call the same
libm functions as numpy (tests/test_occlusion_kernels.py checks the whole
computation on randomised scenes). The two sums that feed only the tiling
check (occlusion_compute._label_faces) are summed in index order rather than
pairwise; they are compared with a slack far above their rounding.

Rare cases are not handled here; ``scan_regions`` then returns a non-zero
status and the caller runs the step-by-step path (systems/occlusion_compute.py),
which treats them, and every consistency failure, exactly as before:

- STATUS_GEOMETRY: a consistency check failed (the step-by-step path retries
  with a larger epsilon or falls back);
- STATUS_BRIDGE: the combined graph has nested parts (bridges are needed);
- STATUS_SCANLINE: a face needs the scan-line interior point;
- STATUS_KEYHOLE: a region has holes;
- STATUS_EMPTY: no edges, or a non-finite segment.
"""

import math

import numpy as np

from systems.kernel_tools import jit
from systems.planar_graph_kernels import (
    cycle,
    label_components,
    next_half_edges,
    node_graph,
    segment_splits,
    unique_segments,
    walk_cycles,
)
from systems.ring_kernels import corner_points, drop_straight_vertices, reduce_current

STATUS_OK = 0
STATUS_GEOMETRY = 1
STATUS_BRIDGE = 2
STATUS_SCANLINE = 3
STATUS_KEYHOLE = 4
STATUS_EMPTY = 5

FLAG_UNKNOWN_BEAMS = 1
FLAG_DEGENERATE_FACES = 2
FLAG_SMALL_REGIONS_DROPPED = 4

# Face labels (systems/formats.py: STATIC, DYNAMIC; occlusion_compute: visible).
_VISIBLE = 0
_TWO_PI = 2 * math.pi


@jit
def _current_ranges(ranges, max_range, r_box, r_bg, tol, eps, r_cur):
    """rings_for: the effective current ranges relative to the background; unknown count."""
    unknown = 0
    for i in range(ranges.size):
        r = ranges[i]
        if r == np.inf:
            r = max_range
        bad = not np.isfinite(r) or r <= eps
        r = np.minimum(np.minimum(r, max_range), r_box[i])
        if bad:
            r = 0.0
            unknown += 1
        r = np.minimum(r, r_bg[i])
        if r >= r_bg[i] - tol:
            r = r_bg[i]
        r_cur[i] = r
    return unknown


@jit
def _store_ring(theta, r, u, kept, ring_theta, ring_r, ring_q, at):
    """ScanRing of the kept beams (occlusion_rings._make_ring) at ring_*[at:]; its size."""
    m = 0
    for i in range(r.size):
        if kept[i]:
            ring_theta[at + m] = theta[i]
            ring_r[at + m] = r[i]
            ring_q[at + m, 0] = r[i] * u[i, 0]
            ring_q[at + m, 1] = r[i] * u[i, 1]
            m += 1
    return m


@jit
def _ring_segments(ox, oy, q, a, b, seg, count):
    """ScanRing.segments of ring q[a:b] appended to seg[count:]; the new count."""
    m = b - a
    for j in range(m + 1):
        if j == 0:
            vx, vy = ox, oy
        else:
            vx, vy = ox + q[a + j - 1, 0], oy + q[a + j - 1, 1]
        if j == m:
            wx, wy = ox, oy
        else:
            wx, wy = ox + q[a + j, 0], oy + q[a + j, 1]
        if vx != wx or vy != wy:
            seg[count, 0], seg[count, 1], seg[count, 2], seg[count, 3] = vx, vy, wx, wy
            count += 1
    return count


@jit
def _walk(nodes, edges):
    """planar_graph.walk_faces: (org, dst, nxt, face, first, area)."""
    num_edges = edges.shape[0]
    org = np.empty(2 * num_edges, np.int64)
    dst = np.empty(2 * num_edges, np.int64)
    for e in range(num_edges):
        org[2 * e], org[2 * e + 1] = edges[e, 0], edges[e, 1]
        dst[2 * e], dst[2 * e + 1] = edges[e, 1], edges[e, 0]
    # Only the order around nodes of degree 3 or more needs the angles: at a
    # node of degree 1 or 2 the walk's next half-edge does not depend on it.
    degree = np.zeros(nodes.shape[0], np.int64)
    for h in range(2 * num_edges):
        degree[org[h]] += 1
    ang = np.zeros(2 * num_edges)
    for h in range(2 * num_edges):
        if degree[org[h]] > 2:
            ang[h] = np.arctan2(
                nodes[dst[h], 1] - nodes[org[h], 1], nodes[dst[h], 0] - nodes[org[h], 0]
            )
    nxt = next_half_edges(org, dst, ang, nodes.shape[0])
    face, first, area = walk_cycles(nxt, nodes, org, dst)
    return org, dst, nxt, face, first, area


@jit
def _count_components(face, num_faces):
    """Connected parts of the graph, via the faces (planar_graph._face_components)."""
    lab = label_components(num_faces, face[0::2].copy(), face[1::2].copy())
    count = 0
    for f in range(num_faces):
        if lab[f] == f:
            count += 1
    return count


@jit
def _sees(px, py, ox, oy, theta, r, q):
    """ScanRing.sees for one point (ring theta, r, q)."""
    n = theta.size
    if n < 2:
        return False
    relx, rely = px - ox, py - oy
    phi = np.arctan2(rely, relx)
    phi = theta[0] + np.mod(phi - theta[0], _TWO_PI)
    if not (phi <= theta[n - 1] and np.hypot(relx, rely) > 0):
        return False
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if phi < theta[mid]:
            hi = mid
        else:
            lo = mid + 1
    k = min(max(lo - 1, 0), n - 2)
    ax, ay, bx, by = q[k, 0], q[k, 1], q[k + 1, 0], q[k + 1, 1]
    side = (bx - ax) * (rely - ay) - (by - ay) * (relx - ax)
    return side > 0 and r[k] > 0 and r[k + 1] > 0


@jit
def _point_in_polygon(x, y, poly):
    k = poly.shape[0]
    count = 0
    for e in range(k):
        ax, ay = poly[e, 0], poly[e, 1]
        f = e + 1 if e + 1 < k else 0
        bx, by = poly[f, 0], poly[f, 1]
        dy = by - ay
        xint = ax + (y - ay) * (bx - ax) / (1.0 if dy == 0 else dy)
        if ((ay > y) != (by > y)) and x < xint:
            count += 1
    return count % 2 == 1


@jit
def _ring_output(nodes, org, nxt, h0, eps):
    """occlusion_compute._ring_output of the face whose first half-edge is h0."""
    hes = cycle(h0, nxt)
    n = hes.size
    ids = np.empty(n, np.int64)
    low = org[hes[0]]
    for k in range(n):
        ids[k] = org[hes[k]]
        low = min(low, ids[k])
    s0 = -1
    for s in range(n):
        if ids[s] != low:
            continue
        if s0 < 0:
            s0 = s
            continue
        # The lexicographically smaller rotation wins (ties keep the first).
        for k in range(n):
            a, b = ids[(s + k) % n], ids[(s0 + k) % n]
            if a != b:
                if a < b:
                    s0 = s
                break
    ring = np.empty((n, 2))
    for k in range(n):
        v = ids[(s0 + k) % n]
        ring[k, 0], ring[k, 1] = nodes[v, 0], nodes[v, 1]
    return drop_straight_vertices(ring, eps)


@jit
def _empty_result(status, flags, num_nodes, num_faces):
    return (
        status,
        flags,
        num_nodes,
        num_faces,
        np.zeros((0, 2)),
        np.zeros(1, np.int64),
        np.zeros(0, np.int64),
        np.zeros(0),
    )


@jit
def scan_regions(
    beam_offsets,
    origins,
    max_ranges,
    theta,
    u,
    r_box,
    r_bg,
    kept_bg,
    ranges,
    poly,
    eps,
    tol,
    max_span,
    area_p,
    min_region_area,
    static_kind,
    dynamic_kind,
):
    """The occluded regions of one set of current scans.

    Per scanner s, beams beam_offsets[s]:beam_offsets[s + 1] of the stacked
    arrays: bearings theta, unit directions u, working-box ranges r_box, the
    reduced background ring's range at every beam r_bg and its kept beams
    kept_bg, and the current ranges (raw: +inf, NaN and the like as in a
    ScannerView). Returns (status, flags, num_nodes, num_faces, xy, offsets,
    kinds, areas): region i is xy[offsets[i]:offsets[i + 1]] (counter-clockwise)
    of kind kinds[i] and area areas[i], the static regions first, each kind in
    the order of systems/occlusion_compute.py.
    """
    num_scanners = origins.shape[0]
    num_beams = theta.size
    area_eps = 100.0 * eps * eps
    flags = 0
    # Step 1-2: the current rings (relative to the background) and the background rings.
    ring_offsets = np.zeros(2 * num_scanners + 1, np.int64)
    ring_theta = np.empty(2 * num_beams)
    ring_r = np.empty(2 * num_beams)
    ring_q = np.empty((2 * num_beams, 2))
    r_cur = np.empty(num_beams)
    at = 0
    for s in range(num_scanners):
        a, b = beam_offsets[s], beam_offsets[s + 1]
        n = b - a
        if _current_ranges(ranges[a:b], max_ranges[s], r_box[a:b], r_bg[a:b], tol, eps, r_cur[a:b]):
            flags |= FLAG_UNKNOWN_BEAMS
        rc = r_cur[a:b]
        same = np.empty(n, np.bool_)
        for i in range(n):
            same[i] = rc[i] >= r_bg[a + i] - tol
        forced = np.empty(n, np.bool_)
        for i in range(n):
            neighbour = (i > 0 and not same[i - 1]) or (i < n - 1 and not same[i + 1])
            forced[i] = kept_bg[a + i] or (same[i] and neighbour)
        q = np.empty((n, 2))
        for i in range(n):
            q[i, 0] = rc[i] * u[a + i, 0]
            q[i, 1] = rc[i] * u[a + i, 1]
        kept = reduce_current(
            theta[a:b],
            rc,
            q,
            u[a:b],
            origins[s],
            poly,
            eps,
            tol,
            max_span,
            forced,
            same,
        )
        at += _store_ring(theta[a:b], rc, u[a:b], kept, ring_theta, ring_r, ring_q, at)
        ring_offsets[s + 1] = at
    for s in range(num_scanners):
        a, b = beam_offsets[s], beam_offsets[s + 1]
        at += _store_ring(
            theta[a:b], r_bg[a:b], u[a:b], kept_bg[a:b], ring_theta, ring_r, ring_q, at
        )
        ring_offsets[num_scanners + s + 1] = at
    # Step 3: the combined graph of all rings and the protected polygon.
    num_poly = poly.shape[0]
    seg = np.empty((at + 2 * num_scanners + num_poly, 4))
    count = 0
    for k in range(2 * num_scanners):
        s = k % num_scanners
        count = _ring_segments(
            origins[s, 0], origins[s, 1], ring_q, ring_offsets[k], ring_offsets[k + 1], seg, count
        )
    for e in range(num_poly):
        f = e + 1 if e + 1 < num_poly else 0
        seg[count, 0], seg[count, 1] = poly[e, 0], poly[e, 1]
        seg[count, 2], seg[count, 3] = poly[f, 0], poly[f, 1]
        count += 1
    seg = seg[:count]
    for i in range(count):
        for c in range(4):
            if not np.isfinite(seg[i, c]):
                return _empty_result(STATUS_EMPTY, flags, 0, 0)
    p, pq, d, length = unique_segments(seg, eps)
    if p.shape[0] == 0:
        return _empty_result(STATUS_EMPTY, flags, 0, 0)
    split_seg, split_t, split_xy = segment_splits(p, pq, d, length, eps)
    nodes, edges = node_graph(p, pq, split_seg, split_t, split_xy, eps)
    num_nodes = nodes.shape[0]
    if edges.shape[0] == 0:
        return _empty_result(STATUS_EMPTY, flags, num_nodes, 0)
    # Step 4: the faces (planar_graph.planar_faces without bridges).
    org, dst, nxt, face, first, area = _walk(nodes, edges)
    num_faces = first.size
    components = _count_components(face, num_faces)
    if num_nodes - edges.shape[0] + num_faces != 2 * components:
        return _empty_result(STATUS_GEOMETRY, flags, num_nodes, num_faces)
    if components > 1:
        return _empty_result(STATUS_BRIDGE, flags, num_nodes, num_faces)
    # Step 5: labels (occlusion_compute._label_faces).
    todo = np.empty(num_faces, np.bool_)
    any_todo = False
    for f in range(num_faces):
        todo[f] = area[f] > area_eps
        any_todo = any_todo or todo[f]
    if any_todo:
        points, found, todo = corner_points(nodes, org, dst, nxt, face, num_faces, todo, 4.0 * eps)
        for f in range(num_faces):
            if todo[f]:
                return _empty_result(STATUS_SCANLINE, flags, num_nodes, num_faces)
    else:
        points = np.zeros((num_faces, 2))
        found = np.zeros(num_faces, np.bool_)
    cls = np.zeros(num_faces, np.int64)
    area_in = 0.0
    for f in range(num_faces):
        if not found[f]:
            continue
        px, py = points[f, 0], points[f, 1]
        if not _point_in_polygon(px, py, poly):
            continue
        vis_bg = False
        for s in range(num_scanners):
            k = num_scanners + s
            a, b = ring_offsets[k], ring_offsets[k + 1]
            if _sees(
                px, py, origins[s, 0], origins[s, 1], ring_theta[a:b], ring_r[a:b], ring_q[a:b]
            ):
                vis_bg = True
                break
        if not vis_bg:
            cls[f] = static_kind
        else:
            vis_now = False
            for s in range(num_scanners):
                a, b = ring_offsets[s], ring_offsets[s + 1]
                if _sees(
                    px, py, origins[s, 0], origins[s, 1], ring_theta[a:b], ring_r[a:b], ring_q[a:b]
                ):
                    vis_now = True
                    break
            cls[f] = _VISIBLE if vis_now else dynamic_kind
        area_in += area[f]
    slack = 1e-7 * area_p + 1e3 * eps * eps
    area_open = 0.0
    for f in range(num_faces):
        if area[f] > area_eps and not found[f]:
            area_open += area[f]
    if area_in > area_p + slack or area_in + area_open < area_p - slack:
        return _empty_result(STATUS_GEOMETRY, flags, num_nodes, num_faces)
    # Degenerate faces (no checked interior point) take a neighbour's label.
    num_tiny = 0
    for f in range(num_faces):
        if not found[f] and area[f] > -area_eps:
            num_tiny += 1
    if num_tiny:
        flags |= FLAG_DEGENERATE_FACES
        tiny = np.empty(num_tiny, np.int64)
        known = np.empty(num_faces, np.bool_)
        k = 0
        for f in range(num_faces):
            known[f] = found[f] or area[f] <= -area_eps
            if not found[f] and area[f] > -area_eps:
                tiny[k] = f
                k += 1
        he_len = np.empty(org.size)
        for h in range(org.size):
            he_len[h] = np.hypot(
                nodes[dst[h], 0] - nodes[org[h], 0], nodes[dst[h], 1] - nodes[org[h], 1]
            )
        for _ in range(4):
            pending = np.empty(num_tiny, np.int64)
            num_pending = 0
            for f in tiny:
                if not known[f]:
                    pending[num_pending] = f
                    num_pending += 1
            if num_pending == 0:
                break
            for f in pending[:num_pending]:
                best, best_len = -1, -1.0
                for h in range(org.size):
                    if face[h] != f:
                        continue
                    nb = face[h ^ 1]
                    if known[nb] and nb != f and (best < 0 or he_len[h] > best_len):
                        best, best_len = nb, he_len[h]
                if best >= 0:
                    cls[f] = cls[best]
                    known[f] = True
    # Step 6: merge faces of one label (occlusion_compute._dissolve).
    num_edges = edges.shape[0]
    removed = np.empty(num_edges, np.bool_)
    num_removed = 0
    for e in range(num_edges):
        removed[e] = cls[face[2 * e]] == cls[face[2 * e + 1]]
        num_removed += removed[e]
    ra = np.empty(num_removed, np.int64)
    rb = np.empty(num_removed, np.int64)
    k = 0
    for e in range(num_edges):
        if removed[e]:
            ra[k], rb[k] = face[2 * e], face[2 * e + 1]
            k += 1
    region = label_components(num_faces, ra, rb) if num_removed else np.arange(num_faces)
    num_keep = num_edges - num_removed
    if num_keep == 0:
        return _empty_result(STATUS_OK, flags, num_nodes, num_faces)
    used = np.zeros(num_nodes, np.bool_)
    for e in range(num_edges):
        if not removed[e]:
            used[edges[e, 0]] = True
            used[edges[e, 1]] = True
    new_id = np.empty(num_nodes, np.int64)
    total = 0
    for v in range(num_nodes):
        new_id[v] = total
        if used[v]:
            total += 1
    nodes2 = np.empty((total, 2))
    for v in range(num_nodes):
        if used[v]:
            nodes2[new_id[v], 0], nodes2[new_id[v], 1] = nodes[v, 0], nodes[v, 1]
    edges2 = np.empty((num_keep, 2), np.int64)
    he_region = np.empty(2 * num_keep, np.int64)
    k = 0
    for e in range(num_edges):
        if not removed[e]:
            edges2[k, 0], edges2[k, 1] = new_id[edges[e, 0]], new_id[edges[e, 1]]
            he_region[2 * k] = region[face[2 * e]]
            he_region[2 * k + 1] = region[face[2 * e + 1]]
            k += 1
    org2, _, nxt2, face2, first2, area2 = _walk(nodes2, edges2)
    num_out = first2.size
    face_region = np.empty(num_out, np.int64)
    for c in range(num_out):
        face_region[c] = he_region[first2[c]]
    for h in range(org2.size):
        if he_region[h] < face_region[face2[h]]:
            return _empty_result(STATUS_GEOMETRY, flags, num_nodes, num_faces)
    region_area = np.zeros(num_faces)
    for f in range(num_faces):
        region_area[region[f]] += area[f] * (1.0 if area[f] > area_eps else 0.0)
    walk_area = np.zeros(num_faces)
    num_cycles = np.zeros(num_faces, np.int64)
    outer_of = np.full(num_faces, -1, np.int64)
    num_outer = np.zeros(num_faces, np.int64)
    for c in range(num_out):
        reg = face_region[c]
        walk_area[reg] += area2[c]
        num_cycles[reg] += 1
        if area2[c] > 0:
            num_outer[reg] += 1
            outer_of[reg] = c
    # The wanted regions, static ones first (each kind in region order).
    out_xy = np.empty((org2.size + 3, 2))
    out_offsets = np.zeros(num_faces + 1, np.int64)
    out_kinds = np.empty(num_faces, np.int64)
    out_areas = np.empty(num_faces)
    num_regions = 0
    dropped = False
    for reg in range(num_faces):
        if cls[reg] == _VISIBLE or region[reg] != reg or num_cycles[reg] == 0:
            continue
        reg_area = walk_area[reg]
        if abs(reg_area - region_area[reg]) > 1e-6 * max(1.0, abs(region_area[reg])):
            return _empty_result(STATUS_GEOMETRY, flags, num_nodes, num_faces)
    for kind in (static_kind, dynamic_kind):
        for reg in range(num_faces):
            if cls[reg] != kind or region[reg] != reg or num_cycles[reg] == 0:
                continue
            reg_area = walk_area[reg]
            if reg_area <= area_eps:
                continue
            if reg_area < min_region_area:
                dropped = True
                continue
            if num_outer[reg] != 1:
                return _empty_result(STATUS_GEOMETRY, flags, num_nodes, num_faces)
            if num_cycles[reg] > 1:
                return _empty_result(STATUS_KEYHOLE, flags, num_nodes, num_faces)
            ring = _ring_output(nodes2, org2, nxt2, first2[outer_of[reg]], eps)
            start = out_offsets[num_regions]
            for k in range(ring.shape[0]):
                out_xy[start + k, 0], out_xy[start + k, 1] = ring[k, 0], ring[k, 1]
            out_offsets[num_regions + 1] = start + ring.shape[0]
            out_kinds[num_regions] = kind
            out_areas[num_regions] = reg_area
            num_regions += 1
    if dropped:
        flags |= FLAG_SMALL_REGIONS_DROPPED
    return (
        STATUS_OK,
        flags,
        num_nodes,
        num_faces,
        out_xy[: out_offsets[num_regions]].copy(),
        out_offsets[: num_regions + 1].copy(),
        out_kinds[:num_regions].copy(),
        out_areas[:num_regions].copy(),
    )


@jit
def pack_regions(xy, offsets, kinds, max_regions, max_vertices, eps, stamp, headers, out):
    """occlusion_port.pack_occlusion_regions when no region needs fitting.

    headers: the lengths of the port's header and of each region's header
    (systems/formats.py: REGIONS_HEADER, REGION_HEADER).

    Writes the valid port vector into out and returns True when every region
    would pass occlusion_port.simplify_conservative unchanged (at least three
    vertices, none repeated consecutively, at most max_vertices, a clearly
    positive area) and there are at most max_regions; otherwise returns False
    and leaves the fitting to occlusion_port. The area test has a margin far
    above the rounding of any summation order, so its outcome is that of
    polygon2d.polygon_area.
    """
    count = kinds.size
    if count > max_regions:
        return False
    for i in range(count):
        a, b = offsets[i], offsets[i + 1]
        n = b - a
        if n < 3 or n > max_vertices:
            return False
        twice, scale = 0.0, 0.0
        for k in range(n):
            j = a + (k + 1) % n
            if xy[a + k, 0] == xy[j, 0] and xy[a + k, 1] == xy[j, 1]:
                return False
            t1, t2 = xy[a + k, 0] * xy[j, 1], xy[a + k, 1] * xy[j, 0]
            twice += t1 - t2
            scale += abs(t1) + abs(t2)
        if not 0.5 * twice > 1e-12 * scale + 2.0 * eps * eps:
            return False
    top, head = headers[0], headers[1]
    out[:] = 0.0
    out[0] = stamp  # [stamp, valid, count]
    out[1] = 1.0
    out[2] = count
    stride = head + 2 * max_vertices
    for i in range(count):
        row = top + i * stride
        a, b = offsets[i], offsets[i + 1]
        out[row] = 1.0  # [valid, kind, n_vertices]
        out[row + 1] = kinds[i]
        out[row + 2] = b - a
        for k in range(b - a):
            out[row + head + 2 * k] = xy[a + k, 0]
            out[row + head + 2 * k + 1] = xy[a + k, 1]
    return True


@jit
def _same(x, y):
    """x and y are the same number: equal with the same sign of zero (NaN never is)."""
    return x == y and (x != 0.0 or np.signbit(x) == np.signbit(y))


@jit
def same_scanner(angles_a, angles_b, origin_a, origin_b):
    """Whether two views have the same beam angles (same size) and origin, bit for bit."""
    if angles_a.size != angles_b.size:
        return False
    for i in range(angles_a.size):
        if not _same(angles_a[i], angles_b[i]):
            return False
    return _same(origin_a[0], origin_b[0]) and _same(origin_a[1], origin_b[1])


@jit
def same_values(a, b):
    """Whether two 1-D arrays are the same size and the same numbers bit for bit
    (NaN is never the same)."""
    if a.size != b.size:
        return False
    for i in range(a.size):
        if not _same(a[i], b[i]):
            return False
    return True
