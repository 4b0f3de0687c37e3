"""Occlusion detection (Appendix A) wired into the SSM diagram, end to end.

The hidden_approach geometry really hides the walker (ray casting); the laser
pipeline feeds the detector; the occlusion-aware SSM stops the robot before
the hidden walker is within the contact threshold and the unaware one does
not; and the Meshcat display draws Fig. 4's regions. Trials here are 8
simulated seconds each.
"""

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
import pytest

from experiments.trial import command as trial
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.models import cell_solids
from ssm_diagram.scenario import load_scenario
from ssm_diagram.scenario_devices import LaserTracker
from ssm_diagram.timing import timing_budget, tracker_stages
from systems.display.occlusion import (
    ROOT,
    OcclusionVisualizer,
    add_occlusion_visualizer,
    triangulate,
)
from systems.formats import DYNAMIC, STATIC, Command, StopReason
from systems.occlusion.compute import compute_occlusion
from systems.occlusion.planar.polygon import points_in_polygon, polygon_area
from systems.occlusion.port import pack_occlusion_regions
from systems.occlusion.types import OcclusionParams, ScannerView
from systems.ssm.virtual_humans import VIRTUAL_STATIC_ID
from systems.tracking.pipeline import LaserPersonTracker
from systems.world.cell_obstacles import scanner_polygons
from systems.world.laser_raycast import cast_rays
from systems.world.laser_scanner import scan_rng, simulate_scan
from systems.world.laser_scanner_params import beam_angles
from systems.world.people import People
from tests.helpers.laser_pipeline import add_laser_pipeline

SOLIDS = cell_solids()
NO_CIRCLES = np.zeros((0, 3))


def views(config: LaserTracker, ranges: dict) -> list:
    return [
        ScannerView([p.mount_x, p.mount_y], beam_angles(p) + p.mount_yaw, ranges[name], p.max_range)
        for name, p in config.scanners.items()
    ]


def exact_ranges(config: LaserTracker, circles=NO_CIRCLES) -> dict:
    return {
        name: cast_rays(
            [p.mount_x, p.mount_y],
            beam_angles(p) + p.mount_yaw,
            circles,
            scanner_polygons(SOLIDS, p),
            p.max_range,
        )
        for name, p in config.scanners.items()
    }


def recorded_background(config: LaserTracker, first_scan: int) -> dict:
    """The tracker's own background of the empty cell, from noisy scans."""
    tracker = LaserPersonTracker(
        {n: (config.X_RS(n), beam_angles(p)) for n, p in config.scanners.items()}, config.tracker
    )
    memory = tracker.new_memory()
    tracker.start_background(memory)
    for k in range(first_scan, first_scan + config.tracker.background_frames + 2):
        tracker.process(
            {
                n: (
                    k / 37.5,
                    True,
                    simulate_scan(p, NO_CIRCLES, scanner_polygons(SOLIDS, p), scan_rng(p.seed, k)),
                )
                for n, p in config.scanners.items()
            },
            memory,
        )
    return {name: memory.backgrounds[name].ranges.copy() for name in config.scanners}


# --- The hidden_approach geometry -----------------------------------------------------------


def test_hidden_walker_is_never_seen_and_stays_in_column_b_static_shadow():
    scenario = load_scenario("hidden_approach")
    config = scenario.tracker
    (walker,) = scenario.people
    people = People([walker])
    ssm = make_ssm_diagram(scenario)
    occlusion = OcclusionParams(protected_polygon=ssm.coverage.protected_polygon)
    exact = views(config, exact_ranges(config))
    shadows = compute_occlusion(exact, exact, occlusion).static
    assert len(shadows) == 2
    column_b = next(s for s in shadows if s[:, 0].mean() > 0)
    empty = exact_ranges(config)
    protected = occlusion.polygon()
    legs_inside = 0
    times = np.arange(walker.start_time, walker.start_time + 4.0, 0.01)
    for t in times:
        legs = people.legs_at(t)
        legs = legs[legs[:, 0] > 0.5][:, 1:4]
        assert legs.shape == (2, 3)
        # No beam of either scanner returns from a leg.
        seen = exact_ranges(config, legs)
        for name in config.scanners:
            assert np.array_equal(seen[name], empty[name]), (t, name)
        # Each leg inside the protected polygon is inside column B's static region. (The
        # region is exact at beam resolution only: between two beams its edge is a chord, so a
        # sliver of a leg's outline may poke out; a whole leg spans three beams.)
        inside = points_in_polygon(np.ascontiguousarray(legs[:, :2]), protected)
        assert np.all(points_in_polygon(legs[inside, :2], column_b)), t
        legs_inside += int(np.count_nonzero(inside))
    assert legs_inside > 300  # the walker does enter the protected area (the floor, x < 3.05)
    # It ends within the contact threshold of the base circle at rail_max.
    end = people.people_at(times[-1])[0, 2:4]
    contact = scenario.ssm.human_margin + scenario.ssm.robot_margin
    assert np.hypot(*(end - [scenario.interface.rail_max, 0.0])) < contact
    # The blind area (the columns' open shadows) is the one warning, and the scenario says why.
    (warning,) = ssm.warnings()
    assert "seen by no scanner" in warning and "(accepted: " in warning


# --- The diagram ----------------------------------------------------------------------------


def test_laser_tracking_adds_the_detector_beside_the_tracker():
    delays = {}

    def run(config):
        builder = DiagramBuilder()
        people = builder.AddNamedSystem("people", People([]))
        laser, links = add_laser_pipeline(
            builder, config, people.GetOutputPort("legs"), resolution=0.001
        )
        delays.clear()
        delays.update(links.latencies())
        return builder, laser

    config = LaserTracker()
    builder, laser = run(config)
    assert {
        "tracked_objects",
        "scans",
        "tracker",
        "occlusion_regions",
        "occlusion_detector",
    } <= set(laser)
    assert delays["occlusion_link"] == pytest.approx(config.tracker.processing_latency)
    detector = laser["occlusion_detector"]
    assert laser["occlusion_regions"].size() == detector.GetOutputPort("occlusion_regions").size()
    diagram = builder.Build()
    for name in config.scanners:  # the same scans and the tracker's background
        for port in (f"scan_{name}", f"background_ranges_{name}"):
            assert diagram.AreConnected(
                laser["scans"][name]
                if port.startswith("scan")
                else laser["tracker"].GetOutputPort(port),
                detector.GetInputPort(port),
            )
    # Disabled: no detector and no port; an extra latency adds a timing stage.
    off = LaserTracker(occlusion=OcclusionParams(enabled=False))
    _, laser = run(off)
    assert "occlusion_regions" not in laser and "occlusion_detector" not in laser
    assert len(tracker_stages(off)) == len(tracker_stages(config))
    late = LaserTracker(occlusion_latency=0.01)
    _, laser = run(late)
    assert delays["occlusion_link"] == pytest.approx(0.015)
    assert tracker_stages(late)[-1].seconds == 0.01
    scenario = load_scenario("static_iso13855")
    base = timing_budget(scenario)["human_path_s"]
    scenario.tracker = late
    assert timing_budget(scenario)["human_path_s"] > base + 0.01
    with pytest.raises(ValueError, match=r"tracker\.occlusion"):
        LaserTracker(occlusion=OcclusionParams(protected_polygon=[[0, 0], [1, 1]])).validate()


# --- The hidden_approach trials -------------------------------------------------------------


def run_logged(name: str):
    """Runs a shipped scenario; returns (scenario, summary, series, tracks log)."""
    scenario = load_scenario(name)

    def log_tracks(builder, ports):
        return LogVectorOutput(ports["tracked_objects"], builder, 0.05)

    ssm = make_ssm_diagram(scenario, prebuild_callback=log_tracks)
    simulator = ssm.create_simulator()
    simulator.AdvanceTo(scenario.duration)
    context = simulator.get_context()
    series = trial.analyse(scenario, ssm, trial.log_arrays(ssm, context))
    summary = trial.summarise(scenario, series, 1.0)
    tracks = ssm.extra.FindLog(context).data().T
    return scenario, summary, series, tracks, ssm, context


@pytest.fixture(scope="module")
def hidden_trials():
    return {name: run_logged(name) for name in ("hidden_approach", "hidden_approach_unaware")}


def test_hidden_approach_unaware_robot_runs_past_the_hidden_person(hidden_trials):
    scenario, summary, series, tracks, _, _ = hidden_trials["hidden_approach_unaware"]
    assert not scenario.ssm.occlusion_aware
    assert summary["verdict"] == "fail"
    assert summary["stops"] == 0
    contact = summary["contact_threshold_m"]
    assert summary["min_distance_m"] == pytest.approx(0.85, abs=0.02)
    moving_inside = (series["distance"] < contact) & (np.abs(series["tcp_velocity"]) > 0.1)
    assert moving_inside.any()
    assert np.all(tracks[:, 2] == 0)  # the tracker never saw anybody


def test_hidden_approach_aware_robot_stops_for_the_blind_spot(hidden_trials):
    scenario, summary, series, tracks, ssm, context = hidden_trials["hidden_approach"]
    assert scenario.ssm.occlusion_aware and scenario.ssm.mode == "static"
    # Safe: the robot never moved inside the contact threshold, and it stayed far from the
    # hidden person. But the blind spot's stop came before the person was within S of the
    # robot, and held it for the rest of the 8 s run, in which it completes no cycle: the run
    # shows the occlusion stop, not the robot moving near a person, so it is inconclusive.
    assert summary["verdict"] == "inconclusive", summary["verdict_detail"]
    assert summary["verdict_reasons"] == [
        "the robot never moved while a person was within S",
        (
            f"a stop was issued in {summary['stop_issued_fraction']:.1%} of the samples (more "
            "than max_stop_issued_fraction 90%)"
        ),
        "the robot completed no task cycle",
    ]
    assert summary["verdict_detail"]["n_violation_samples"] == 0
    assert not summary["verdict_detail"]["unresolved_gap"]
    assert summary["stops"] == 1
    assert summary["min_distance_m"] > summary["contact_threshold_m"] + 1.0
    assert summary["min_distance_while_moving_m"] > summary["pause_threshold_m"]
    assert np.all(tracks[:, 2] == 0)  # nobody tracked: the stop is the occlusion's
    reason = series["reason"]
    command = series["command"]
    first = int(np.argmax((command == Command.STOP) & (reason == StopReason.OCCLUSION)))
    assert first > 0 and np.all(command[first:] == Command.STOP)  # latched from then on
    assert set(np.unique(reason[first:])) <= {StopReason.OCCLUSION}
    # The base circle stopped short of S from column B's blind spot (its face at x = 2.35).
    rail = ssm.loggers["robot_state"].FindLog(context).data()[0]
    S = trial.pause_threshold_static(scenario)
    assert rail.max() < 2.35 - S + 0.25
    limiting = ssm.loggers["limiting_pair"].FindLog(context).data().T
    assert limiting[-1, 5] == VIRTUAL_STATIC_ID
    assert limiting[-1, 0] >= scenario.tracker.max_objects


# --- Meshcat --------------------------------------------------------------------------------


def test_triangulation_covers_convex_concave_and_keyhole_polygons():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    ell = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    # A 4 x 4 square with a 2 x 2 hole, joined by a doubled bridge edge.
    keyhole = np.array(
        [[0, 0], [4, 0], [4, 4], [0, 4], [0, 1], [1, 1], [1, 3], [3, 3], [3, 1], [1, 1], [0, 1]],
        float,
    )
    for polygon, area in ((square, 1.0), (ell, 3.0), (keyhole, 12.0), (ell[::-1], 3.0)):
        triangles = triangulate(polygon)
        assert triangles.shape == (polygon.shape[0] - 2, 3)
        total = sum(abs(polygon_area(polygon[t])) for t in triangles)
        assert total == pytest.approx(area)
        # No triangle lies outside (centroids inside the polygon).
        ccw = polygon if polygon_area(polygon) > 0 else polygon[::-1]
        centroids = polygon[triangles].mean(axis=1)
        assert np.all(points_in_polygon(centroids, ccw))


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost", port=0))


def test_visualizer_draws_static_yellow_and_dynamic_red_slots(meshcat):
    vis = OcclusionVisualizer(meshcat, 4, 8, publish_period=0.02)
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    two = pack_occlusion_regions(1.0, True, [(STATIC, square), (DYNAMIC, square + 2)], 4, 8)
    assert vis.draw(two) == 2
    for slot in (0, 1):
        for part in ("fill", "outline"):
            assert meshcat.HasPath(f"{ROOT}/regions/{slot}/{part}")
    assert not meshcat.HasPath(f"{ROOT}/regions/2")
    assert vis.draw(pack_occlusion_regions(1.1, True, [(STATIC, square)], 4, 8)) == 1
    static_only = OcclusionVisualizer(meshcat, 4, 8, publish_period=0.02, show_dynamic=False)
    assert static_only.draw(two) == 1


def test_add_occlusion_visualizer_publishes_in_a_simulation(meshcat):
    builder = DiagramBuilder()
    people = builder.AddNamedSystem("people", People([]))
    config = LaserTracker(
        occlusion=OcclusionParams(
            protected_polygon=[[-3.5, -1.25], [3.5, -1.25], [3.5, 3.5], [-3.5, 3.5]]
        )
    )
    laser, _ = add_laser_pipeline(builder, config, people.GetOutputPort("legs"))
    vis = add_occlusion_visualizer(builder, meshcat, config, laser)
    assert vis is not None
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.5)
    # After the background is recorded the columns' shadows are drawn (static, yellow).
    assert meshcat.HasPath(f"{ROOT}/regions/0/fill")
    assert meshcat.HasPath(f"{ROOT}/regions/1/fill")
    off = LaserTracker(occlusion=OcclusionParams(enabled=False))
    builder = DiagramBuilder()
    people = builder.AddNamedSystem("people", People([]))
    laser, _ = add_laser_pipeline(builder, off, people.GetOutputPort("legs"))
    assert add_occlusion_visualizer(builder, meshcat, off, laser) is None
