"""Independent cross-checks of the occlusion computation, for the tests.

``grid_occlusion`` samples the protected polygon on a regular grid. It uses the
nearest beam's raw range and no graph, so it shares no code path with
systems/occlusion_compute.py beyond the polygon inside test.
"""

import dataclasses as dc
import math

import numpy as np

from systems.occlusion_types import OcclusionParams, ScannerView
from systems.polygon2d import points_in_polygon


def points_visible(views, points) -> np.ndarray:
    """True where any scanner sees the point: inside its FOV and closer than the
    raw range of the nearest beam (+inf reads as max_range, NaN as unknown)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    visible = np.zeros(pts.shape[0], dtype=bool)
    for view in views:
        ang = view.angles
        if ang.size == 0:
            continue
        rel = pts - view.origin
        dist = np.hypot(rel[:, 0], rel[:, 1])
        phi = np.arctan2(rel[:, 1], rel[:, 0])
        phi = ang[0] + np.mod(phi - ang[0], 2 * math.pi)
        infov = phi <= ang[-1]
        k = np.clip(np.searchsorted(ang, phi), 1, max(ang.size - 1, 1))
        if ang.size > 1:
            k = np.where(np.abs(ang[k - 1] - phi) <= np.abs(ang[k] - phi), k - 1, k)
        else:
            k = np.zeros_like(k)
        r = np.where(np.isposinf(view.ranges), view.max_range, view.ranges)
        r = np.where(np.isnan(r), -np.inf, np.minimum(r, view.max_range))[k]
        visible |= infov & (dist > 0) & (dist < r)
    return visible


@dc.dataclass
class GridOcclusion:
    """Point-sampled occlusion on a regular grid over the protected polygon."""

    xs: np.ndarray
    ys: np.ndarray
    inside: np.ndarray  # (len(ys), len(xs)) bool
    static: np.ndarray
    dynamic: np.ndarray
    cell_area: float
    static_area: float
    dynamic_area: float


def grid_occlusion(
    views, background_views=None, params: OcclusionParams | None = None, resolution: float = 0.02
) -> GridOcclusion:
    """Samples cell centres: static = inside and not background-visible, dynamic
    = inside, background-visible and not visible now."""
    params = params if params is not None else OcclusionParams()
    poly = params.polygon()
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    xs = np.arange(lo[0] + resolution / 2, hi[0], resolution)
    ys = np.arange(lo[1] + resolution / 2, hi[1], resolution)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    inside = points_in_polygon(pts, poly)
    views = list(views)
    if background_views is None:
        background_views = [
            ScannerView(v.origin, v.angles, np.full(v.angles.size, np.inf), v.max_range)
            for v in views
        ]
    vis_bg = points_visible(background_views, pts)
    vis_now = points_visible(views, pts)
    static = inside & ~vis_bg
    dynamic = inside & vis_bg & ~vis_now
    cell = resolution * resolution
    shape = gx.shape
    return GridOcclusion(
        xs,
        ys,
        inside.reshape(shape),
        static.reshape(shape),
        dynamic.reshape(shape),
        cell,
        float(static.sum() * cell),
        float(dynamic.sum() * cell),
    )
