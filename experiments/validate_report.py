"""The ssm-validate report: the campaign table, the per-event and violation tables
(campaign.md), and summary.md with the registration table and the 2.0 m/s explanation."""

import math

import numpy as np

from experiments.formatting import num


def _agg(values, fn=np.mean, nd=3) -> str:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return f"{fn(v):.{nd}f}" if v else "n/a"


def _truth_cell(g: dict) -> str:
    if "overshoots" not in g:
        return g["verdict"]
    return (f"{g['verdict']} ({g['overshoots']} overshoots, {g['restarts_inside_contact']} "
            f"restarts; min {g['min_separation_m']:.2f} m)")


def campaign_markdown(campaign: dict) -> str:
    out = ["# §9 campaign, IMS-measured", "",
           ("| row | mode | robot speed (m/s) | brake speed | T_R used / modelled (s) | events | "
           "verdict | min distance (m) | reaction interval (s) | deceleration (m/s²) | "
           "stopped before contact | overshoots (max speed, m/s) | restarts inside contact | "
           "ground-truth verdict |"),
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in campaign["rows"]:
        s = r["summary"]
        ev = s["events"]
        stopped = sum(e["stopped_before_contact"] for e in ev)
        out.append(
            f"| {r['row']['label']} | {s['mode']} | {r['programmed_speed_mps']:.1f} | "
            f"{r['brake_speed']} | {r['T_R_used_s']:.3f} / "
            f"{r['timing_budget']['T_R_model_s']:.3f} | {len(ev)} | "
            f"**{s['verdict'].upper()}** | {s['min_distance_m']:.3f} | "
            f"{_agg([e['reaction_interval'] for e in ev])} | "
            f"{_agg([e['deceleration'] for e in ev], nd=2)} | {stopped}/{len(ev)} | "
            f"{s['overshoots']} ({s['max_overshoot_speed_mps']:.2f}) | "
            f"{s['restarts_inside_contact']} | {_truth_cell(r['ground_truth_check'])} |")
    out += ["", ("Distances are gripper target to mannequin target (XY), as in §9. Reaction "
            "interval (S crossing to 95 % of the speed) and deceleration are means over the events "
            "where they exist. *Overshoot*: the robot was still moving when the distance reached "
            "the contact threshold C_R + C_H (NIST's 2.0 m/s failure). *Restart*: the robot, at "
            "rest inside the contact threshold, moved again (dynamic S at rest is below the "
            "contact threshold when C = C_H, as §9 prints it). Ground truth is the simulator's own "
            "verdict (ssm-trial: min over all four robot points, not just the gripper), shown "
            "only as a cross-check; the IMS analysis never reads it."),
            "", "## Events", "",
            ("| row | event | t cross (s) | K_H at cross (m/s) | speed at cross (m/s) | S at cross (m) "
            "| reaction (s) | decel (m/s²) | time to rest (s) | min distance (m) | "
            "speed at contact (m/s) | stopped before contact | verdict |"),
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in campaign["rows"]:
        for e in r["summary"]["events"]:
            out.append(
                f"| {r['row']['label']} | {e['index'] + 1} | {num(e['t_cross'], 2)} | "
                f"{num(e['mannequin_speed_at_cross'], 2)} | {num(e['speed_at_cross'], 2)} | "
                f"{num(e['pause_threshold_at_cross'], 2)} | {num(e['reaction_interval'])} | "
                f"{num(e['deceleration'], 2)} | {num(e['time_at_rest'])} | "
                f"{num(e['min_distance'])} | {num(e['speed_at_contact'])} | "
                f"{'yes' if e['stopped_before_contact'] else 'NO'} | {e['verdict']} |")
    out += ["", "## Violations (robot moving below the contact threshold)", "",
            "| row | from (s) | to (s) | kind | max speed (m/s) | min distance (m) |",
            "|---|---|---|---|---|---|"]
    for r in campaign["rows"]:
        for v in r["summary"]["violations"]:
            out.append(f"| {r['row']['label']} | {v['t_start']:.2f} | {v['t_end']:.2f} | "
                       f"{v['kind']} | {v['max_speed']:.3f} | {v['min_distance']:.3f} |")
    return "\n".join(out) + "\n"


def summary_markdown(campaign: dict) -> str:
    rows = campaign["rows"]
    out = ["# ssm-validate: NISTIR 7851 §9 campaign from the IMS logs", "",
           (f"{len(rows)} trials in {campaign['wall_seconds']:.0f} s wall. The analysis read only "
           "the IMS log, the robot's own log and the scenario's SSM parameters "
           "(`analyse_trial(logs, scenario, settings)`; the logs are the `*_logs.npz` files)."),
           "", campaign_markdown(campaign).split("\n## Events")[0].split("\n", 2)[2], "",
           ("Full per-event table: [campaign.md](campaign.md); data: "
           "[campaign.json](campaign.json)."), "", "## Plots", ""]
    for r in rows:
        label = r["row"]["label"]
        note = f" ({r['row']['note']})" if r["row"]["note"] else ""
        out.append(f"- {label}{note}: [trial]({label}_trial.png), "
                   f"[overhead]({label}_overhead.png)")
    out += ["- calibration session: [overhead](calibration_overhead.png)", ""]
    first = rows[0]["summary"]["registration"]
    cal = first["calibration"]
    out += ["## IMS registration (App. C)", "",
            f"Hand-eye AX = ZB from {cal['n_poses']} static calibration poses: rotation "
            f"residual {cal['rotation_residual_deg']:.2f}°, translation residual "
            f"{100 * cal['translation_residual_m']:.1f} cm. Calibration-session residuals: " +
            ", ".join(f"{k} mean {100 * v['mean']:.1f} / max {100 * v['max']:.1f} cm"
                      for k, v in cal["residuals"].items()) + ".", "",
            ("| row | hand-eye mean / max (cm) | rigid XY track fit mean / max (cm) | "
            "manual overlay mean / max (cm) | robot-log lag (ms) | IMS drift (ppm) | swaps "
            "repaired | gripper dropouts bridged |"), "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        reg = r["summary"]["registration"]
        res = reg["residuals"]
        out.append(
            f"| {r['row']['label']} | " + " | ".join(
                f"{100 * res[k]['mean']:.1f} / {100 * res[k]['max']:.1f}"
                for k in ("hand_eye", "rigid_xy_track_fit", "manual_overlay")) +
            f" | {1000 * reg['robot_log_lag_s']:.0f} | "
            f"{r['summary']['clocks']['ims']['drift_ppm']:.1f} | "
            f"{r['summary']['samples']['swaps_repaired']} | "
            f"{r['summary']['samples']['bridged_from_robot_log']} |")
    out += ["", ("The §9 trial holds the wrist still, so AX = ZB cannot be solved from the trial "
            "itself (every R_A is equal); the calibration session shows the IMS eight wrist "
            "orientations first. The rigid XY track fit absorbs the TCP→target offset; the "
            "manual overlay is the hand-entered frame in the analysis settings. The residual "
            "is dominated by the IMS's smooth error field (max error ~5 cm, App. C: 5.3 cm). "
            "The robot-log lag is the difference of the two links' mean latencies, which an "
            "epoch offset cannot separate from the epoch."), ""]
    out += _explain_section(rows)
    return "\n".join(out) + "\n"


def _row_outcome(r: dict) -> str:
    s = r["summary"]
    ev = s["events"]
    return (f"{s['verdict'].upper()}: {sum(e['stopped_before_contact'] for e in ev)}/{len(ev)} "
            f"events stopped before contact, {s['overshoots']} overshoot(s) (max "
            f"{s['max_overshoot_speed_mps']:.2f} m/s), {s['restarts_inside_contact']} restart(s) "
            f"inside contact, min distance {s['min_distance_m']:.3f} m")


def _explain_section(rows) -> list[str]:
    by_label = {r["row"]["label"]: r for r in rows}
    base = by_label.get("dynamic_2p0")
    if base is None or base["explain"] is None:
        return []
    ex = base["explain"]
    b = base["timing_budget"]
    cols = list(ex["columns"].values())
    used, needed, nist_needed = cols[0]["S"], cols[3]["S"], cols[4]["S"]
    margin_back = (ex["K_H"] + ex["K_R"]) * b["T_R_margin_s"]
    shortfall = cols[1]["S"] - cols[0]["S"]
    out = ["## Why 2.0 m/s does (or does not) stop before contact", "",
           ("NISTIR's robot was not fully stopped at 2.0 m/s (§9, Fig. 13). Ours, as shipped: "
           f"{_row_outcome(base)}."), "",
           (f"**Timing budget** (ssm_diagram.timing, Fig. 2): human path {b['human_path_s']:.3f} "
           f"s, robot path {b['robot_path_s']:.3f} s, common path {b['common_path_s']:.3f} s, so "
           f"T_R,model = {b['T_R_model_s']:.3f} s against T_R = {b['T_R_used_s']:.2f} s in eq. "
           f"(1) (margin {b['T_R_margin_s']:+.3f} s); T_B,model = {b['T_B_model_s']:.2f} s at "
           f"2.0 m/s against T_B = {b['T_B_used_s']:.2f} s in eq. (1), because dynamic_2p0 uses "
           "brake_speed programmed (B and T_B at K_R = 0.5 m/s, the report's dynamic equation)."),
           "", (f"**Eq. (1)** at K_H = {ex['K_H']:.2f} m/s (the fastest IMS-measured mannequin "
           f"speed at an S crossing) and K_R = {ex['K_R']:.1f} m/s:"), "",
           "| term (m) | " + " | ".join(ex["columns"]) + " |",
           "|---|" + "---|" * len(ex["columns"])]
    for term in ("K_H (T_R + T_B)", "K_R T_R", "B", "C", "S", "T_R", "T_B"):
        out.append(f"| {term} | " + " | ".join(f"{c[term]:.3f}" for c in ex["columns"].values())
                   + " |")
    out += ["", (f"The programmed brake speed under-counts S by {shortfall:.3f} m at 2.0 m/s "
            f"(B by {cols[1]['B'] - cols[0]['B']:.3f} m, K_H·T_B by "
            f"{cols[1]['K_H (T_R + T_B)'] - cols[0]['K_H (T_R + T_B)']:.3f} m). Our pipeline is "
            f"{b['T_R_margin_s']:.3f} s faster than the 0.41 s eq. (1) assumes, which gives back "
            f"(K_H + K_R)·{b['T_R_margin_s']:.3f} = {margin_back:.3f} m: the robot needs "
            f"{needed:.3f} m and gets S = {used:.3f} m ({used - needed:+.3f} m). NIST's chain "
            f"took t_d + t_r = {ex['T_R_nist']:.3f} s (App. B), nearly all of its 0.41 s, so "
            f"nothing paid for the brake shortfall: the robot needed {nist_needed:.3f} m "
            f"({used - nist_needed:+.3f} m against S), which is NIST's overshoot."), ""]
    if "2p0_nist_latency" in by_label:
        nl = by_label["2p0_nist_latency"]
        out += [(f"Slowing our pipeline to NIST's (row 2p0_nist_latency, T_R,model = "
                f"{nl['timing_budget']['T_R_model_s']:.3f} s) gives, by the IMS: "
                f"{_row_outcome(nl)}; by the ground truth (all four robot points): "
                f"{_truth_cell(nl['ground_truth_check'])}."), ""]
    out += [("Two geometric effects hide part of the shortfall in the shipped trial: the robot "
            "reverses on a 2 m rail at 2 m/s², a triangular profile that reaches 2.0 m/s only "
            "mid-rail (see the speeds at the S crossings), and the controller stops on the "
            "closest robot circle, which in our nominal posture is the elbow (y = 0.99 m, the "
            "TCP is at y = 0.65 m), so it stops earlier than the gripper-target distance plotted "
            "here suggests (many IMS reaction intervals are 0: the robot is already slowing when "
            "the gripper distance crosses S)."), "", "### The parameter changes", "",
            "| row | change | T_R used / modelled (s) | IMS outcome | ground truth |",
            "|---|---|---|---|---|"]
    for r in rows:
        if r["row"]["trial"] != "dynamic_2p0":
            continue
        out.append(f"| {r['row']['label']} | {r['row']['note'] or 'as shipped'} | "
                   f"{r['T_R_used_s']:.3f} / {r['timing_budget']['T_R_model_s']:.3f} | "
                   f"{_row_outcome(r)} | {_truth_cell(r['ground_truth_check'])} |")
    out += ["", "### Restarts inside the contact threshold", "",
            ("In dynamic mode with C = C_H (the §9 print), S at rest is K_H (T_R + T_B) + C_H, "
            "below C_R + C_H = 1.15 m once the mannequin stands still, so the controller can "
            "resume (after resume_hysteresis 0.1 m and the 1 s dwell) while the robot is inside "
            "the contact threshold; the robot then moves below contact, which §9 counts as a "
            "failure. The ground-truth column sees this more often than the IMS because the "
            "elbow is closer to the mannequin than the gripper target. A fix is to require "
            "D >= max(S, C_R + C_H) + hysteresis before a resume (SsmControllerCore._decide); "
            "row 2p0_resume_guard approximates it with resume_hysteresis 0.35 m.")]
    if "2p0_resume_guard" in by_label:
        g = by_label["2p0_resume_guard"]
        out += ["", (f"2p0_resume_guard: {_row_outcome(g)}; ground truth "
                f"{_truth_cell(g['ground_truth_check'])}.")]
    out += ["", "### Mannequin speed", ""]
    for label in ("2p0_mannequin_2p0", "2p0_mannequin_2p0_brake_measured"):
        if label in by_label:
            out.append(f"- {label}: {_row_outcome(by_label[label])}.")
    out += ["", ("K_H multiplies T_R + T_B: the programmed brake speed's T_B shortfall (0.3 s at "
            "2.0 m/s) costs K_H·0.3 m, so it doubles when the mannequin is pushed at the ISO "
            "13855 speed, while the shipped §9 scenario pushes it at 1.0 m/s. Proposed scenario "
            "change (not applied):"), "", "```diff", "--- ssm_diagram/scenarios/dynamic_2p0.yaml",
            "+++ ssm_diagram/scenarios/dynamic_2p0.yaml", "@@", " interface:",
            "   programmed_speed: 2.0", "+people:",
            "+  - {id: 1, kind: mannequin, start_time: 2.0,",
            "+     waypoints: [[0.0, 5.0], [0.0, 1.6], [0.0, 5.0]],",
            "+     speeds: [2.0, 1.0], dwells: [1.5, 2.0], acceleration: 3.0, repeat: 4}",
            "```", ""]
    return out
