"""One campaign trial: a generated scenario, a strategy, the run, and its row of the table.

A *strategy* is a named YAML override applied on top of every generated scenario
(experiments.campaign.scenario_generator), so the same seed gives the same cell situation under
every strategy. :data:`STRATEGIES` is the one table of them.

:func:`run_row` is what a campaign worker runs. It never raises: a trial that fails to build,
simulate or judge is a row with verdict ``error`` and the error's text.
"""

import dataclasses as dc
import json
import math
import time
import traceback

from pydrake.common.yaml import yaml_load_data, yaml_load_typed

from experiments.campaign.scenario_generator import OUTSIDE_SHARE, generate, trial_class
from experiments.trial.command import run_trial
from experiments.trial.events import FAIL
from ssm_diagram.scenario import Scenario, check_document, check_fields

STRATEGIES: dict[str, str] = {
    # name: the YAML override that selects it (on ssm-campaign's --strategy).
    "stop_only": "{ssm: {mode: dynamic, strategy: !StopOnly {reachable_set: true}}}",
    "stop_only_static": "{ssm: {mode: static, strategy: !StopOnly {}}}",
    # NISTIR 7851's dynamic eq. (1) at the measured human speed: a reference, not a safe
    # strategy (systems.ssm.strategies: StopOnly).
    "stop_only_nist": "{ssm: {mode: dynamic, strategy: !StopOnly {reachable_set: false}}}",
    "slow_zone": (
        "{ssm: {mode: dynamic, "
        "strategy: !SlowZone {margin: 0.5, speed_limit: 0.25, reachable_set: true}}}"
    ),
    "speed_scaling": "{ssm: {mode: dynamic, strategy: !SpeedScaling {}}}",
    "directional": "{ssm: {mode: dynamic, strategy: !Directional {}}}",
}
"""The campaign's strategies: name -> YAML override of the generated scenario."""

VERDICT_ERROR = "error"
MAX_ERROR_TEXT = 2000


@dc.dataclass(frozen=True)
class TrialSpec:
    """Everything a worker needs to run one trial (plain data, cheap to ship)."""

    seed: int
    strategy: str
    overrides: str
    duration: float
    tracker: str = "oracle"
    outside_share: float = OUTSIDE_SHARE
    invalid: bool = False  # test hook: generate() makes the scenario invalid (an error row)
    family: str | None = None  # the seed's family (None: drawn; generate()'s family)
    scenario: str = ""  # the base scenario, a shipped name or a file ("": the embedded one)


def apply_overrides(scenario: Scenario, overrides: str) -> Scenario:
    """The scenario with YAML override text on top, checked like ssm-trial's --set."""
    check_document(overrides, "strategy")
    data = yaml_load_data(overrides)
    if not isinstance(data, dict):
        raise ValueError(  # noqa: TRY004 - a config error, reported like the others
            f"strategy: expected a YAML mapping, not {overrides!r}"
        )
    check_fields(data, Scenario, "strategy")
    out = yaml_load_typed(
        schema=Scenario, data=overrides, defaults=scenario, retain_map_defaults=True
    )
    out.validate()
    return out


def check_strategy(name: str, overrides: str, scenario: str = "") -> None:
    """Raises ValueError naming the strategy if its override does not apply to the trials of
    base `scenario`."""
    try:
        apply_overrides(generate(0, duration=1.0, base=scenario or None).scenario, overrides)
    except (RuntimeError, TypeError, ValueError) as error:
        first = (str(error).splitlines() or [type(error).__name__])[0]
        raise ValueError(f"strategy {name}: {first[:300]}") from None


def _finite(value) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def base_row(spec: TrialSpec) -> dict:
    """The columns known before the trial runs."""
    family, outside = trial_class(spec.seed, spec.outside_share)
    family = family if spec.family is None else spec.family
    return {
        "seed": int(spec.seed),
        "strategy": spec.strategy,
        "family": family,
        "outside_envelope": outside,
    }


def run_row(spec: TrialSpec) -> dict:
    """Generates, configures, runs and judges one trial: its row (never raises)."""
    start = time.perf_counter()
    row = base_row(spec)
    try:
        generated = generate(
            spec.seed,
            duration=spec.duration,
            tracker=spec.tracker,
            outside_share=spec.outside_share,
            invalid=spec.invalid,
            family=spec.family,
            base=spec.scenario or None,
        )
        scenario = apply_overrides(generated.scenario, spec.overrides)
        summary = run_trial(scenario).summary
    except Exception as error:  # noqa: BLE001 - every failure is a row, never a lost trial
        return row | error_columns(error_text(error), time.perf_counter() - start)
    row.update(summary_columns(generated, summary))
    row["wall_seconds"] = time.perf_counter() - start
    return row


def summary_columns(generated, summary: dict) -> dict:
    """The row's columns from a trial's summary.json content."""
    detail = summary["verdict_detail"]
    contact = summary["contact_threshold_m"]
    moving = _finite(summary["min_distance_while_moving_m"])
    work = summary["productivity"] or {}
    within_s = detail["n_moving_within_separation_samples"]
    return {
        "people": len(generated.scenario.people),
        "task": work.get("task"),
        "robot_speed_mps": generated.draws["robot_speed_mps"],
        "tracker_noise_m": generated.draws["tracker_noise_m"],
        "verdict": summary["verdict"],
        "verdict_reasons": "; ".join(summary["verdict_reasons"]) or None,
        "violation": summary["verdict"] == FAIL,
        "moved_within_separation": None if within_s is None else within_s > 0,
        "min_distance_while_moving_m": moving,
        "contact_threshold_m": contact,
        "margin_m": None if moving is None else moving - contact,
        "violation_duration_s": float(detail["violation_duration_s"] or 0.0),
        "unresolved_gap": bool(detail["unresolved_gap"]),
        "stop_issued_fraction": summary["stop_issued_fraction"],
        "cycles": work.get("cycles_completed"),
        "mean_cycle_time_s": work.get("mean_cycle_time_s"),
        "no_human_cycle_time_s": work.get("no_human_cycle_time_s"),
        "work_done_s": work.get("work_done_s"),
        "time_taken_s": work.get("time_taken_s"),
        "throughput_kept": work.get("throughput_kept"),
        "idle_fraction": work.get("idle_fraction"),
        "people_present_fraction": work.get("people_present_fraction"),
        "within_contact_fraction": work.get("within_contact_fraction"),
        "stops": int(summary["stops"]),
        "sim_seconds": float(summary["sim_seconds"]),
        "error": None,
        "draws": json.dumps(generated.draws, sort_keys=True),
    }


def error_columns(text: str, wall_seconds: float) -> dict:
    """The columns of a trial that did not produce a verdict."""
    return {
        "verdict": VERDICT_ERROR,
        "violation": None,
        "wall_seconds": wall_seconds,
        "error": text[:MAX_ERROR_TEXT],
    }


def error_text(error: BaseException) -> str:
    """The error's type and message, and where it was raised."""
    where = traceback.extract_tb(error.__traceback__)
    site = f" (at {where[-1].filename}:{where[-1].lineno})" if where else ""
    return f"{type(error).__name__}: {error}{site}"
