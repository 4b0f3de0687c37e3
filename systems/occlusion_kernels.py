"""Compiled kernels of the occlusion computation (numba), and the switch between them.

Each kernel computes exactly what a numpy function of systems/planar_graph.py
or systems/occlusion_compute.py computes, with the same floating-point
operations in the same order, so the outputs are bit-identical; the numpy
functions stay as the reference (tests/test_occlusion_kernels.py checks the
two on randomised scenes). Transcendental functions (arctan2, hypot in
vectorised form) are evaluated by numpy before a kernel is called, so that no
libm/SIMD difference can enter.

``enabled()`` says whether the numpy functions hand their work to the
kernels (the default); ``reference()`` is a context manager that runs the
numpy reference instead. Compilation is cached on disk (``cache=True``), so
only the first run on a machine pays for it.
"""

import contextlib

import numba
import numpy as np

_STATE = {"compiled": True}


def enabled() -> bool:
    """Whether the compiled kernels are in use."""
    return _STATE["compiled"]


@contextlib.contextmanager
def reference():
    """Runs the numpy reference code inside the block (for tests and benchmarks)."""
    previous = _STATE["compiled"]
    _STATE["compiled"] = False
    try:
        yield
    finally:
        _STATE["compiled"] = previous


_jit = numba.njit(cache=True, nogil=True)


# --------------------------------------------------------------------------
# planar_graph.node_segments: candidate pairs, crossings and touchings.


@_jit
def _candidate_pairs(lo, hi):
    num = lo.shape[0]
    order = np.argsort(lo[:, 0], kind="mergesort")
    xlo = lo[order, 0]
    end = np.searchsorted(xlo, hi[order, 0], side="right")
    total = 0
    for a in range(num):
        total += max(end[a] - a - 1, 0)
    pi = np.empty(total, np.int64)
    pj = np.empty(total, np.int64)
    k = 0
    for a in range(num):
        i = order[a]
        for b in range(a + 1, end[a]):
            j = order[b]
            if lo[i, 1] <= hi[j, 1] and lo[j, 1] <= hi[i, 1]:
                pi[k] = min(i, j)
                pj[k] = max(i, j)
                k += 1
    return pi[:k], pj[:k]


@_jit
def segment_splits(p, q, d, length, eps):
    """(seg, t, xy) of every cut, in the order of planar_graph's reference code."""
    lo = np.minimum(p, q) - eps
    hi = np.maximum(p, q) + eps
    ci, cj = _candidate_pairs(lo, hi)
    n = ci.size
    keep = np.zeros(n, np.bool_)
    for k in range(n):
        i, j = ci[k], cj[k]
        pix, piy, pjx, pjy = p[i, 0], p[i, 1], p[j, 0], p[j, 1]
        qix, qiy, qjx, qjy = q[i, 0], q[i, 1], q[j, 0], q[j, 1]
        dix, diy, djx, djy = d[i, 0], d[i, 1], d[j, 0], d[j, 1]
        e1, e2 = eps * length[i], eps * length[j]
        c1 = dix * (pjy - piy) - diy * (pjx - pix)
        c2 = dix * (qjy - piy) - diy * (qjx - pix)
        c3 = djx * (piy - pjy) - djy * (pix - pjx)
        c4 = djx * (qiy - pjy) - djy * (qix - pjx)
        apart = (((c1 > e1) and (c2 > e1)) or ((c1 < -e1) and (c2 < -e1))
                 or ((c3 > e2) and (c4 > e2)) or ((c3 < -e2) and (c4 < -e2)))
        shared = (((pix == pjx) and (piy == pjy)) or ((pix == qjx) and (piy == qjy))
                  or ((qix == pjx) and (qiy == pjy)) or ((qix == qjx) and (qiy == qjy)))
        collinear = ((abs(c1) <= e1) and (abs(c2) <= e1)) or (
            (abs(c3) <= e2) and (abs(c4) <= e2))
        keep[k] = not apart and not (shared and not collinear)
    ii = ci[keep]
    jj = cj[keep]
    m = ii.size
    out_seg = np.empty(6 * m, np.int64)
    out_t = np.empty(6 * m)
    out_xy = np.empty((6 * m, 2))
    cnt = 0
    # Proper crossings: first the i side of each, then the j side.
    pt = np.empty(m)
    ps = np.empty(m)
    px = np.empty((m, 2))
    proper = np.zeros(m, np.bool_)
    for k in range(m):
        i, j = ii[k], jj[k]
        l1, l2 = length[i], length[j]
        wx, wy = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]
        den = d[i, 0] * d[j, 1] - d[i, 1] * d[j, 0]
        parallel = abs(den) <= 1e-12 * l1 * l2
        safe = 1.0 if parallel else den
        t = (wx * d[j, 1] - wy * d[j, 0]) / safe
        s = (wx * d[i, 1] - wy * d[i, 0]) / safe
        if (not parallel and t * l1 > eps and (1 - t) * l1 > eps
                and s * l2 > eps and (1 - s) * l2 > eps):
            proper[k] = True
            pt[k], ps[k] = t, s
            px[k, 0] = p[i, 0] + t * d[i, 0]
            px[k, 1] = p[i, 1] + t * d[i, 1]
    for side in range(2):
        for k in range(m):
            if proper[k]:
                out_seg[cnt] = ii[k] if side == 0 else jj[k]
                out_t[cnt] = pt[k] if side == 0 else ps[k]
                out_xy[cnt, 0], out_xy[cnt, 1] = px[k, 0], px[k, 1]
                cnt += 1
    # End points lying on the other segment (T-junctions, overlaps).
    for case in range(4):
        for k in range(m):
            i, j = ii[k], jj[k]
            if case < 2:
                on, base, other = i, i, j
            else:
                on, base, other = j, j, i
            if case % 2 == 0:
                ex, ey = p[other, 0], p[other, 1]
            else:
                ex, ey = p[other, 0] + d[other, 0], p[other, 1] + d[other, 1]
            dx, dy, ln = d[base, 0], d[base, 1], length[base]
            rx, ry = ex - p[base, 0], ey - p[base, 1]
            dist = abs(dx * ry - dy * rx) / ln
            if dist <= eps:
                tt = (rx * dx + ry * dy) / (ln * ln)
                if tt * ln > eps and (1 - tt) * ln > eps:
                    out_seg[cnt] = on
                    out_t[cnt] = tt
                    out_xy[cnt, 0], out_xy[cnt, 1] = ex, ey
                    cnt += 1
    return out_seg[:cnt], out_t[:cnt], out_xy[:cnt]


# --------------------------------------------------------------------------
# planar_graph: the smallest-angle walk, its faces and connected parts.


@_jit
def next_half_edges(org, dst, ang, num_nodes):
    """nxt of planar_graph._next_half_edges (ang from numpy's arctan2)."""
    n = org.size
    by_angle = np.argsort(ang, kind="mergesort")
    # Stable counting sort by tail node: the same order as lexsort((ang, org)).
    start = np.zeros(num_nodes + 1, np.int64)
    for h in range(n):
        start[org[h] + 1] += 1
    for v in range(num_nodes):
        start[v + 1] += start[v]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for h in by_angle:
        v = org[h]
        order[fill[v]] = h
        fill[v] += 1
    pos = np.empty(n, np.int64)
    for k in range(n):
        pos[order[k]] = k
    nxt = np.empty(n, np.int64)
    for h in range(n):
        twin_pos = pos[h ^ 1]
        v = dst[h]
        prev = twin_pos - 1 if twin_pos > start[v] else start[v + 1] - 1
        nxt[h] = order[prev]
    return nxt


@_jit
def walk_cycles(nxt, nodes, org, dst):
    """(face per half-edge, first half-edge per face, signed area per face)."""
    n = nxt.size
    face = np.full(n, -1, np.int64)
    first = np.empty(n, np.int64)
    count = 0
    for h0 in range(n):
        if face[h0] >= 0:
            continue
        first[count] = h0
        h = h0
        while face[h] < 0:
            face[h] = count
            h = nxt[h]
        count += 1
    area = np.zeros(count)
    for h in range(n):
        a, b = org[h], dst[h]
        area[face[h]] += nodes[a, 0] * nodes[b, 1] - nodes[a, 1] * nodes[b, 0]
    return face, first[:count].copy(), 0.5 * area


@_jit
def cycle(first_half_edge, nxt):
    """The half-edges of one face in walk order."""
    n = 1
    h = nxt[first_half_edge]
    while h != first_half_edge:
        n += 1
        h = nxt[h]
    out = np.empty(n, np.int64)
    h = first_half_edge
    for k in range(n):
        out[k] = h
        h = nxt[h]
    return out


@_jit
def label_components(n, a, b):
    """The smallest member of each item's connected part (planar_graph.label_components)."""
    root = np.arange(n)
    for k in range(a.size):
        x, y = a[k], b[k]
        while root[x] != x:
            root[x] = root[root[x]]
            x = root[x]
        while root[y] != y:
            root[y] = root[root[y]]
            y = root[y]
        if x < y:
            root[y] = x
        elif y < x:
            root[x] = y
    for v in range(n):
        r = v
        while root[r] != r:
            r = root[r]
        root[v] = r
    return root


# --------------------------------------------------------------------------
# occlusion_compute._drop_straight_vertices.


@_jit
def drop_straight_vertices(ring, eps):
    """Removes vertices within eps of the chord between their neighbours (same passes)."""
    ring = ring.copy()
    while ring.shape[0] > 3:
        n = ring.shape[0]
        straight = np.zeros(n, np.bool_)
        any_straight = False
        for k in range(n):
            pk = k - 1 if k > 0 else n - 1
            nk = k + 1 if k < n - 1 else 0
            wx = ring[nk, 0] - ring[pk, 0]
            wy = ring[nk, 1] - ring[pk, 1]
            span = np.hypot(wx, wy)
            rx = ring[k, 0] - ring[pk, 0]
            ry = ring[k, 1] - ring[pk, 1]
            dist = abs(wx * ry - wy * rx) / (span if span > 0 else 1.0)
            ahead = rx * wx + ry * wy
            if span > 0 and dist <= eps and ahead > 0 and ahead < span * span:
                straight[k] = True
                any_straight = True
        if not any_straight:
            break
        pick = np.zeros(n, np.bool_)
        num_pick = 0
        first_pick, last_pick = -1, -1
        for k in range(n):
            if straight[k] and (k == 0 or not straight[k - 1]):
                pick[k] = True
                num_pick += 1
                if first_pick < 0:
                    first_pick = k
                last_pick = k
        if num_pick > 1 and first_pick == 0 and last_pick == n - 1:
            pick[n - 1] = False
            num_pick -= 1
        if n - num_pick < 3:
            break
        out = np.empty((n - num_pick, 2))
        m = 0
        for k in range(n):
            if not pick[k]:
                out[m, 0], out[m, 1] = ring[k, 0], ring[k, 1]
                m += 1
        ring = out
    return ring


# --------------------------------------------------------------------------
# polygon2d.points_in_polygon and planar_graph.interior_points.


@_jit
def points_in_polygon(pts, poly):
    """Even-odd inside test of (M, 2) points against one ring (polygon2d's reference)."""
    m, k = pts.shape[0], poly.shape[0]
    out = np.zeros(m, np.bool_)
    for i in range(m):
        x, y = pts[i, 0], pts[i, 1]
        count = 0
        for e in range(k):
            ax, ay = poly[e, 0], poly[e, 1]
            f = e + 1 if e + 1 < k else 0
            bx, by = poly[f, 0], poly[f, 1]
            dy = by - ay
            xint = ax + (y - ay) * (bx - ax) / (1.0 if dy == 0 else dy)
            if ((ay > y) != (by > y)) and x < xint:
                count += 1
        out[i] = count % 2 == 1
    return out


@_jit
def _point_segment_distance(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    len2 = dx * dx + dy * dy
    t = ((px - ax) * dx + (py - ay) * dy) / (len2 if len2 > 0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    return np.hypot(px - ax - t * dx, py - ay - t * dy)


@_jit
def corner_points(nodes, org, dst, nxt, face, num_faces, todo, min_dist):
    """The corner-triangle step of planar_graph.interior_points: (points, found, todo)."""
    n = org.size
    score = np.empty(n)
    cx = np.empty(n)
    cy = np.empty(n)
    for h in range(n):
        u, v, w = org[h], dst[h], dst[nxt[h]]
        ux, uy, vx, vy = nodes[u, 0], nodes[u, 1], nodes[v, 0], nodes[v, 1]
        wx, wy = nodes[w, 0], nodes[w, 1]
        turn = (vx - ux) * (wy - vy) - (vy - uy) * (wx - vx)
        score[h] = turn if turn > 0 else -np.inf
        cx[h] = (ux + vx + wx) / 3.0
        cy[h] = (uy + vy + wy) / 3.0
    by_score = np.argsort(-score, kind="mergesort")
    start = np.zeros(num_faces + 1, np.int64)
    for h in range(n):
        start[face[h] + 1] += 1
    for f in range(num_faces):
        start[f + 1] += start[f]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for h in by_score:
        f = face[h]
        order[fill[f]] = h
        fill[f] += 1
    points = np.zeros((num_faces, 2))
    found = np.zeros(num_faces, np.bool_)
    todo = todo.copy()
    for f in range(num_faces):
        if not todo[f]:
            continue
        for attempt in range(3):
            pick = start[f] + attempt
            if pick >= start[f + 1]:
                break
            chosen = order[pick]
            if not np.isfinite(score[chosen]):
                continue
            px, py = cx[chosen], cy[chosen]
            crossings = 0
            dmin = np.inf
            for k in range(start[f], start[f + 1]):
                h = order[k]
                ux, uy = nodes[org[h], 0], nodes[org[h], 1]
                vx, vy = nodes[dst[h], 0], nodes[dst[h], 1]
                dy = vy - uy
                xint = ux + (py - uy) * (vx - ux) / (1.0 if dy == 0 else dy)
                if ((uy > py) != (vy > py)) and px < xint:
                    crossings += 1
                dist = _point_segment_distance(px, py, ux, uy, vx, vy)
                if np.isnan(dist) or np.isnan(dmin):
                    dmin = np.nan
                elif dist < dmin:
                    dmin = dist
            if crossings % 2 == 1 and dmin > min_dist:
                points[f, 0], points[f, 1] = px, py
                found[f] = True
                todo[f] = False
                break
    return points, found, todo


# --------------------------------------------------------------------------
# occlusion_rings: the current scan's node reduction (_reduce with a background).


@_jit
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


@_jit
def _touches_polygon(ax1, ay1, ax2, ay2, poly, eps):
    """Whether segment a touches any edge of poly (polygon2d.segments_touch, one row)."""
    k = poly.shape[0]
    for e in range(k):
        bx1, by1 = poly[e, 0], poly[e, 1]
        f = e + 1 if e + 1 < k else 0
        bx2, by2 = poly[f, 0], poly[f, 1]
        dax, day = ax2 - ax1, ay2 - ay1
        dbx, dby = bx2 - bx1, by2 - by1
        o1 = dax * (by1 - ay1) - day * (bx1 - ax1)
        o2 = dax * (by2 - ay1) - day * (bx2 - ax1)
        o3 = dbx * (ay1 - by1) - dby * (ax1 - bx1)
        o4 = dbx * (ay2 - by1) - dby * (ax2 - bx1)
        if o1 * o2 < 0 and o3 * o4 < 0:
            return True
        if (_point_segment_distance(bx1, by1, ax1, ay1, ax2, ay2) <= eps
                or _point_segment_distance(bx2, by2, ax1, ay1, ax2, ay2) <= eps
                or _point_segment_distance(ax1, ay1, bx1, by1, bx2, by2) <= eps
                or _point_segment_distance(ax2, ay2, bx1, by1, bx2, by2) <= eps):
            return True
    return False


@_jit
def _locally_removable(theta, r, q, u, origin, poly, eps, tol, max_span, k):
    """occlusion_rings._locally_removable for one beam k."""
    ax, ay = q[k - 1, 0], q[k - 1, 1]
    bx, by = q[k + 1, 0], q[k + 1, 1]
    dx, dy = bx - ax, by - ay
    den = u[k, 0] * dy - u[k, 1] * dx
    rho = (ax * dy - ay * dx) / (den if den > 0 else np.nan)
    dev = r[k] - rho
    ok = dev >= -eps and dev <= tol
    if not ok and np.isfinite(dev):
        pax, pay = origin[0] + q[k - 1, 0], origin[1] + q[k - 1, 1]
        pbx, pby = origin[0] + q[k, 0], origin[1] + q[k, 1]
        pcx, pcy = origin[0] + q[k + 1, 0], origin[1] + q[k + 1, 1]
        if not (_point_in_polygon(pax, pay, poly) or _point_in_polygon(pbx, pby, poly)
                or _point_in_polygon(pcx, pcy, poly)):
            touch = (_touches_polygon(pax, pay, pbx, pby, poly, eps)
                     or _touches_polygon(pbx, pby, pcx, pcy, poly, eps)
                     or _touches_polygon(pcx, pcy, pax, pay, poly, eps))
            inside = False
            for v in range(poly.shape[0]):
                x, y = poly[v, 0], poly[v, 1]
                s1 = (pbx - pax) * (y - pay) - (pby - pay) * (x - pax)
                s2 = (pcx - pbx) * (y - pby) - (pcy - pby) * (x - pbx)
                s3 = (pax - pcx) * (y - pcy) - (pay - pcy) * (x - pcx)
                if (s1 > 0 and s2 > 0 and s3 > 0) or (s1 < 0 and s2 < 0 and s3 < 0):
                    inside = True
                    break
            ok = not touch and not inside
    return (ok and theta[k + 1] - theta[k - 1] <= max_span
            and r[k - 1] > 0 and r[k + 1] > 0 and r[k] > 0)


@_jit
def reduce_current(theta, r, q, u, origin, poly, eps, tol, max_span, forced, on_background):
    """occlusion_rings._reduce for a current scan (forced and on_background given)."""
    n = r.size
    keep = forced.copy()
    keep[0] = True
    keep[n - 1] = True
    for i in range(n):
        if r[i] <= 0:
            before = i > 0 and r[i - 1] <= 0
            if not before:
                keep[i] = True
        else:
            before = i > 0 and r[i - 1] <= 0
            after = i < n - 1 and r[i + 1] <= 0
            if before or after:
                keep[i] = True
    off = np.zeros(n + 1, np.int64)
    for i in range(n):
        off[i + 1] = off[i] + (0 if on_background[i] else 1)
    interior = np.zeros(n, np.bool_)
    any_long = False
    a = -1
    for b in range(n):
        if not keep[b]:
            continue
        if a >= 0 and b - a > 1 and not r[min(a + 1, n - 1)] <= 0 and off[b] - off[a + 1] > 0:
            any_long = True
            for i in range(a + 1, b):
                interior[i] = True
        a = b
    if not any_long:
        return keep
    cand = np.zeros(n, np.bool_)
    for i in range(n):
        if interior[i] and not keep[i]:
            cand[i] = _locally_removable(theta, r, q, u, origin, poly, eps, tol, max_span, i)
    even = np.zeros(n, np.bool_)
    for i in range(0, n, 2):
        even[i] = cand[i]
    out = np.empty(n, np.bool_)
    for i in range(n):
        odd = (cand[i] and not even[i] and not (i > 0 and even[i - 1])
               and not (i < n - 1 and even[i + 1]))
        out[i] = (keep[i] or interior[i]) and not (even[i] or odd)
    return out


@_jit
def ring_sees(theta, r, q, rel, phi):
    """occlusion_rings.ScanRing.sees after its bearings phi (numpy's arctan2 and mod)."""
    m, n = phi.size, theta.size
    out = np.zeros(m, np.bool_)
    for i in range(m):
        if not (phi[i] <= theta[n - 1] and np.hypot(rel[i, 0], rel[i, 1]) > 0):
            continue
        k = np.searchsorted(theta, phi[i], side="right") - 1
        k = min(max(k, 0), n - 2)
        ax, ay, bx, by = q[k, 0], q[k, 1], q[k + 1, 0], q[k + 1, 1]
        side = (bx - ax) * (rel[i, 1] - ay) - (by - ay) * (rel[i, 0] - ax)
        out[i] = side > 0 and r[k] > 0 and r[k + 1] > 0
    return out


# --------------------------------------------------------------------------
# planar_graph.node_segments after the cuts: merged nodes and the cut edges.


@_jit
def _find(root, x):
    while root[x] != x:
        root[x] = root[root[x]]
        x = root[x]
    return x


@_jit
def node_graph(p, q, split_seg, split_t, split_xy, eps):
    """(nodes, edges) of planar_graph.node_segments from the segments and their cuts.

    Points equal in both coordinates are one node; points within eps (squared
    distances against eps squared, as scipy's cKDTree.query_pairs) are merged
    transitively. A node is numbered, and placed, by its entry of lowest rank.
    """
    num = p.shape[0]
    n = 2 * num + split_seg.size
    ex = np.empty(n)
    ey = np.empty(n)
    eseg = np.empty(n, np.int64)
    et = np.empty(n)
    rank = np.empty(n, np.int64)
    for i in range(num):
        ex[i], ey[i], eseg[i], et[i], rank[i] = p[i, 0], p[i, 1], i, 0.0, 2 * i
        k = num + i
        ex[k], ey[k], eseg[k], et[k], rank[k] = q[i, 0], q[i, 1], i, 1.0, 2 * i + 1
    for s in range(split_seg.size):
        k = 2 * num + s
        ex[k], ey[k], eseg[k], et[k], rank[k] = (split_xy[s, 0], split_xy[s, 1], split_seg[s],
                                                 split_t[s], k)
    # Exact duplicates, then eps-close pairs (a sweep over x), merged by union-find.
    by_y = np.argsort(ey, kind="mergesort")
    order = by_y[np.argsort(ex[by_y], kind="mergesort")]
    root = np.arange(n)
    for a in range(1, n):
        i, j = order[a - 1], order[a]
        if ex[i] == ex[j] and ey[i] == ey[j]:
            ri, rj = _find(root, i), _find(root, j)
            if ri != rj:
                root[max(ri, rj)] = min(ri, rj)
    eps2 = eps * eps
    for a in range(n):
        i = order[a]
        for b in range(a + 1, n):
            j = order[b]
            dx = ex[j] - ex[i]
            if dx > 2.0 * eps:
                break
            dy = ey[j] - ey[i]
            if dx * dx + dy * dy <= eps2:
                ri, rj = _find(root, i), _find(root, j)
                if ri != rj:
                    root[max(ri, rj)] = min(ri, rj)
    big = np.iinfo(np.int64).max
    best = np.full(n, big, np.int64)
    cluster = np.empty(n, np.int64)
    for i in range(n):
        c = _find(root, i)
        cluster[i] = c
        best[c] = min(best[c], rank[i])
    # Entry of each rank, and nodes numbered by their lowest rank.
    entry_of_rank = np.empty(n, np.int64)
    for i in range(n):
        entry_of_rank[rank[i]] = i
    is_root = np.zeros(n, np.bool_)
    for i in range(n):
        is_root[cluster[i]] = True
    node_of_rank = np.full(n, -1, np.int64)
    for c in range(n):
        if is_root[c]:
            node_of_rank[best[c]] = 1
    num_nodes = 0
    for r in range(n):
        if node_of_rank[r] >= 0:
            node_of_rank[r] = num_nodes
            num_nodes += 1
    nodes = np.empty((num_nodes, 2))
    for r in range(n):
        if node_of_rank[r] >= 0:
            e = entry_of_rank[r]
            nodes[node_of_rank[r], 0], nodes[node_of_rank[r], 1] = ex[e], ey[e]
    ent_node = np.empty(n, np.int64)
    for i in range(n):
        ent_node[i] = node_of_rank[best[cluster[i]]]
    # Entries along each segment (lexsort((t, seg))), consecutive pairs become edges.
    by_t = np.argsort(et, kind="mergesort")
    start = np.zeros(num + 1, np.int64)
    for i in range(n):
        start[eseg[i] + 1] += 1
    for s in range(num):
        start[s + 1] += start[s]
    fill = start[:-1].copy()
    along = np.empty(n, np.int64)
    for i in by_t:
        along[fill[eseg[i]]] = i
        fill[eseg[i]] += 1
    lo = np.empty(n, np.int64)
    hi = np.empty(n, np.int64)
    m = 0
    for k in range(n - 1):
        i, j = along[k], along[k + 1]
        if eseg[i] != eseg[j]:
            continue
        a, b = ent_node[i], ent_node[j]
        if a != b:
            lo[m], hi[m] = min(a, b), max(a, b)
            m += 1
    if m == 0:
        return np.zeros((0, 2)), np.zeros((0, 2), np.int64)
    key = lo[:m] * (num_nodes + 1) + hi[:m]
    by_key = np.argsort(key, kind="mergesort")
    first = np.zeros(m, np.bool_)
    for k in range(m):
        if k == 0 or key[by_key[k]] != key[by_key[k - 1]]:
            first[by_key[k]] = True
    used = np.zeros(num_nodes, np.bool_)
    count = 0
    for k in range(m):
        if first[k]:
            used[lo[k]] = True
            used[hi[k]] = True
            count += 1
    new = np.empty(num_nodes, np.int64)
    total = 0
    for v in range(num_nodes):
        new[v] = total
        if used[v]:
            total += 1
    out_nodes = np.empty((total, 2))
    for v in range(num_nodes):
        if used[v]:
            out_nodes[new[v], 0], out_nodes[new[v], 1] = nodes[v, 0], nodes[v, 1]
    edges = np.empty((count, 2), np.int64)
    c = 0
    for k in range(m):
        if first[k]:
            edges[c, 0], edges[c, 1] = new[lo[k]], new[hi[k]]
            c += 1
    return out_nodes, edges
