"""ssm-campaign: randomised SSM trials x strategies on Dask, judged on contact and productivity.

Each trial is one seeded experiments.campaign.scenario_generator scenario (a scenario family, 1 to 3
people, the robot's task) under one strategy (experiments.campaign.trials: STRATEGIES), run
and judged like ssm-trial (simulation ground truth). A *contact violation* is a sample with any
robot point moving faster than the verdict's moving_speed (0.02 m/s) while the distance is
below the contact threshold C_H + C_R, or a data gap where that cannot be excluded.

    ssm-campaign --count 1000 --seed 1 --duration 30 --workers 2 --out DIR
    ssm-campaign --count 1000 --scheduler tcp://HOST:8786 --out DIR
    ssm-campaign report DIR

The first runs count seeds x the strategies on a LocalCluster of --workers processes (the
second on an existing Dask cluster) and writes DIR/trials.parquet, one row per trial (seed,
strategy, family, outside_envelope, verdict (pass, fail, inconclusive or error) and its
reasons, min distance while moving, margin, violation duration, cycles, throughput kept, idle
fraction, stops, wall time, error text), as the trials finish: a campaign run again on the same
DIR resumes where it stopped. ``report`` writes DIR/report.md, frontier.png and margins.png
(experiments.campaign.report).

Exit status 0 when no trial has a violation (verdict fail) or an error row, 1 otherwise (an
inconclusive trial is neither), 2 for bad usage.
"""

import logging
import math
from pathlib import Path
import sys

from experiments import cli
from experiments.campaign.report import group_stats, write_report
from experiments.campaign.run import CampaignSettings, run_campaign
from experiments.campaign.scenario_generator import OUTSIDE_SHARE
from experiments.campaign.store import read_results
from experiments.campaign.trials import STRATEGIES, VERDICT_ERROR, check_strategy
from hardware import command_line
from ssm_diagram.scenario import load_scenario


def build_parser() -> command_line.Parser:
    parser = command_line.Parser(
        prog="ssm-campaign",
        description=__doc__.splitlines()[0],
        epilog="ssm-campaign report RESULTS: the Markdown table and plots of a campaign",
    )
    parser.add_argument("--count", type=int, default=200, help="number of seeds")
    parser.add_argument("--seed", type=int, default=1, help="the first seed")
    parser.add_argument("--duration", type=float, default=30.0, help="simulated s per trial")
    cli.add_list_argument(
        parser,
        "--strategy",
        choices=tuple(STRATEGIES),
        default=None,
        metavar="NAME",
        help=f"the strategies to run, of {', '.join(STRATEGIES)} (default: all of them)",
    )
    parser.add_argument(
        "--tracker",
        choices=("oracle", "laser"),
        default="oracle",
        help="ground-truth people, or the laser pipeline",
    )
    parser.add_argument(
        "--scenario",
        default="",
        metavar="NAME|FILE",
        help="the scenario each trial starts from: its cell (directives, scanners, floor) and "
        "whatever the generator does not draw (default: the embedded NIST cell)",
    )
    cli.add_list_scenarios(parser)
    parser.add_argument(
        "--outside-share",
        type=float,
        default=OUTSIDE_SHARE,
        help="share of the seeds with a person faster than K_H (reported apart)",
    )
    parser.add_argument(
        "--workers", type=int, default=2, help="worker processes of the LocalCluster"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="an existing Dask scheduler (tcp://host:8786) instead of a LocalCluster",
    )
    parser.add_argument(
        "--retry-errors", action="store_true", help="on resume, run the error rows again"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results/campaign"), help="the campaign directory"
    )
    return parser


def build_report_parser() -> command_line.Parser:
    parser = command_line.Parser(
        prog="ssm-campaign report", description="the campaign's Markdown table and plots"
    )
    parser.add_argument("results", type=Path, help="a campaign directory or its trials.parquet")
    parser.add_argument(
        "--out", type=Path, default=None, help="directory for the report; None: RESULTS' own"
    )
    return parser


def main(argv=None) -> int:
    """Console entry point: a campaign, or `report RESULTS`."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["report"]:
        return command_line.main_of(build_report_parser(), _report, argv[1:])
    return command_line.main_of(build_parser(), _main, argv)


def _main(args) -> int:
    if args.count < 1:
        raise command_line.UsageError(f"--count: must be >= 1, not {args.count}")
    if not (args.duration > 0 and math.isfinite(args.duration)):
        raise command_line.UsageError(f"--duration: must be finite and > 0, not {args.duration}")
    if not 0.0 <= args.outside_share <= 1.0:
        raise command_line.UsageError(
            f"--outside-share: must be in [0, 1], not {args.outside_share}"
        )
    if args.workers < 1:
        raise command_line.UsageError(f"--workers: must be >= 1, not {args.workers}")
    if args.out.exists() and not args.out.is_dir():
        raise command_line.UsageError(f"--out: {args.out} exists and is not a directory")
    base = args.scenario
    if base and Path(base).is_file():
        base = str(Path(base).resolve())  # the workers may run elsewhere
    if base:
        try:
            load_scenario(base)
        except (OSError, ValueError) as error:
            raise command_line.UsageError(f"--scenario: {error}") from error
    names = args.strategy or list(STRATEGIES)
    strategies = {name: STRATEGIES[name] for name in dict.fromkeys(names)}
    for name, overrides in strategies.items():
        try:
            check_strategy(name, overrides, base)
        except ValueError as error:
            raise command_line.UsageError(str(error)) from error
    settings = CampaignSettings(
        duration=args.duration,
        tracker=args.tracker,
        outside_share=args.outside_share,
        strategies=strategies,
        scenario=base,
    )
    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(message)s")
    seeds = range(args.seed, args.seed + args.count)
    try:
        run = run_campaign(
            args.out,
            seeds,
            settings,
            workers=args.workers,
            scheduler=args.scheduler,
            retry_errors=args.retry_errors,
            quiet=args.quiet,
        )
    except ValueError as error:  # a directory holding another campaign
        raise command_line.UsageError(f"--out: {error}") from error
    rows = run.rows
    wanted = rows[rows["seed"].isin(list(seeds)) & rows["strategy"].isin(list(strategies))]
    print(
        f"{len(wanted)} trials ({run.ran} run now on {run.workers} workers in "
        f"{run.wall_seconds:.0f} s, {run.skipped} already done), {args.tracker} tracker, "
        f"{args.duration:g} s each"
    )
    for name in strategies:
        s = group_stats(wanted[wanted["strategy"] == name])
        kept = s["throughput_kept"][0]
        lowest = s["lowest_margin_m"]
        print(
            f"  {name}: {s['trials']} trials, {s['violations']} contact violations, "
            f"{s['inconclusive']} inconclusive, {s['errors']} errors; lowest margin "
            f"{'n/a' if not math.isfinite(lowest) else f'{lowest:.3f} m'}; throughput kept "
            f"{'n/a' if not math.isfinite(kept) else f'{kept:.1%}'}"
        )
    print(f"table in {(args.out / 'trials.parquet').resolve()}")
    bad = (
        wanted["violation"].fillna(False).astype(bool).any()
        or (wanted["verdict"] == VERDICT_ERROR).any()
    )
    return command_line.EXIT_FAIL if bad else command_line.EXIT_PASS


def _report(args) -> int:
    try:
        rows = read_results(args.results)
    except (FileNotFoundError, OSError, ValueError) as error:
        raise command_line.UsageError(f"RESULTS: {error}") from error
    if not len(rows):
        raise command_line.UsageError(f"RESULTS: {args.results} holds no trials")
    out = args.out or (args.results if args.results.is_dir() else args.results.parent)
    paths = write_report(rows, out, str(args.results))
    print(paths["report"].read_text(), end="")
    print(f"report in {paths['report'].resolve()}; plots {paths['frontier'].name}, "
          f"{paths['margins'].name}")  # fmt: skip
    return command_line.EXIT_PASS
