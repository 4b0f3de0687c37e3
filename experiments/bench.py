"""ssm-bench: speed figures of the testbed, as JSON.

- the real-time factor of the static trial without Meshcat (oracle tracker),
  and of the same trial through the laser pipeline;
- the SSM controller's per-step cost for 1, 5 and 20 humans;
- the laser tracker's compute per scan (2 scanners x 361 beams) for 1, 5 and
  10 people, and the scanner ray casting per scan;
- the occlusion computation per scan, when that module is present.

Targets (from the issues) are printed next to the figures; nothing here
asserts: benchmarks measure, tests check behaviour.
"""

import argparse
import json
from pathlib import Path
import platform
import statistics
import time

import numpy as np

from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.scenario import load_scenario
from systems import formats
from systems.ssm_controller import SsmControllerCore, SsmControllerParams


def realtime_factor(scenario_name: str, overrides: str | None, duration: float) -> dict:
    """Simulated seconds per wall second of a trial (build excluded, no Meshcat)."""
    scenario = load_scenario(scenario_name, overrides)
    ssm = make_ssm_diagram(scenario)
    simulator = ssm.create_simulator()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    return {"scenario": scenario_name, "overrides": overrides, "sim_seconds": duration,
            "wall_seconds": wall, "realtime_factor": duration / wall}


def _random_inputs(num_humans: int, rng: np.random.Generator, t: float):
    rows = np.zeros((num_humans, formats.NUM_TRACK_FIELDS))
    rows[:, formats.TRACK["id"]] = np.arange(num_humans) + 1
    rows[:, [formats.TRACK["x"], formats.TRACK["y"]]] = rng.uniform(-3, 3, (num_humans, 2))
    rows[:, [formats.TRACK["vx"], formats.TRACK["vy"]]] = rng.normal(0, 1, (num_humans, 2))
    rows[:, formats.TRACK["radius"]] = 0.36
    rows[:, formats.TRACK["stamp"]] = t
    tracks = formats.pack_tracks(t, True, rows, max(num_humans, 1))
    circles = np.column_stack((rng.uniform(-1, 1, (4, 2)), rng.normal(0, 0.5, (4, 2)),
                               np.full(4, 0.25)))
    return tracks, formats.pack_robot_circles(t, True, circles)


def controller_step_cost(num_humans: int, steps: int = 2000, mode: str = "dynamic") -> dict:
    """Median and p99 cost of one SsmControllerCore.step, in microseconds."""
    core = SsmControllerCore(SsmControllerParams(mode=mode), max_objects=num_humans)
    rng = np.random.default_rng(0)
    samples = []
    for k in range(steps):
        t = 0.02 * k
        tracks, circles = _random_inputs(num_humans, rng, t)
        start = time.perf_counter()
        core.step(t, tracks, circles)
        samples.append((time.perf_counter() - start) * 1e6)
    return {"humans": num_humans, "mode": mode, "median_us": statistics.median(samples),
            "p99_us": float(np.percentile(samples, 99))}


def run(quick: bool = False) -> dict:
    """All figures."""
    duration = 10.0 if quick else 50.0
    report = {
        "machine": {"python": platform.python_version(), "processor": platform.processor(),
                    "machine": platform.machine()},
        "targets": {"realtime_factor_static_oracle": 50, "realtime_factor_laser": 20,
                    "tracker_median_ms": 2.0, "tracker_p99_ms": 5.0,
                    "occlusion_median_ms": 5.0},
    }
    report["realtime_factor"] = [
        realtime_factor("static_iso13855_oracle", None, duration),
        realtime_factor("static_iso13855", None, duration),
    ]
    report["ssm_controller_step"] = [controller_step_cost(n) for n in (1, 5, 20)]
    from systems.human_tracker import benchmark_tracker
    from systems.laser_scanner import benchmark_raycast

    report["tracker_per_scan"] = [{"people": n, **benchmark_tracker(n)} for n in (1, 5, 10)]
    report["raycast_per_scan"] = benchmark_raycast()
    try:
        from systems.occlusion import benchmark_occlusion
    except ImportError:
        pass
    else:
        report["occlusion_per_scan"] = benchmark_occlusion()
    return report


def main(argv=None) -> int:
    """Console entry point."""
    parser = argparse.ArgumentParser(prog="ssm-bench", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    parser.add_argument("--quick", action="store_true", help="10 s trials instead of 50 s")
    args = parser.parse_args(argv)
    report = run(quick=args.quick)
    text = json.dumps(report, indent=2, default=float)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
