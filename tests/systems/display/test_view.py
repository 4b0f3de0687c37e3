"""What a Meshcat page opens on (systems.display.view): the camera framed on the cell, the legend
under the camera, and the scanners drawn once, where the scenario mounts them."""

import json
import math

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
import pytest

from experiments import cli
from experiments.browser.meshcat_replay import replayed_scene, shown
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.models import cell_solids, scenario_models
from ssm_diagram.ssm_core import view_box
from systems.display.ssm import CELL_BOX
from systems.display.tracking import ROOT as TRACKING_ROOT
from systems.display.view import (
    FRAMED_ASPECT,
    LEGEND_PATH,
    VERTICAL_FOV,
    framing_camera_pose,
    legend_gltf,
    legend_pose,
)

# Scanner b moved off its column and a third scanner c at the far side of the cell.
MOVED_AND_THIRD = (
    "{tracker: !LaserTracker {scanners: {b: {name: b, mount_x: 1.8, mount_y: -1.0, "
    "mount_z: 0.42, mount_yaw: 2.0, seed: 2}, c: {name: c, mount_x: 0.5, mount_y: 3.6, "
    "mount_z: 0.4, mount_yaw: -1.5707963, seed: 3}}, registration: {b: {x: 1.8, y: -1.0, "
    "yaw: 2.0}, c: {x: 0.5, y: 3.6, yaw: -1.5707963}}}}"
)


def view_angles(position, target, points) -> np.ndarray:
    """(tan horizontal, tan vertical) of each point as the camera at position sees it."""
    back = (position - target) / np.linalg.norm(position - target)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    offsets = np.asarray(points, float) - position
    depth = -(offsets @ back)
    return np.column_stack((offsets @ right / depth, offsets @ up / depth))


@pytest.mark.parametrize(
    "box", [CELL_BOX, ((-4.4, -2.0, 0.0), (4.4, 4.4, 3.2)), ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))]
)
def test_the_camera_frames_the_box_and_fills_the_view(box):
    position, target = framing_camera_pose(*box)
    corners = np.array(np.meshgrid(*zip(*box, strict=True), indexing="ij")).reshape(3, -1).T
    angles = np.abs(view_angles(position, target, corners))
    tan_v = math.tan(VERTICAL_FOV / 2)
    limits = np.array([tan_v * FRAMED_ASPECT, tan_v])
    assert np.all(angles <= limits), angles / limits  # every corner is in view
    # ...and the tightest corner is at the edge, less the 4 % margin: the box fills the view.
    assert np.max(angles / limits) == pytest.approx(0.96, abs=1e-9)
    assert np.allclose(target, np.mean(box, axis=0))
    assert position[2] > target[2]  # from above


def test_the_legend_is_a_self_contained_textured_rectangle():
    document = json.loads(legend_gltf(b"\x89PNG", size=(0.4, 0.16)))
    assert document["images"][0]["uri"].startswith("data:image/png;base64,")
    assert "KHR_materials_unlit" in document["materials"][0]["extensions"]
    position = document["accessors"][0]
    assert position["min"] == pytest.approx([-0.2, -0.08, 0.0])
    assert position["max"] == pytest.approx([0.2, 0.08, 0.0])
    # In the camera's frame, the legend is in front of it, in the upper left of the view.
    x, y, z = legend_pose().translation()
    assert z < 0 and x < 0 < y
    tan_v = math.tan(VERTICAL_FOV / 2)
    assert abs(y) / -z + 0.08 / -z < tan_v and abs(x) / -z + 0.2 / -z < tan_v * FRAMED_ASPECT


@pytest.fixture(scope="module")
def laser_scene():
    """What a page is sent by the diagram of a laser scenario with scanner b moved and a third
    scanner, and the scenario."""
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    scenario = cli.scenario_arg("static_iso13855", MOVED_AND_THIRD)
    ssm = make_ssm_diagram(scenario, meshcat)
    ssm.create_simulator().AdvanceTo(0.1)
    meshcat.Flush()
    _, scene = replayed_scene(meshcat.web_url())
    return scenario, scene


def test_each_scanner_is_drawn_once_where_the_scenario_mounts_it(laser_scene):
    scenario, scene = laser_scene
    drawn = {p.split("/")[3] for p in scene if p.startswith(f"{TRACKING_ROOT}/scanners/")}
    assert drawn == {"a", "b", "c"}
    for name, params in scenario.tracker.scanners.items():
        path = f"{TRACKING_ROOT}/scanners/{name}"
        assert scene[path]["translation"] == pytest.approx(
            [params.mount_x, params.mount_y, params.mount_z], abs=1e-3
        )
        assert shown(scene, f"{path}/body") and shown(scene, f"{path}/window")
    # The workcell model's own scanner bodies (at the columns) are not drawn.
    model = [p for p in scene if p.startswith("/drake/") and "scanner" in p and shown(scene, p)]
    assert model == []
    assert any(p.startswith("/drake/") and "column_a" in p and shown(scene, p) for p in scene)


def test_the_page_has_the_legend_and_frames_the_scenario(laser_scene):
    scenario, scene = laser_scene
    assert shown(scene, LEGEND_PATH)
    lower, upper = view_box(scenario, cell_solids(scenario_models(scenario)))
    # The box holds the columns, every scanner and the mannequin's approach with C_H.
    assert upper[2] == pytest.approx(3.2) and lower[2] == 0.0
    for params in scenario.tracker.scanners.values():
        assert np.all(lower[:2] <= [params.mount_x, params.mount_y])
        assert np.all([params.mount_x, params.mount_y] <= upper[:2])
    far = max(y for person in scenario.people for _, y in person.waypoints)
    assert upper[1] == pytest.approx(far + scenario.ssm.human_margin)
