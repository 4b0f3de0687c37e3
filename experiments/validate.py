"""ssm-validate: the NISTIR 7851 §9 validation campaign, measured by the IMS (§7-§9, App. C).

Each trial is simulated with the independent measurement system and the robot's own position
log in the diagram (experiments.validate_recording), after a short hand-eye calibration session.
The analysis then works from the logs only, as §9 does (experiments.validate_analysis).

Outputs in --out: campaign.md / campaign.json (the table), summary.md (links the plots and
explains the 2.0 m/s outcome with the timing budget and the eq. (1) terms), per trial
<row>_trial.png (Figs. 8-13 style, whole trial and the closest event), <row>_overhead.png
(Fig. 16 style), <row>_logs.npz (the raw logs the analysis read) and calibration_overhead.png.
"""

import argparse
import logging
from pathlib import Path

from experiments.validate_campaign import DEFAULT_TRIALS, default_rows, run_campaign
from experiments.validate_config import load_validate_config
from experiments.validate_report import campaign_markdown

# clock_map is also read from here by callers of the App. C clock fit.
__all__ = ["main"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="ssm-validate", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/validate"))
    parser.add_argument("--trials", default=",".join(DEFAULT_TRIALS),
                        help="comma-separated shipped scenario names")
    parser.add_argument("--events", type=int, default=4, help="approach events per trial")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds per trial (default: fitted to --events)")
    parser.add_argument("--config", default=None, help="ValidateConfig YAML (IMS, analysis)")
    parser.add_argument("--set", dest="overrides", default=None,
                        help="YAML scenario overrides applied to every trial")
    parser.add_argument("--no-extras", action="store_true",
                        help="skip the extra dynamic_2p0 rows (parameter changes)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    config = load_validate_config(args.config)
    trials = [t.strip() for t in args.trials.split(",") if t.strip()]
    rows = default_rows(trials, not args.no_extras)
    campaign = run_campaign(rows, config, args.out, events=args.events, duration=args.duration,
                            overrides=args.overrides)
    print(campaign_markdown(campaign).split("\n## Events")[0])
    print(f"wrote {args.out / 'summary.md'} ({campaign['wall_seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
