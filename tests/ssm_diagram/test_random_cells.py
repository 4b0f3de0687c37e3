"""Random cells written at test time: boxes and cylinders in random poses, added to the cell by
model directives. Every beam of the simulated scanners (noise-free) must read the distance to
the nearest obstacle that its scan plane cuts, as computed here in closed form from the
obstacles' own numbers (exactly for a box; for a cylinder, no later than its circle and no
earlier than the circle PRISM wider), and the obstacles no plane cuts must be the ones
reported."""

import dataclasses as dc
import json
import math

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
import numpy as np

from ssm_diagram.models import cell_solids, scenario_models
from ssm_diagram.scenario import load_scenario
from systems.world.cell_obstacles import missed, scanner_polygons
from systems.world.laser_scanner import scan_rng, simulate_scan
from systems.world.laser_scanner_params import beam_angles
from tests.helpers.cell import nist_directives

EXACT = 1e-9  # m, a box's range: the same intersection in another order of operations
PRISM = 1e-3  # m, how far a cylinder's prism stands outside it (systems.world.cross_section)


def _floats(low: float, high: float):
    # SDFormat refuses subnormal numbers.
    return st.floats(low, high, allow_subnormal=False)


@st.composite
def obstacles(draw):
    count = draw(st.integers(1, 5))
    out = []
    for _ in range(count):
        kind = draw(st.sampled_from(["box", "cylinder"]))
        x, y = draw(_floats(-2.0, 2.0)), draw(_floats(-1.0, 3.0))
        z_min, height = draw(_floats(0.0, 0.6)), draw(_floats(0.1, 2.0))
        if kind == "box":
            size = (draw(_floats(0.05, 0.6)), draw(_floats(0.05, 0.6)))
            out.append(("box", x, y, z_min, height, size, draw(_floats(-math.pi, math.pi))))
        else:
            out.append(("cylinder", x, y, z_min, height, draw(_floats(0.03, 0.4)), 0.0))
    return out


def _sdf(items) -> str:
    links = []
    for k, (kind, x, y, z_min, height, size, yaw) in enumerate(items):
        if kind == "box":
            shape = f"<box><size>{size[0]!r} {size[1]!r} {height!r}</size></box>"
        else:
            shape = f"<cylinder><radius>{size!r}</radius><length>{height!r}</length></cylinder>"
        links.append(
            f'<link name="o{k}"><pose>{x!r} {y!r} {z_min + height / 2!r} 0 0 {yaw!r}</pose>'
            f'<collision name="o{k}"><geometry>{shape}</geometry></collision></link>'
            f'<joint name="w{k}" type="fixed"><parent>base</parent><child>o{k}</child></joint>'
        )
    return (
        '<?xml version="1.0"?><sdf version="1.9"><model name="random">'
        '<link name="base"/>' + "".join(links) + "</model></sdf>"
    )


def _hit(item, origin, direction) -> float:
    """The distance along the ray to one obstacle's section (inf if the ray misses it)."""
    kind, x, y, _, _, size, yaw = item
    rel = origin - np.array([x, y])
    if kind == "cylinder":
        b = rel @ direction
        c = rel @ rel - size * size
        disc = b * b - c
        if disc < 0.0:
            return math.inf
        t = -b - math.sqrt(disc)
        return t if t >= 0.0 else math.inf
    c, s = math.cos(yaw), math.sin(yaw)
    local_o = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
    local_d = np.array([c * direction[0] + s * direction[1], -s * direction[0] + c * direction[1]])
    half = 0.5 * np.asarray(size)
    t_in, t_out = -math.inf, math.inf
    for i in range(2):
        if abs(local_d[i]) < 1e-15:
            if abs(local_o[i]) > half[i]:
                return math.inf
            continue
        t1, t2 = sorted(((-half[i] - local_o[i]) / local_d[i], (half[i] - local_o[i]) / local_d[i]))
        t_in, t_out = max(t_in, t1), min(t_out, t2)
    return t_in if t_out >= t_in >= 0.0 else math.inf


def _cut(item, height: float) -> bool:
    _, _, _, z_min, extent, _, _ = item
    return z_min < height < z_min + extent


def _earliest_prism_hit(item, origin, direction) -> float:
    """Where the ray may first meet a cylinder's circumscribed prism: it lies within the
    circle of radius r + PRISM (inf if the ray passes outside that circle)."""
    _, x, y, _, _, radius, _ = item
    rel = np.array([x, y]) - origin
    along = rel @ direction
    across = rel @ rel - along * along
    dilated = (radius + PRISM) ** 2
    if along <= 0.0 or across > dilated:
        return math.inf
    return along - math.sqrt(dilated - across)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(obstacles())
def test_every_beam_reads_the_nearest_obstacle_of_a_random_cell(tmp_path_factory, items):
    scanners = load_scenario().tracker.scanners
    for params in scanners.values():
        origin = np.array([params.mount_x, params.mount_y])
        for item in items:  # no scanner stands inside an obstacle, or within 5 cm of one
            reach = math.hypot(*item[5]) / 2 if item[0] == "box" else item[5]
            assume(math.dist(origin, item[1:3]) > reach + 0.05)
    path = tmp_path_factory.mktemp("random_cell") / "random.sdf"
    path.write_text(_sdf(items))
    directives = [
        *nist_directives()[:2],  # the robot, on its rail; no workcell
        {"add_model": {"name": "random", "file": f"file://{path}"}},
        {"add_weld": {"parent": "world", "child": "random::base"}},
    ]
    scenario = load_scenario(overrides=json.dumps({"directives": directives}))
    solids = cell_solids(scenario_models(scenario))
    heights = [p.mount_z for p in scanners.values()]
    out_of_plane = {
        f"random::o{k}" for k, item in enumerate(items) if not any(_cut(item, h) for h in heights)
    }
    assert {s.name for s in missed(solids, heights)} == out_of_plane
    for params in scanners.values():
        quiet = dc.replace(params, range_noise_sigma=0.0, dropout_probability=0.0)
        polygons = scanner_polygons(solids, quiet)
        ranges = simulate_scan(quiet, np.zeros((0, 3)), polygons, scan_rng(0, 0))
        origin = np.array([quiet.mount_x, quiet.mount_y])
        cut = [item for item in items if _cut(item, quiet.mount_z)]
        for angle, sim in zip(quiet.mount_yaw + beam_angles(quiet), ranges, strict=True):
            direction = np.array([math.cos(angle), math.sin(angle)])
            true = min((_hit(item, origin, direction) for item in cut), default=math.inf)
            prisms = [_earliest_prism_hit(i, origin, direction) for i in cut if i[0] == "cylinder"]
            earliest = min([true, *prisms])
            if true > quiet.max_range:
                true = math.inf
            # Never through an obstacle, and never before its section (a cylinder's prism
            # stands at most PRISM outside it).
            assert sim <= true + EXACT, (angle, sim, true)
            assert sim >= earliest - EXACT or earliest > quiet.max_range, (angle, sim, earliest)
