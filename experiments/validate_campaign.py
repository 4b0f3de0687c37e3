"""The ssm-validate campaign: its rows (the shipped §9 trials and the dynamic_2p0 parameter
changes), the eq. (1) account of the 2.0 m/s outcome, and the run that records, analyses, plots
and writes each row."""

import copy
import dataclasses as dc
import json
import math
from pathlib import Path
import time

from pydrake.common.yaml import yaml_load_data
from tqdm import tqdm

from experiments.formatting import jsonable
from experiments.plots import plot_overhead_xy, plot_trial_ims
from experiments.validate_analysis import TrialLogs, analyse_trial
from experiments.validate_config import ValidateConfig
from experiments.validate_recording import record_calibration, record_trial, trial_scenario
from experiments.validate_report import campaign_markdown, summary_markdown
from ssm_diagram.timing import timing_budget

DEFAULT_TRIALS = ("static_iso13855", "dynamic_0p5", "dynamic_1p0", "dynamic_2p0")


@dc.dataclass
class Row:
    """One row of the campaign table: a shipped trial, possibly with parameter changes."""

    label: str
    trial: str
    overrides: str | None = None
    mannequin_speed: float | None = None
    tr_model: bool = False  # set T_R to this scenario's modelled pipeline latency (Fig. 2)
    note: str = ""


NIST_LATENCY = ("tracker: !OracleTracker {latency: 0.23}, robot: !SimRobot {status_latency: 0.2}",
                "track_timeout: 0.5, robot_timeout: 0.5")


def default_rows(trials, extras: bool) -> list[Row]:
    """The shipped trials, then (with extras) the dynamic_2p0 parameter changes."""
    rows = [Row(name, name) for name in trials]
    if not extras or "dynamic_2p0" not in trials:
        return rows
    slow, timeouts = NIST_LATENCY
    rows += [
        Row("2p0_brake_measured", "dynamic_2p0", "{ssm: {brake_speed: measured}}",
            note="B and T_B from the measured robot speed"),
        Row("2p0_TR_model", "dynamic_2p0", None, tr_model=True,
            note="T_R = the modelled pipeline latency, brake terms still at 0.5 m/s"),
        Row("2p0_TR_model_brake_measured", "dynamic_2p0", "{ssm: {brake_speed: measured}}",
            tr_model=True, note="T_R = modelled latency and B, T_B from the measured speed"),
        Row("2p0_nist_latency", "dynamic_2p0", f"{{{slow}, ssm: {{{timeouts}}}}}",
            note="pipeline slowed to NIST's (modelled T_R = 0.417 s, T_R used 0.41 s)"),
        Row("2p0_nist_latency_brake_measured", "dynamic_2p0",
            f"{{{slow}, ssm: {{{timeouts}, brake_speed: measured}}}}",
            note="NIST-like latency, B and T_B from the measured speed"),
        Row("2p0_nist_latency_TR_model_brake_measured", "dynamic_2p0",
            f"{{{slow}, ssm: {{{timeouts}, brake_speed: measured}}}}", tr_model=True,
            note="NIST-like latency, T_R = modelled latency, B and T_B measured"),
        Row("2p0_mannequin_2p0", "dynamic_2p0", None, 2.0,
            note="mannequin pushed at 2.0 m/s (ISO 13855's K_H)"),
        Row("2p0_mannequin_2p0_brake_measured", "dynamic_2p0",
            "{ssm: {brake_speed: measured}}", 2.0,
            note="mannequin at 2.0 m/s, B and T_B from the measured speed"),
        Row("2p0_resume_guard", "dynamic_2p0", "{ssm: {resume_hysteresis: 0.35}}",
            note="resume only once D >= S + 0.35 m (S at rest + 0.35 > C_R + C_H)"),
    ]
    return rows


def row_scenario(row: Row, events: int | None, overrides: str | None = None):
    """The scenario of a campaign row."""
    merged = _merge_overrides(row.overrides, overrides) if overrides else row.overrides
    scenario = trial_scenario(row.trial, merged, events, row.mannequin_speed)
    if row.tr_model:
        t_r = math.ceil(1000.0 * timing_budget(scenario)["T_R_model_s"]) / 1000.0
        scenario.ssm.reaction_time = t_r
        scenario.validate()
    return scenario


def eq1_terms(ssm, K_H: float, K_R: float, *, T_R: float | None = None,
              brake_speed: str | None = None, A: float | None = None) -> dict:
    """The terms of eq. (1) for given speeds, optionally with T_R, brake speed or A replaced."""
    p = copy.deepcopy(ssm)
    if T_R is not None:
        p.reaction_time = T_R
    if brake_speed is not None:
        p.brake_speed = brake_speed
    if A is not None:
        p.deceleration = A
    v_b = p.robot_speed if (p.mode == "dynamic" and p.brake_speed == "programmed") else K_R
    T_B = v_b / p.deceleration
    B = v_b**2 / (2 * p.deceleration)
    C = p.human_margin + (p.robot_margin if p.robot_margin_in_separation else 0.0)
    terms = {"K_H (T_R + T_B)": K_H * (p.reaction_time + T_B), "K_R T_R": K_R * p.reaction_time,
             "B": B, "C": C}
    terms["S"] = sum(terms.values())
    terms.update({"T_R": p.reaction_time, "T_B": T_B, "brake speed": v_b})
    return terms


def explain_2p0(scenario, summary: dict, budget: dict) -> dict:
    """Why the 2.0 m/s trial does or does not stop before contact, in eq. (1) terms."""
    ssm = scenario.ssm
    K_R = scenario.interface.programmed_speed
    events = summary["events"]
    K_H = max([e["mannequin_speed_at_cross"] or 0.0 for e in events] or [1.0])
    A_robot = scenario.interface.stop_deceleration
    T_R_model = budget["T_R_model_s"]
    T_R_nist = 0.251 + 0.113  # App. B t_d + t_r
    columns = {
        "as run (T_R 0.41 s, brake at 0.5 m/s)": eq1_terms(ssm, K_H, K_R),
        "brake_speed measured": eq1_terms(ssm, K_H, K_R, brake_speed="measured"),
        "T_R = modelled": eq1_terms(ssm, K_H, K_R, T_R=T_R_model),
        "needed (modelled T_R, measured brake, robot A)": eq1_terms(
            ssm, K_H, K_R, T_R=T_R_model, brake_speed="measured", A=A_robot),
        "needed with NIST's T_R = t_d + t_r (0.364 s)": eq1_terms(
            ssm, K_H, K_R, T_R=T_R_nist, brake_speed="measured", A=A_robot),
    }
    return {"K_H": K_H, "K_R": K_R, "T_R_model": T_R_model, "T_R_nist": T_R_nist,
            "columns": columns}


def run_campaign(rows: list[Row], config: ValidateConfig, out: Path, *, events: int | None,
                 duration: float | None, overrides: str | None = None,
                 progress: bool = True) -> dict:
    """Records and analyses every row; writes campaign.json, campaign.md, summary.md, the
    plots and each row's logs into ``out``, and returns the campaign."""
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    calibration = record_calibration(config)
    results = []
    for index, row in enumerate(tqdm(rows, desc="ssm-validate trials", unit="trial",
                                     disable=not progress)):
        scenario = row_scenario(row, events, overrides)
        trial_config = copy.deepcopy(config)
        trial_config.ims.seed = config.ims.seed + index
        recorded = record_trial(scenario, trial_config, duration=duration,
                                calibration=calibration)
        recorded.logs.save(out / f"{row.label}_logs.npz")
        # The analysis reads the saved logs back: nothing else crosses over.
        analysis = analyse_trial(TrialLogs.load(out / f"{row.label}_logs.npz"), scenario,
                                 config.analysis)
        s = analysis["summary"]
        plot_trial_ims(analysis["series"], s, out / f"{row.label}_trial.png", row.label)
        o = analysis["overhead"]
        plot_overhead_xy(out / f"{row.label}_overhead.png", o["robot"], o["raw"],
                            o["hand_eye"], o["manual"],
                            title=f"{row.label}: gripper target, overhead XY (0.5 m grid)")
        if index == 0:
            c = analysis["calibration_overhead"]
            plot_overhead_xy(out / "calibration_overhead.png", c["robot"], c["raw"],
                                c["hand_eye"], c["manual"],
                                title="Calibration session: overhead XY (0.5 m grid)")
        truth = recorded.ground_truth_summary
        results.append({
            "row": dc.asdict(row), "summary": s, "timing_budget": timing_budget(scenario),
            "programmed_speed_mps": scenario.interface.programmed_speed,
            "brake_speed": scenario.ssm.brake_speed, "T_R_used_s": scenario.ssm.reaction_time,
            "mannequin_speeds": scenario.people[0].speeds if scenario.people else [],
            "ground_truth_check": {"verdict": truth["verdict"],
                                   "min_separation_m": truth["min_separation_m"],
                                   "events": len(truth["events"]),
                                   "overshoots": truth["overshoots"],
                                   "restarts_inside_contact": truth["restarts_inside_contact"]},
            "sim_wall_seconds": recorded.wall_seconds,
            "explain": explain_2p0(scenario, s, timing_budget(scenario))
            if scenario.interface.programmed_speed >= 2.0 else None,
        })
    campaign = {"rows": results, "wall_seconds": time.perf_counter() - start,
                "events_per_trial": events, "duration_override": duration}
    (out / "campaign.json").write_text(json.dumps(jsonable(campaign), indent=2) + "\n")
    (out / "campaign.md").write_text(campaign_markdown(campaign))
    (out / "summary.md").write_text(summary_markdown(campaign))
    return campaign


def _merge_overrides(a: str | None, b: str) -> str:
    def merge(x, y):
        if isinstance(x, dict) and isinstance(y, dict):
            z = dict(x)
            for k, v in y.items():
                z[k] = merge(x.get(k), v) if k in x else v
            return z
        return y

    if not a:
        return b
    return json.dumps(merge(yaml_load_data(a), yaml_load_data(b)))
