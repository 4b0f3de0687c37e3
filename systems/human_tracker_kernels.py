"""Compiled kernels of the laser tracker (numba): leg clustering.

``cluster_centres`` computes exactly what the numpy reference
(systems/human_tracker_legs.py: ``cluster_legs``) computes, with the same
floating-point operations in the same order, so the outputs are
bit-identical (tests/test_human_tracker.py checks them on random scans).
"""

import numpy as np

from systems.kernel_tools import jit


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
):
    """(leg centres (m, 2), points per leg (m,)) of cluster_legs, from its points."""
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
    for k in range(n):
        counts[label[k]] += 1.0
        sx[label[k]] += points[k, 0]
        sy[label[k]] += points[k, 1]
    m = 0
    for c in range(num):
        if counts[c] >= min_cluster_points:
            m += 1
    centres = np.empty((m, 2))
    out_counts = np.empty(m)
    j = 0
    for c in range(num):
        if counts[c] >= min_cluster_points:
            x, y = sx[c] / counts[c], sy[c] / counts[c]
            ax, ay = x - p_RS[0], y - p_RS[1]
            norm = max(np.hypot(ax, ay), 1e-12)
            ax, ay = ax / norm, ay / norm
            centres[j, 0] = x + leg_center_offset * ax
            centres[j, 1] = y + leg_center_offset * ay
            out_counts[j] = counts[c]
            j += 1
    return centres, out_counts
