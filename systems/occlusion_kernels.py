"""Compiled kernels of the occlusion computation (numba), and the switch between them.

Each kernel computes exactly what a numpy function of systems/planar_graph.py
or systems/occlusion_compute.py computes, with the same floating-point
operations in the same order, so the outputs are bit-identical; the numpy
functions stay as the reference (tests/test_occlusion_kernels.py checks the
two on randomised scenes). arctan2, mod, sin and cos are evaluated by numpy
before a kernel is called, so that no libm/SIMD difference can enter (the
kernels use only arithmetic, sqrt and hypot, which are correctly rounded or
the same libm call in both).

``enabled()`` says whether the numpy functions hand their work to the
kernels (the default); ``reference()`` is a context manager that runs the
numpy reference instead. Compilation is cached on disk (``cache=True``), so
only the first run on a machine pays for it.
"""

from systems.kernel_tools import enabled, reference
from systems.planar_graph_kernels import (
    cycle,
    label_components,
    next_half_edges,
    node_graph,
    segment_splits,
    unique_segments,
    walk_cycles,
)
from systems.ring_kernels import (
    corner_points,
    drop_straight_vertices,
    points_in_polygon,
    reduce_current,
    ring_sees,
)

__all__ = [
    "corner_points",
    "cycle",
    "drop_straight_vertices",
    "enabled",
    "label_components",
    "next_half_edges",
    "node_graph",
    "points_in_polygon",
    "reduce_current",
    "reference",
    "ring_sees",
    "segment_splits",
    "unique_segments",
    "walk_cycles",
]
