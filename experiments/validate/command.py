"""ssm-validate: the NISTIR 7851 §9 validation campaign, measured by the IMS (§7-§9, App. C).

Each trial is simulated with the independent measurement system and the robot's own position
log in the diagram (experiments.validate.recording), after a short hand-eye calibration session.
The analysis then works from the logs only, as §9 does (experiments.validate.analysis). The main
rows run the shipped validation scenarios nist_static, nist_0p5, nist_1p0 and nist_2p0
(ssm_diagram/scenarios/nist_*.yaml: the §9 trials in the validation posture, timed so that the
S crossings fall where the robot cruises, with NIST's error sources spelled out,
experiments.validate.sources); ``ssm-trial --scenario nist_2p0`` runs the same trial without the
IMS. The extra rows change one thing in nist_2p0 each.

Outputs in --out: campaign.md (the comparison with the report: its outcome, ours, the margin to
contact in m and the main cause; then the per-row checks, events and violations), campaign.json,
summary.md (registration, the eq. (1) account of 2.0 m/s), per row <row>_trial.png (Figs. 8-13
style, violations shaded), <row>_overhead.png (Fig. 16 style), <row>_logs.npz, and
calibration_overhead.png.

Exit status: 0 when every row shows its expected outcome, IMS and ground truth agree (or the
difference is explained) and every row has the requested events; 1 when a check fails; 2 for a
bad command line or configuration.
"""

import logging
from pathlib import Path

from experiments import cli
from experiments.validate.campaign import DEFAULT_TRIALS, default_rows, row_scenario, run_campaign
from experiments.validate.config import load_validate_config
from experiments.validate.report import comparison_table
from hardware.command_line import EXIT_FAIL, EXIT_PASS, Parser, UsageError, run
from ssm_diagram.scenario import shipped_scenarios


def _parser() -> Parser:
    parser = Parser(prog="ssm-validate", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/validate"),
        help="output directory: campaign.md, the trial figures and each trial's logs",
    )
    cli.add_list_argument(
        parser,
        "--trials",
        default=None,
        metavar="NAME",
        help="shipped scenario names or scenario files (default: the four nist_* trials)",
    )
    parser.add_argument("--events", type=int, default=4, help="approach events per trial")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated seconds per trial (default: fitted to --events)",
    )
    parser.add_argument("--config", default=None, help="ValidateConfig YAML (IMS, analysis)")
    cli.add_overrides_argument(parser, "YAML scenario overrides applied to every trial")
    cli.add_list_scenarios(parser)
    parser.add_argument(
        "--no-extras", action="store_true", help="skip the extra nist_2p0 rows (one change each)"
    )
    parser.add_argument("--jobs", type=int, default=2, help="trials simulated in parallel")
    return parser


def _body(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    if args.events < 1:
        raise UsageError("--events: must be >= 1")
    if args.jobs < 1:
        raise UsageError("--jobs: must be >= 1")
    if args.duration is not None and not args.duration > 0:
        raise UsageError("--duration: must be > 0")
    trials = list(args.trials or DEFAULT_TRIALS)
    known = set(shipped_scenarios())
    for name in trials:
        if name not in known and not Path(name).is_file():
            raise UsageError(f"--trials: {name!r} is neither a shipped scenario nor a file")
    if not trials:
        raise UsageError("--trials: no trial given")
    try:
        config = load_validate_config(args.config)
    except (ValueError, OSError, RuntimeError) as error:
        raise UsageError(f"--config: {error}") from error
    rows = default_rows(trials, not args.no_extras)
    # Every row's scenario is built first, so that a bad --set fails before any run.
    for row in rows:
        try:
            row_scenario(row, args.events, args.overrides)
        except (ValueError, OSError, RuntimeError) as error:
            raise UsageError(f"{row.label}: {error}") from error
    campaign = run_campaign(
        rows,
        config,
        args.out,
        events=args.events,
        duration=args.duration,
        overrides=args.overrides,
        quiet=args.quiet,
        jobs=args.jobs,
    )
    print(comparison_table(campaign))
    failed = [
        f"{r['row']['label']}: {c['name']}: {c['detail']}"
        for r in campaign["rows"]
        for c in r["checks"]
        if not c["ok"]
    ]
    for line in failed:
        print(f"CHECK FAILED {line}")
    print(
        f"wrote {args.out / 'campaign.md'} ({campaign['wall_seconds']:.0f} s, "
        f"{campaign['jobs']} jobs)"
    )
    return EXIT_FAIL if failed else EXIT_PASS


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    return run(_body, args)
