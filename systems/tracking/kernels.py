"""Compiled kernels of the laser tracker (numba): leg clustering, merging and pairing.

``cluster_centres`` computes exactly what the numpy reference
(systems.tracking.legs: ``cluster_legs``) computes, with the same
floating-point operations in the same order, so the outputs are
bit-identical (tests.systems.tracking.test_kernels checks them on random scans).
"""

import numpy as np

from systems.kernel_tools import argsort_stable, jit


@jit
def cluster_centres(
    points,
    beams,
    ranges,
    foreground,
    p_RS,
    min_cluster_points,
    max_beam_gap,
    cluster_jump_distance,
    max_leg_width,
    leg_center_offset,
    resolution,
    leg_min_width,
    leg_min_points_width,
):
    """(leg centres (m, 2), points per leg (m,)) of cluster_legs, from its points
    (with its leg_shape_ok when leg_min_width or leg_min_points_width is set)."""
    n = beams.size
    cumulative = np.zeros(ranges.size, np.int64)
    total = 0
    for i in range(ranges.size):
        if not foreground[i] and not np.isnan(ranges[i]):
            total += 1
        cumulative[i] = total
    label = np.zeros(n, np.int64)
    num = 1
    for k in range(1, n):
        gap = cumulative[beams[k]] - cumulative[beams[k - 1]]
        step = np.hypot(points[k, 0] - points[k - 1, 0], points[k, 1] - points[k - 1, 1])
        if gap > max_beam_gap or step > cluster_jump_distance:
            num += 1
        label[k] = num - 1
    first = np.empty(num, np.int64)
    last = np.empty(num, np.int64)
    for k in range(n):
        if k == 0 or label[k] != label[k - 1]:
            first[label[k]] = k
        last[label[k]] = k
    width = np.empty(num)
    cx = np.empty(num)
    cy = np.empty(num)
    split = False
    for c in range(num):
        cx[c] = points[last[c], 0] - points[first[c], 0]
        cy[c] = points[last[c], 1] - points[first[c], 1]
        width[c] = np.hypot(cx[c], cy[c])
        split = split or width[c] > max_leg_width
    if split:
        pieces = np.empty(num)
        scale = np.empty(num)
        top = -np.inf
        for c in range(num):
            pieces[c] = np.ceil(width[c] / max_leg_width)
            w = max(width[c], 1e-12)
            cx[c], cy[c] = cx[c] / w, cy[c] / w
            scale[c] = pieces[c] / w
            top = max(top, pieces[c])
        key_prev = -np.inf
        new_label = np.zeros(n, np.int64)
        count = 0
        for k in range(n):
            c = label[k]
            f = first[c]
            along = (points[k, 0] - points[f, 0]) * cx[c] + (points[k, 1] - points[f, 1]) * cy[c]
            piece = min(max(np.floor(along * scale[c]), 0.0), pieces[c] - 1)
            key = max(key_prev, c * (top + 1) + piece)
            if k > 0 and key != key_prev:
                count += 1
            new_label[k] = count
            key_prev = key
        label = new_label
        num = count + 1
    counts = np.zeros(num)
    sx = np.zeros(num)
    sy = np.zeros(num)
    start = np.empty(num, np.int64)
    stop = np.empty(num, np.int64)
    for k in range(n):
        counts[label[k]] += 1.0
        sx[label[k]] += points[k, 0]
        sy[label[k]] += points[k, 1]
        if k == 0 or label[k] != label[k - 1]:
            start[label[k]] = k
        stop[label[k]] = k
    shape = leg_min_width > 0 or leg_min_points_width > 0
    keep = np.zeros(num, np.bool_)
    m = 0
    for c in range(num):
        keep[c] = counts[c] >= min_cluster_points
        if keep[c] and shape:
            width = np.hypot(
                points[stop[c], 0] - points[start[c], 0], points[stop[c], 1] - points[start[c], 1]
            )
            distance = np.hypot(sx[c] / counts[c] - p_RS[0], sy[c] / counts[c] - p_RS[1])
            keep[c] = width >= leg_min_width and (
                counts[c] * distance * resolution >= leg_min_points_width
            )
        if keep[c]:
            m += 1
    centres = np.empty((m, 2))
    out_counts = np.empty(m)
    j = 0
    for c in range(num):
        if keep[c]:
            x, y = sx[c] / counts[c], sy[c] / counts[c]
            ax, ay = x - p_RS[0], y - p_RS[1]
            norm = max(np.hypot(ax, ay), 1e-12)
            ax, ay = ax / norm, ay / norm
            centres[j, 0] = x + leg_center_offset * ax
            centres[j, 1] = y + leg_center_offset * ay
            out_counts[j] = counts[c]
            j += 1
    return centres, out_counts


# The optimal assignment. ---------------------------------------------------


@jit
def _augmenting_path(cost, u, v, path, row4col, shortest, i, SR, SC, remaining):
    nc = cost.shape[1]
    min_val = 0.0
    num_remaining = nc
    for it in range(nc):
        remaining[it] = nc - it - 1
    SR[:] = False
    SC[:] = False
    shortest[:] = np.inf
    sink = -1
    while sink == -1:
        index = -1
        lowest = np.inf
        SR[i] = True
        for it in range(num_remaining):
            j = remaining[it]
            r = min_val + cost[i, j] - u[i] - v[j]
            if r < shortest[j]:
                path[j] = i
                shortest[j] = r
            if shortest[j] < lowest or (shortest[j] == lowest and row4col[j] == -1):
                lowest = shortest[j]
                index = it
        min_val = lowest
        if min_val == np.inf:
            return -1, min_val
        j = remaining[index]
        if row4col[j] == -1:
            sink = j
        else:
            i = row4col[j]
        SC[j] = True
        num_remaining -= 1
        remaining[index] = remaining[num_remaining]
    return sink, min_val


@jit
def linear_sum_assignment(cost):
    """(rows, cols) of ``scipy.optimize.linear_sum_assignment(cost)`` (minimise).

    The same shortest augmenting path algorithm (Crouse 2016) with the same
    operations, tie-breaking and output order as SciPy's implementation, so
    the assignment is the same one, ties included. cost must be finite.
    """
    nr, nc = cost.shape
    if nr == 0 or nc == 0:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    transpose = nc < nr
    if transpose:
        cost = cost.T.copy()
        nr, nc = nc, nr
    u = np.zeros(nr)
    v = np.zeros(nc)
    shortest = np.empty(nc)
    path = np.full(nc, -1, np.int64)
    col4row = np.full(nr, -1, np.int64)
    row4col = np.full(nc, -1, np.int64)
    SR = np.zeros(nr, np.bool_)
    SC = np.zeros(nc, np.bool_)
    remaining = np.empty(nc, np.int64)
    for cur in range(nr):
        sink, min_val = _augmenting_path(
            cost, u, v, path, row4col, shortest, cur, SR, SC, remaining
        )
        if sink < 0:
            raise ValueError("cost matrix is infeasible")
        u[cur] += min_val
        for i in range(nr):
            if SR[i] and i != cur:
                u[i] += min_val - shortest[col4row[i]]
        for j in range(nc):
            if SC[j]:
                v[j] -= min_val - shortest[j]
        j = sink
        while True:
            i = path[j]
            row4col[j] = i
            col4row[i], j = j, col4row[i]
            if i == cur:
                break
    rows = np.empty(nr, np.int64)
    cols = np.empty(nr, np.int64)
    if transpose:
        order = argsort_stable(col4row.astype(np.float64))
        for k in range(nr):
            rows[k] = col4row[order[k]]
            cols[k] = order[k]
    else:
        for k in range(nr):
            rows[k] = k
            cols[k] = col4row[k]
    return rows, cols


# Legs: merging across scanners and pairing into people. --------------------


@jit
def merge_legs_into(legs, weights, m, centres, counts, merge_distance, big_cost):
    """merge_legs' step for one scanner: merges centres (k, 2) into legs[:m].

    legs and weights have room for m + k rows; returns the new m.
    """
    k = centres.shape[0]
    if k == 0:
        return m
    if m == 0:
        for j in range(k):  # legs[:k] = centres, weights[:k] = counts (see track_step)
            legs[j, 0] = centres[j, 0]
            legs[j, 1] = centres[j, 1]
            weights[j] = counts[j]
        return k
    distance = np.empty((m, k))
    close = np.zeros((m, k), np.bool_)
    any_close = False
    for i in range(m):
        for j in range(k):
            distance[i, j] = np.hypot(legs[i, 0] - centres[j, 0], legs[i, 1] - centres[j, 1])
            close[i, j] = distance[i, j] <= merge_distance
            any_close = any_close or close[i, j]
    taken = np.zeros(k, np.bool_)
    if any_close:
        # np.where(close, distance, big_cost); numba's np.where broadcasts, and
        # compiling its shape checks' messages costs seconds.
        cost = np.empty((m, k))
        for i in range(m):
            for j in range(k):
                cost[i, j] = distance[i, j] if close[i, j] else big_cost
        rows, cols = linear_sum_assignment(cost)
        for a in range(rows.size):
            i, j = rows[a], cols[a]
            if not close[i, j]:
                continue
            total = weights[i] + counts[j]
            legs[i, 0] = (legs[i, 0] * weights[i] + centres[j, 0] * counts[j]) / total
            legs[i, 1] = (legs[i, 1] * weights[i] + centres[j, 1] * counts[j]) / total
            weights[i] = total
            taken[j] = True
    for j in range(k):
        if not taken[j]:
            legs[m, 0] = centres[j, 0]
            legs[m, 1] = centres[j, 1]
            weights[m] = counts[j]
            m += 1
    return m


@jit
def leg_owners_kernel(legs, tracks, gate):
    """leg_owners (systems.tracking.legs)."""
    n = legs.shape[0]
    owner = np.full(n, -1, np.int64)
    for i in range(n):
        best = np.inf
        for k in range(tracks.shape[0]):
            d = np.hypot(legs[i, 0] - tracks[k, 0], legs[i, 1] - tracks[k, 1])
            if d < best:
                best = d
                owner[i] = k
        if not best <= gate:
            owner[i] = -1
    return owner


@jit
def pair_legs_kernel(legs, pairing_distance, exact_component_size, tracks, gate, separation):
    """pair_legs (systems.tracking.legs) as (p, 2) rows (i, j), j = −1 alone."""
    n = legs.shape[0]
    out = np.empty((n, 2), np.int64)
    if n == 0:
        return out
    distance = np.empty((n, n))
    adjacent = np.zeros((n, n), np.bool_)
    for i in range(n):
        for j in range(n):
            distance[i, j] = np.hypot(legs[i, 0] - legs[j, 0], legs[i, 1] - legs[j, 1])
            adjacent[i, j] = i != j and distance[i, j] <= pairing_distance
    if separation > 0 and tracks.shape[0] > 1:
        # Track-guided: legs of two tracks at least `separation` apart never pair.
        owner = leg_owners_kernel(legs, tracks, gate)
        for i in range(n):
            for j in range(n):
                a, b = owner[i], owner[j]
                if (
                    a >= 0
                    and b >= 0
                    and np.hypot(tracks[a, 0] - tracks[b, 0], tracks[a, 1] - tracks[b, 1])
                    >= separation
                ):
                    adjacent[i, j] = False
    weight_base = 2.0 * pairing_distance
    component = np.full(n, -1, np.int64)
    members = np.empty(n, np.int64)
    stack = np.empty(n, np.int64)
    size = 1 << exact_component_size
    value = np.empty(size)
    partner = np.empty(size, np.int64)
    p = 0
    for seed in range(n):
        if component[seed] >= 0:
            continue
        k = 1
        members[0] = seed
        component[seed] = seed
        top = 1
        stack[0] = seed
        while top > 0:
            top -= 1
            i = stack[top]
            for j in range(n):
                if adjacent[i, j] and component[j] < 0:
                    component[j] = seed
                    members[k] = j
                    k += 1
                    stack[top] = j
                    top += 1
        if k == 1:
            out[p, 0], out[p, 1] = seed, -1
            p += 1
        elif k == 2:
            out[p, 0], out[p, 1] = members[0], members[1]
            p += 1
        elif k <= exact_component_size:
            # Bottom-up over the subsets (bit b = members[b]) of the memoised recursion.
            value[0] = 0.0
            for mask in range(1, 1 << k):
                low = 0
                while not (mask >> low) & 1:
                    low += 1
                rest = mask & ~(1 << low)
                best = value[rest]
                choice = -1
                i = members[low]
                for bit in range(k):
                    if (rest >> bit) & 1 and adjacent[i, members[bit]]:
                        candidate = value[rest & ~(1 << bit)] + (
                            weight_base - distance[i, members[bit]]
                        )
                        if candidate > best:
                            best = candidate
                            choice = bit
                value[mask] = best
                partner[mask] = choice
            mask = (1 << k) - 1
            while mask:
                low = 0
                while not (mask >> low) & 1:
                    low += 1
                bit = partner[mask]
                out[p, 0] = members[low]
                if bit < 0:
                    out[p, 1] = -1
                    mask &= ~(1 << low)
                else:
                    out[p, 1] = members[bit]
                    mask &= ~(1 << low) & ~(1 << bit)
                p += 1
        else:
            keys = np.empty(k * k)
            for a in range(k):
                for b in range(k):
                    keys[a * k + b] = distance[members[a], members[b]]
            order = argsort_stable(keys)
            used = np.zeros(k, np.bool_)
            for f in order:
                a, b = f // k, f % k
                if a < b and adjacent[members[a], members[b]] and not used[a] and not used[b]:
                    used[a] = used[b] = True
                    out[p, 0], out[p, 1] = members[a], members[b]
                    p += 1
            for a in range(k):
                if not used[a]:
                    out[p, 0], out[p, 1] = members[a], -1
                    p += 1
    return out[:p]


@jit
def detect_group(
    ranges,
    threshold,
    u_R,
    p_RS,
    offsets,
    resolutions,
    min_range,
    max_range,
    min_cluster_points,
    max_beam_gap,
    cluster_jump_distance,
    max_leg_width,
    leg_center_offset,
    leg_min_width,
    leg_min_points_width,
    leg_merge_distance,
    big_cost,
    pairing_distance,
    exact_component_size,
    region,
    region_margin,
    tracks,
    pairing_gate,
    pairing_separation,
):
    """LaserPersonTracker.detect for one group of scans, concatenated.

    ranges, threshold (the background's) and u_R (beam directions in R) hold
    the group's scanners one after the other, scanner s at
    offsets[s]:offsets[s + 1], with its origin p_RS[s] and beam spacing
    resolutions[s]. Returns (foreground
    points (B, 2), their number per scanner, legs (m, 2), people (p, 2),
    two-leg flags (p,)), as the numpy reference computes them. tracks,
    pairing_gate and pairing_separation guide the pairing (pair_legs_kernel).
    """
    num = p_RS.shape[0]
    total = ranges.size
    points = np.empty((total, 2))
    num_points = np.zeros(num, np.int64)
    legs = np.empty((total, 2))
    weights = np.empty(total)
    m = 0
    for s in range(num):
        lo, hi = offsets[s], offsets[s + 1]
        r = ranges[lo:hi]
        foreground = np.zeros(hi - lo, np.bool_)
        count = 0
        for b in range(hi - lo):
            if r[b] < threshold[lo + b] and r[b] >= min_range and r[b] <= max_range:
                foreground[b] = True
                count += 1
        beams = np.empty(count, np.int64)
        mine = points[lo : lo + count]
        k = 0
        for b in range(hi - lo):
            if foreground[b]:
                beams[k] = b
                mine[k, 0] = p_RS[s, 0] + r[b] * u_R[lo + b, 0]
                mine[k, 1] = p_RS[s, 1] + r[b] * u_R[lo + b, 1]
                k += 1
        num_points[s] = count
        if count < min_cluster_points:
            continue
        centres, counts = cluster_centres(
            mine,
            beams,
            r,
            foreground,
            p_RS[s],
            min_cluster_points,
            max_beam_gap,
            cluster_jump_distance,
            max_leg_width,
            leg_center_offset,
            resolutions[s],
            leg_min_width,
            leg_min_points_width,
        )
        m = merge_legs_into(legs, weights, m, centres, counts, leg_merge_distance, big_cost)
    legs = legs[:m].copy()
    pairs = pair_legs_kernel(
        legs, pairing_distance, exact_component_size, tracks, pairing_gate, pairing_separation
    )
    people = np.empty((pairs.shape[0], 2))
    pair = np.zeros(pairs.shape[0], np.bool_)
    q = 0
    for k in range(pairs.shape[0]):
        i, j = pairs[k, 0], pairs[k, 1]
        if j < 0:
            x, y = legs[i, 0], legs[i, 1]
        else:
            x = 0.5 * (legs[i, 0] + legs[j, 0])
            y = 0.5 * (legs[i, 1] + legs[j, 1])
        if (
            x >= region[0] - region_margin
            and x <= region[1] + region_margin
            and y >= region[2] - region_margin
            and y <= region[3] + region_margin
        ):
            people[q, 0], people[q, 1] = x, y
            pair[q] = j >= 0
            q += 1
    return points, num_points, legs, people[:q].copy(), pair[:q].copy()


@jit
def unknown_fraction(ranges, background, ready, min_range):
    """The fraction of _unknown_beams (LaserPersonTracker) in one scan."""
    count = 0
    for i in range(ranges.size):
        r = ranges[i]
        lost = ready and (np.isinf(r) or r < min_range) and np.isfinite(background[i])
        count += np.isnan(r) or lost
    return count / ranges.size
