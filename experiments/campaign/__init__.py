"""``ssm-campaign``: randomised trials x SSM strategies on Dask, judged on contact and
productivity, and their report.
"""

from experiments.campaign.command import main
from experiments.campaign.trials import STRATEGIES, TrialSpec, run_row

__all__ = ["STRATEGIES", "TrialSpec", "main", "run_row"]
