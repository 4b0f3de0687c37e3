"""Test helper: the simulated scanners and the laser tracker without a robot."""

from ssm_diagram.links import DelayLines
from ssm_diagram.models import cell_solids
from ssm_diagram.sim_devices import add_sim_scanners
from ssm_diagram.ssm_core import add_laser_tracker
from systems.occlusion.floor import Floor


def add_laser_pipeline(builder, config, legs, resolution: float = 0.004, solids=None):
    """Scanners → tracker (+ occlusion detector); returns (laser dict, delay lines).

    The dict has what the tracking and occlusion visualizers take: "tracker",
    "scans", "tracked_objects" and, with occlusion, "occlusion_detector" and
    "occlusion_regions". solids: the cell's (ssm_diagram.models.cell_solids; the default
    cell's when None).
    """
    links = DelayLines(builder, resolution)
    scans = add_sim_scanners(
        builder, config, legs, links, cell_solids() if solids is None else solids
    )
    # Without a robot there is no derived protected polygon: the whole open floor stands in.
    polygon = config.occlusion.protected_polygon or Floor().polygon().tolist()
    tracker, detector, ports = add_laser_tracker(
        builder, config, scans, links, protected_polygon=polygon
    )
    laser = {"tracker": tracker, "scans": scans, **ports}
    if detector is not None:
        laser["occlusion_detector"] = detector
    return laser, links
