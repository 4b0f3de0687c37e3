"""The Meshcat display of the laser tracker, headless (Meshcat on a free port)."""

import math
import re

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
import pytest

from experiments import cli
from experiments.browser.meshcat_replay import replayed_scene, shown
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.scenario_devices import LaserTracker
from systems import formats
from systems.display.tracking import ROOT, TrackingVisualizer, add_tracking_visualizer
from systems.world.laser_scanner_params import beam_angles
from systems.world.people import People, PersonConfig
from tests.helpers.laser_pipeline import add_laser_pipeline


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost", port=0))


def scanners(config: LaserTracker):
    return {name: (config.X_RS(name), beam_angles(p)) for name, p in config.scanners.items()}


def test_pools_exist_after_construction(meshcat):
    config = LaserTracker()
    vis = TrackingVisualizer(meshcat, scanners(config), max_objects=3, max_leg_clusters=4)
    for path in (
        "scanners/a",
        "scanners/b",
        "legs/0",
        "legs/3",
        "tracks/0/circle",
        "tracks/2/centre",
        "tracks/2/arrow/shaft/box",
        "tracks/2/arrow/head/cone",
    ):
        assert meshcat.HasPath(f"{ROOT}/{path}"), path
    assert not meshcat.HasPath(f"{ROOT}/tracks/3")
    assert vis.num_input_ports() == 2 * 2 + 3
    # The outline joins neighbouring background beams only.
    n = beam_angles(config.scanners["a"]).size
    ranges = np.full(n, np.inf)
    ranges[10:14] = 2.0
    ranges[100] = 3.0
    start, end = vis.outline_segments("a", ranges)
    assert start.shape == end.shape == (3, 3)


def test_short_simulation_publishes(meshcat):
    builder = DiagramBuilder()
    people = builder.AddNamedSystem(
        "people",
        People(
            [
                PersonConfig(
                    id=1,
                    kind="walker",
                    start_time=0.5,
                    waypoints=[[-1.5, 1.0], [1.5, 1.0]],
                    speeds=[1.0],
                    dwells=[0.0],
                )
            ]
        ),
    )
    config = LaserTracker()
    laser, _ = add_laser_pipeline(builder, config, people.GetOutputPort("legs"))
    vis = add_tracking_visualizer(builder, meshcat, config, laser)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    meshcat.StartRecording()
    simulator.AdvanceTo(1.5)
    meshcat.StopRecording()
    for path in ("scans/a", "scans/b", "foreground", "background/a", "background/b"):
        assert meshcat.HasPath(f"{ROOT}/{path}"), path
    tracker = diagram.GetSubsystemByName("tracker")
    _, healthy, rows = formats.unpack_tracks(
        tracker.GetOutputPort("tracked_objects").Eval(
            tracker.GetMyContextFromRoot(simulator.get_context())
        )
    )
    assert healthy and rows.shape[0] == 1
    # The walker's track sits in slot 0, shown, with a velocity arrow along +x.
    assert vis._last[(f"{ROOT}/tracks/0", "visible")] is True
    x, y, _ = vis._last[(f"{ROOT}/tracks/0", "transform")]
    assert abs(y - 1.0) < 0.1 and -1.0 < x < 0.0
    assert vis._last[(f"{ROOT}/tracks/0/arrow", "visible")] is True
    assert abs(vis._last[(f"{ROOT}/tracks/0/arrow", "transform")][2]) < 0.3
    assert vis._last[(f"{ROOT}/tracks/1", "visible")] is False
    assert any(vis._last.get((f"{ROOT}/legs/{i}", "visible")) for i in range(4))
    meshcat.PublishRecording()
    assert "tracking" in meshcat.StaticHtml()


def test_a_page_opened_mid_run_is_sent_the_tracking_display():
    """A page that connects mid-run is sent the laser display as it is then: the leg clusters
    and the track circle of a mannequin carried in through the north entrance after the
    background was recorded, at its place, and the occlusion regions: its own shadow, which
    the hidden set holds because it came in (read with the browser check's websocket
    client)."""
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    mannequin = (
        "{people: [{id: 1, kind: mannequin, start_time: 0.5, "
        "waypoints: [[0.0, 4.6], [0.0, 2.5]], speeds: [1.5], dwells: [0.0]}]}"
    )
    ssm = make_ssm_diagram(cli.scenario_arg("static_iso13855", mannequin), meshcat)
    simulator = ssm.create_simulator(record=True)
    simulator.AdvanceTo(3.0)
    meshcat.Flush()
    _, scene = replayed_scene(meshcat.web_url())
    legs = [p for p in scene if re.fullmatch(f"{ROOT}/legs/[0-9]+", p) and shown(scene, p)]
    assert len(legs) == 2, legs
    for path in legs:
        x, y, _ = scene[path]["translation"]
        assert math.hypot(x, y - 2.5) < 0.3, (path, x, y)
    circles = [p for p in scene if re.fullmatch(f"{ROOT}/tracks/[0-9]+/circle", p)]
    drawn = [p for p in circles if shown(scene, p)]
    assert len(drawn) == 1 and len(circles) == ssm.scenario.tracker.tracker.max_objects
    x, y, _ = scene[drawn[0].removesuffix("/circle")]["translation"]
    assert math.hypot(x, y - 2.5) < 0.3
    assert scene[drawn[0]]["scale"][0] > 0.1  # the track's radius, not the unit circle's 1 m
    assert any(shown(scene, p) for p in scene if p.startswith("/occlusion/regions/"))
