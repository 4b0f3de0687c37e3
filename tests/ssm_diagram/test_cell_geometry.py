"""The cell's obstacles come from its model files: a pillar added to the cell's directives is
seen by the simulated scanners, the scanner emulators and the coverage check, and an object
above every scan plane is reported, not silently ignored (ssm_diagram.models.cell_solids)."""

import math

import numpy as np
from pydrake.systems.analysis import Simulator
import pytest

from hardware.emulation import EmulatedScene
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.models import cell_solids, scenario_models
from ssm_diagram.scenario import load_scenario
from systems import formats
from systems.world.laser_scanner_params import beam_angles
from tests.helpers.cell import directives_override

PILLAR_XY = (0.0, 2.0)
PILLAR_RADIUS = 0.15
EXTRAS = f"""<?xml version="1.0"?>
<sdf version="1.9">
  <model name="extras">
    <link name="base"/>
    <link name="pillar">
      <pose>{PILLAR_XY[0]} {PILLAR_XY[1]} 1.0 0 0 0</pose>
      <collision name="pillar">
        <geometry><cylinder><radius>{PILLAR_RADIUS}</radius><length>2.0</length></cylinder></geometry>
      </collision>
    </link>
    <joint name="pillar_weld" type="fixed"><parent>base</parent><child>pillar</child></joint>
    <link name="shelf">
      <pose>-1.0 2.5 1.5 0 0 0</pose>
      <collision name="shelf">
        <geometry><box><size>0.6 0.4 0.02</size></box></geometry>
      </collision>
    </link>
    <joint name="shelf_weld" type="fixed"><parent>base</parent><child>shelf</child></joint>
  </model>
</sdf>
"""


@pytest.fixture(scope="module")
def pillar_cell(tmp_path_factory) -> str:
    """An override that adds a model of a pillar and a shelf to the NIST cell's directives."""
    path = tmp_path_factory.mktemp("cell") / "extras.sdf"
    path.write_text(EXTRAS)
    return directives_override(
        extra=[
            {"add_model": {"name": "extras", "file": f"file://{path}"}},
            {"add_weld": {"parent": "world", "child": "extras::base"}},
        ]
    )


def _scenario(overrides: str = ""):
    scenario = load_scenario("track_column_occlusion", overrides or None)
    scenario.people = []
    return scenario


def _pillar_beam(params) -> tuple[int, float]:
    """The beam of scanner `params` nearest the bearing of the pillar's centre, and the range
    at which it meets the pillar."""
    dx, dy = PILLAR_XY[0] - params.mount_x, PILLAR_XY[1] - params.mount_y
    bearing = math.atan2(dy, dx) - params.mount_yaw
    angles = beam_angles(params)
    wrapped = np.angle(np.exp(1j * (angles - bearing)))
    index = int(np.argmin(np.abs(wrapped)))
    offset = math.hypot(dx, dy) * math.sin(wrapped[index])
    return index, math.hypot(dx, dy) * math.cos(wrapped[index]) - math.sqrt(
        PILLAR_RADIUS**2 - offset**2
    )


def _scans(scenario) -> dict[str, np.ndarray]:
    ssm = make_ssm_diagram(scenario)
    simulator = Simulator(ssm.diagram)
    simulator.AdvanceTo(0.2)
    scans = {}
    for name in scenario.tracker.scanners:
        scanner = ssm.diagram.GetSubsystemByName(f"laser_scanner_{name}")
        context = scanner.GetMyContextFromRoot(simulator.get_context())
        _, valid, ranges = formats.unpack_scan(scanner.GetOutputPort("scan").Eval(context))
        assert valid
        scans[name] = ranges
    return scans, ssm


def test_a_pillar_added_to_the_workcell_model_is_seen_by_the_simulated_scanners(pillar_cell):
    scenario = _scenario(pillar_cell)
    with_pillar, ssm = _scans(scenario)
    without, default = _scans(_scenario())
    for name, params in scenario.tracker.scanners.items():
        index, expected = _pillar_beam(params)
        assert with_pillar[name][index] == pytest.approx(expected, abs=0.05), name
        assert without[name][index] > expected + 1.0, name  # nothing there in the shipped cell
    # It shadows floor the shipped cell's scanners see, and the shelf above both planes is
    # reported (it is neither seen nor a shadow's cause).
    assert ssm.coverage.blind_area_m2 > default.coverage.blind_area_m2
    assert "extras::shelf" in ssm.coverage.unscanned
    assert "extras::pillar" not in ssm.coverage.unscanned
    assert "extras::shelf" not in default.coverage.unscanned


def test_the_scanner_emulator_sees_the_same_pillar(pillar_cell):
    scenario = _scenario(pillar_cell)
    scene = EmulatedScene([], solids=cell_solids(scenario_models(scenario)), room=None)
    for params in scenario.tracker.scanners.values():
        index, expected = _pillar_beam(params)
        assert scene.scan(params, 0.0, 0)[index] == pytest.approx(expected, abs=0.05)


THIRD_SCANNER = (
    "{tracker: !LaserTracker {scanners: {c: {name: c, mount_x: 3.2, mount_y: -0.05, "
    "mount_z: 0.40, mount_yaw: 3.1416, seed: 3}}}}"
)


def test_a_scanner_added_without_a_registration_is_registered_where_it_is_mounted():
    """A third scanner, placed where it sees into the wedge behind column B, needs no
    registration in simulation: the tracker takes it where it is mounted, and the blind area
    shrinks."""
    scenario = load_scenario("static_iso13855", THIRD_SCANNER)
    tracker = scenario.tracker
    assert sorted(tracker.scanners) == ["a", "b", "c"] and "c" not in tracker.registration
    X_RS = tracker.X_RS("c")
    assert (X_RS.x, X_RS.y) == (3.2, -0.05)
    assert math.remainder(X_RS.yaw - 3.1416, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert tracker.registration_errors() == {}
    three = make_ssm_diagram(scenario).coverage.blind_area_m2
    two = make_ssm_diagram(load_scenario("static_iso13855")).coverage.blind_area_m2
    assert three < two
