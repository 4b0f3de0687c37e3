"""The compiled occlusion kernels against the numpy reference: bit-identical outputs."""

import math

import numpy as np
import pytest

from systems import occlusion_kernels as kernels
from systems.occlusion_compute import _drop_straight_vertices, compute_occlusion
from systems.occlusion_port import pack_occlusion_result
from systems.occlusion_rings import OcclusionCache
from systems.occlusion_types import OcclusionParams, ScannerView
from systems.planar_graph import label_components, node_segments, planar_faces, walk_faces


def _cast(origin, angles, circles, walls, max_range):
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    best = np.full(angles.size, np.inf)
    for cx, cy, cr in circles:
        w = np.array([cx, cy]) - origin
        b = u @ w
        disc = b * b - (w @ w - cr * cr)
        t = b - np.sqrt(np.maximum(disc, 0.0))
        best = np.where((disc >= 0) & (t > 0), np.minimum(best, t), best)
    for (x1, y1), (x2, y2) in walls:
        a, d = np.array([x1, y1]) - origin, np.array([x2 - x1, y2 - y1])
        den = u[:, 0] * d[1] - u[:, 1] * d[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a[0] * d[1] - a[1] * d[0]) / den
            s = (a[0] * u[:, 1] - a[1] * u[:, 0]) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        best = np.where(hit, np.minimum(best, t), best)
    return np.where(best <= max_range, best, np.inf)


def _scene(rng):
    """A random protected polygon, background and current scans of 1-3 scanners."""
    center = rng.uniform(-1, 1, 2)
    k = int(rng.integers(3, 8))
    angles = np.linspace(0, 2 * math.pi, k, endpoint=False) + rng.uniform(0, math.pi / k, k)
    radii = rng.uniform(1.5, 3.5, angles.size)
    poly = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)]) + center
    params = OcclusionParams(
        protected_polygon=poly.tolist(), range_merge_tolerance=float(rng.choice([0.0, 0.05]))
    )
    static = [tuple(rng.uniform([-3, -3, 0.05], [3, 3, 0.4])) for _ in range(2)]
    people = [
        tuple(rng.uniform([-3, -3, 0.05], [3, 3, 0.3])) for _ in range(int(rng.integers(0, 7)))
    ]
    walls = [((-6, -6), (6, -6)), ((6, -6), (6, 6)), ((6, 6), (-6, 6))]
    views, backgrounds = [], []
    for _ in range(int(rng.integers(1, 4))):
        origin, yaw = rng.uniform(-4, 4, 2), rng.uniform(-math.pi, math.pi)
        beams = yaw + np.radians(np.linspace(-90, 90, int(rng.choice([181, 361]))))
        bg = _cast(origin, beams, static, walls, 8.0)
        now = _cast(origin, beams, static + people, walls, 8.0)
        now = now + rng.normal(0.0, float(rng.choice([0.0, 0.01])), now.size)
        if rng.random() < 0.3:  # unknown beams
            now[rng.integers(0, now.size, 5)] = np.nan
        backgrounds.append(ScannerView(origin, beams, bg, 8.0))
        views.append(ScannerView(origin, beams, now, 8.0))
    return views, backgrounds, params


def _assert_same(a, b):
    assert a.fallback == b.fallback and a.flags == b.flags
    assert (a.num_nodes, a.num_faces) == (b.num_nodes, b.num_faces)
    assert len(a.static) == len(b.static) and len(a.dynamic) == len(b.dynamic)
    for x, y in zip(a.static + a.dynamic, b.static + b.dynamic, strict=True):
        np.testing.assert_array_equal(x, y)
    assert a.static_areas == b.static_areas and a.dynamic_areas == b.dynamic_areas


@pytest.mark.parametrize("seed", range(8))
def test_compiled_occlusion_is_bit_identical_to_the_reference(seed):
    rng = np.random.default_rng(seed)
    for _ in range(6):
        views, backgrounds, params = _scene(rng)
        compiled = compute_occlusion(views, backgrounds, params, cache=OcclusionCache())
        with kernels.reference():
            assert not kernels.enabled()
            expected = compute_occlusion(views, backgrounds, params, cache=OcclusionCache())
        assert kernels.enabled()
        _assert_same(compiled, expected)
        np.testing.assert_array_equal(
            pack_occlusion_result(1.0, compiled, params),
            pack_occlusion_result(1.0, expected, params),
        )


def _random_segments(rng, n):
    """Segments with crossings, shared end points, T-junctions and collinear overlaps."""
    pts = rng.integers(0, 6, (n, 4)).astype(float) * 0.5  # on a grid: many touchings
    pts[: n // 2] += rng.normal(0, 1e-3, (n // 2, 4)) * (rng.random((n // 2, 1)) < 0.5)
    return pts


def test_graph_kernels_match_the_reference_on_random_segments():
    rng = np.random.default_rng(7)
    for _ in range(40):
        seg = _random_segments(rng, int(rng.integers(2, 40)))
        eps = float(rng.choice([1e-9, 1e-6, 1e-3]))
        nodes, edges = node_segments(seg, eps)
        with kernels.reference():
            nodes_ref, edges_ref = node_segments(seg, eps)
            faces_ref = walk_faces(nodes_ref, edges_ref)
        np.testing.assert_array_equal(nodes, nodes_ref)
        np.testing.assert_array_equal(edges, edges_ref)
        if edges.shape[0] == 0:
            continue
        faces = walk_faces(nodes, edges)
        for name in ("org", "dst", "nxt", "face", "first", "area"):
            np.testing.assert_array_equal(getattr(faces, name), getattr(faces_ref, name))
        for f in range(faces.first.size):
            assert list(faces.cycle(f)) == list(faces_ref.cycle(f))
        try:
            bridged = planar_faces(nodes, edges, eps)
        except RuntimeError:
            continue
        with kernels.reference():
            bridged_ref = planar_faces(nodes, edges, eps)
        np.testing.assert_array_equal(bridged.edges, bridged_ref.edges)
        np.testing.assert_array_equal(bridged.face, bridged_ref.face)


def test_component_labels_and_straight_vertices_match_the_reference():
    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(1, 60))
        m = int(rng.integers(0, 80))
        a, b = rng.integers(0, n, m), rng.integers(0, n, m)
        with kernels.reference():
            expected = label_components(n, a, b)
        np.testing.assert_array_equal(label_components(n, a, b), expected)
        # Rings with collinear runs (points on a coarse grid, some nudged).
        k = int(rng.integers(3, 30))
        t = np.sort(rng.uniform(0, 2 * math.pi, k))
        ring = np.round(np.column_stack([np.cos(t), np.sin(t)]) * 4) / 4
        ring += rng.normal(0, 1e-7, ring.shape) * (rng.random((k, 1)) < 0.3)
        eps = float(rng.choice([1e-9, 1e-6]))
        with kernels.reference():
            expected = _drop_straight_vertices(ring, eps)
        np.testing.assert_array_equal(_drop_straight_vertices(ring, eps), expected)
