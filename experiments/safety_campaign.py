"""ssm-campaign: a randomised safety campaign, many seeded random trials judged on contact.

Each trial is one experiments/scenario_generator.py scenario, run and judged like ssm-trial
(simulation ground truth). A *contact violation* is a sample with any robot point moving
faster than the verdict's moving_speed (0.02 m/s) while the distance is below the contact
threshold C_H + C_R, or a data gap where that cannot be excluded. The campaign passes with no
violation in any trial.

    python -m experiments.safety_campaign --count 200 --seed 1 --duration 12 --out DIR

writes DIR/campaign.json (one row per trial: seed, draws, verdict, violation samples, minimum
distance while moving, stops, stop fraction) and prints the count, the violations and the
lowest minimum distance while moving. Exit status 0 when there is no violation, 1 otherwise,
2 for bad arguments.
"""

import json
import logging
import math
from pathlib import Path
import sys
import time

from experiments import cli
from experiments.scenario_generator import generate
from experiments.trial import run_trial


def run_one(seed: int, duration: float, tracker: str = "oracle") -> dict:
    """Generates, runs and judges the trial of one seed."""
    generated = generate(seed, duration=duration, tracker=tracker)
    summary = run_trial(generated.scenario).summary
    detail = summary["verdict_detail"]
    return {
        "seed": seed,
        "draws": generated.draws,
        "verdict": summary["verdict"],
        "violation": summary["verdict"] != "pass",
        "n_violation_samples": detail["n_violation_samples"],
        "unresolved_gap": detail["unresolved_gap"],
        "min_distance_m": detail["min_distance"],
        "min_distance_while_moving_m": detail["min_distance_while_moving"],
        "contact_threshold_m": summary["contact_threshold_m"],
        "separation_m": summary["separation_m"],
        "stops": summary["stops"],
        "stop_issued_fraction": summary["stop_issued_fraction"],
        "sim_seconds": summary["sim_seconds"],
    }


def run_campaign(
    first_seed: int, count: int, duration: float, tracker: str = "oracle", progress=None
) -> dict:
    """count trials from seeds first_seed, first_seed + 1, ...; the campaign's report."""
    start = time.perf_counter()
    trials = []
    for seed in range(first_seed, first_seed + count):
        trials.append(run_one(seed, duration, tracker))
        if progress is not None:
            progress(trials[-1])
    moving = [
        t["min_distance_while_moving_m"]
        for t in trials
        if t["min_distance_while_moving_m"] is not None
        and math.isfinite(t["min_distance_while_moving_m"])
    ]
    lowest = min(moving) if moving else None
    return {
        "count": len(trials),
        "first_seed": first_seed,
        "duration_s": duration,
        "tracker": tracker,
        "violations": sum(t["violation"] for t in trials),
        "violating_seeds": [t["seed"] for t in trials if t["violation"]],
        "lowest_min_distance_while_moving_m": lowest,
        "seed_of_lowest": next(
            (t["seed"] for t in trials if t["min_distance_while_moving_m"] == lowest), None
        ),
        "wall_seconds": time.perf_counter() - start,
        "trials": trials,
    }


def build_parser() -> cli.Parser:
    parser = cli.Parser(prog="ssm-campaign", description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=200, help="number of random trials")
    parser.add_argument("--seed", type=int, default=1, help="the first seed")
    parser.add_argument("--duration", type=float, default=12.0, help="simulated s per trial")
    parser.add_argument(
        "--tracker",
        choices=("oracle", "laser"),
        default="oracle",
        help="ground-truth people, or the laser pipeline",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results/campaign"), help="directory for campaign.json"
    )
    return parser


def main(argv=None) -> int:
    """Console entry point."""
    return cli.main_of(build_parser(), _main, argv)


def _main(args) -> int:
    if args.count < 1:
        raise cli.UsageError(f"--count: must be >= 1, not {args.count}")
    if not (args.duration > 0 and math.isfinite(args.duration)):
        raise cli.UsageError(f"--duration: must be finite and > 0, not {args.duration}")
    if args.out.exists() and not args.out.is_dir():
        raise cli.UsageError(f"--out: {args.out} exists and is not a directory")
    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(message)s")
    with cli.progress(args.count, "campaign (trials)", quiet=args.quiet, unit="trial") as bar:

        def progress(trial):
            bar.update(1)
            if trial["violation"]:
                d = trial["min_distance_while_moving_m"]
                bar.write(
                    f"  seed {trial['seed']}: {trial['draws']['mode']} "
                    f"{trial['draws']['robot_speed_mps']:.2f} m/s, "
                    f"{len(trial['draws']['people'])} people: VIOLATION, min distance "
                    f"while moving {'n/a' if d is None else f'{d:.3f} m'}",
                    file=sys.stdout,
                )

        report = run_campaign(args.seed, args.count, args.duration, args.tracker, progress)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "campaign.json").write_text(json.dumps(report, indent=2, default=_json) + "\n")
    lowest = report["lowest_min_distance_while_moving_m"]
    print(
        f"{report['count']} trials ({report['tracker']} tracker, {args.duration:g} s each): "
        f"{report['violations']} contact violations; lowest min distance while moving "
        f"{'n/a' if lowest is None else f'{lowest:.3f} m'} (seed {report['seed_of_lowest']}); "
        f"outputs in {args.out.resolve()}"
    )
    return cli.EXIT_PASS if report["violations"] == 0 else cli.EXIT_FAIL


def _json(value):
    return None if isinstance(value, float) and not math.isfinite(value) else str(value)


if __name__ == "__main__":
    raise SystemExit(main())
