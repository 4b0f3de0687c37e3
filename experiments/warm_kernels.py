"""Compiles the numba kernels into their on-disk cache (run once, by ``make``'s install step).

The first process on a machine that uses a compiled kernel compiles it; this
runs each kernel through the same code paths as a trial (the occlusion
computation, the laser tracker, the simulated scanners, the SSM controller,
the robot interface, the robot kinematics and circles, the people and the oracle
tracker), so that the first
``make test`` or ``make demo`` only loads them.
"""

import time

from experiments.bench import benchmark_occlusion, benchmark_tracker
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.scenario import load_scenario
from systems.laser_scanner import (
    LaserScannerParams,
    cast_rays_static,
    prepare_static_scene,
    scan_rng,
    simulate_scan,
)


def warm() -> float:
    """Runs every compiled kernel once; returns the seconds it took."""
    start = time.perf_counter()
    benchmark_occlusion(iterations=2)
    benchmark_occlusion(iterations=2, one_call=False)  # the path of the scenes it declines
    benchmark_tracker(2, num_ticks=4)
    params = LaserScannerParams()
    scene = prepare_static_scene(params, [[[1.0, 1.0], [2.0, 1.0], [2.0, 2.0]]])
    cast_rays_static(scene, [[1.0, 0.0, 0.1]], params.max_range)
    simulate_scan(params, [[1.0, 0.0, 0.1]], [], scan_rng(0, 0), scene)
    # The SSM controller's and the robot interface's kernels, in a short laser trial;
    # the kinematics', robot circles', people's and oracle tracker's in a short oracle trial.
    for name in ("static_iso13855", "static_iso13855_oracle"):
        ssm = make_ssm_diagram(load_scenario(name, "{duration: 0.5}"))
        ssm.create_simulator().AdvanceTo(0.5)
    return time.perf_counter() - start


def main() -> int:
    print(f"compiled kernels ready in {warm():.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
