"""Plots in the style of NISTIR 7851: the trials (Figs. 8-13), the overhead XY view (Fig. 16) and
the Appendix B stop-test fits."""

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.ticker import MultipleLocator
import numpy as np

from experiments.formatting import num
from experiments.reaction_time_table2 import load_table1
from experiments.validate_analysis import MIN_RAMP_SPEED

NOBODY_DISTANCE = 999.0  # m: ssm-trial's distance series holds at least this when nobody is there

# Fig. 16's colours as App. C's text gives them (the printed caption swaps cyan and purple).
FIG16_COLOURS = {
    "robot": "green",
    "ims_raw": "red",
    "hand_eye": "cyan",
    "manual": "purple",
}


def save_figure(fig, path, dpi: int) -> None:
    """Lays the figure out, writes it and closes it."""
    fig.tight_layout()
    # bbox_inches="tight" keeps the legends placed outside the axes in the image.
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# Trials (Figs. 8-13)
# ---------------------------------------------------------------------------------------------


def pause_label(summary: dict) -> str:
    """The S line's legend: the static pause threshold, or the controller's S(t) when dynamic."""
    static = summary.get("pause_threshold_m")
    return (
        f"Pause threshold S = {static:.2f} m"
        if static is not None
        else "S(t) of the controller (m)"
    )


def _trace(
    ax,
    t,
    velocity,
    distance,
    pause,
    contact: float,
    window=None,
    *,
    xlabel: str = "time (s)",
    stopped=None,
    pause_title: str = "Pause threshold (m)",
    violation=None,
    events=(),
):
    """The signed TCP velocity (left axis) over the distance, the pause threshold (or S(t)) and
    the contact threshold (right axis); ``stopped`` shades where a stop was commanded (grey),
    ``violation`` where the robot moved below the contact threshold (red, labelled), and each
    of ``events`` is numbered at its crossing of S. The legend is outside the data, on the
    right."""
    mask = np.ones(t.size, bool) if window is None else (t >= window[0]) & (t <= window[1])
    ax.plot(t[mask], velocity[mask], "b-", lw=1.2, label="TCP velocity (m/s)")
    ax.axhline(0.0, color="b", lw=0.5, alpha=0.4)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("TCP velocity (m/s)", color="b")
    ax2 = ax.twinx()
    ax2.plot(t[mask], distance[mask], "r:", lw=1.5, label="Distance (m)")
    ax2.plot(t[mask], pause[mask], "m--", lw=1.0, label=pause_title)
    ax2.axhline(contact, color="k", ls="-.", lw=1.0, label=f"Contact threshold ({contact:.2f} m)")
    ax2.set_ylabel("distance (m)", color="r")
    finite = distance[mask][np.isfinite(distance[mask])]
    shown = pause[mask][np.isfinite(pause[mask])]
    top = max(
        float(finite.max()) if finite.size else 5.0,
        float(shown.max()) if shown.size else 0.0,
        contact,
    )
    ax2.set_ylim(0.0, min(1.1 * top, 8.0))
    if stopped is not None:
        ax.fill_between(
            t[mask],
            0,
            1,
            where=stopped[mask],
            transform=ax.get_xaxis_transform(),
            color="0.5",
            alpha=0.15,
            lw=0,
            label="stop commanded (incl. start-up)",
        )
    if violation is not None and np.any(violation[mask]):
        ax.fill_between(
            t[mask],
            0,
            1,
            where=violation[mask],
            transform=ax.get_xaxis_transform(),
            color="red",
            alpha=0.45,
            lw=0,
            label="VIOLATION: robot moving below the contact threshold",
        )
        first = t[mask][np.argmax(violation[mask])]
        ax.annotate(
            "VIOLATION",
            (first, 0.97),
            xycoords=("data", "axes fraction"),
            color="red",
            fontsize=8,
            fontweight="bold",
            va="top",
        )
    lo, hi = (t[0], t[-1]) if window is None else window
    for event in events:
        when = event.get("t_cross")
        if when is not None and lo <= when <= hi:
            ax.annotate(
                str(event.get("number", event["index"] + 1)),
                (when, 1.01),
                xycoords=("data", "axes fraction"),
                ha="center",
                va="bottom",
                fontsize=8,
                color="g",
            )
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax2.legend(
        h1 + h2,
        l1 + l2,
        loc="upper left",
        bbox_to_anchor=(1.07, 1.0),
        fontsize=7,
        borderaxespad=0.0,
    )
    return ax2


def _trial_figure(
    path,
    t,
    velocity,
    distance,
    pause,
    contact: float,
    *,
    title: str,
    event: dict | None,
    marks,
    closeup_title: str,
    xlabel: str = "time (s)",
    stopped=None,
    pause_title: str = "Pause threshold (m)",
    violation=None,
    events=(),
) -> None:
    """The whole trial above a close-up of one event, with ``marks`` (time, text, colour, line
    style, height as a fraction of the axes) drawn on the close-up. Without an event the figure
    has the whole trial only (no empty panel)."""
    if event is None:
        fig, top = plt.subplots(1, 1, figsize=(11, 4.2))
        bottom = None
    else:
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 8))
    _trace(
        top,
        t,
        velocity,
        distance,
        pause,
        contact,
        xlabel=xlabel,
        stopped=stopped,
        pause_title=pause_title,
        violation=violation,
        events=events,
    )
    top.set_title(title if event is not None else f"{title} (no approach events)", pad=14)
    if event is not None:
        rest = event["t_rest"] if event["t_rest"] is not None else event["t_cross"] + 2.0
        ax2 = _trace(
            bottom,
            t,
            velocity,
            distance,
            pause,
            contact,
            (event["t_cross"] - 1.0, rest + 1.0),
            xlabel=xlabel,
            stopped=stopped,
            pause_title=pause_title,
            violation=violation,
        )
        for when, text, colour, style, height in marks:
            if when is None or not math.isfinite(when):
                continue
            bottom.axvline(when, color=colour, ls=style)
            bottom.annotate(
                text, (when, height), xycoords=("data", "axes fraction"), fontsize=8, color=colour
            )
        ax2.set_title(closeup_title)
    save_figure(fig, path, dpi=110)


def plot_trial(series: dict, summary: dict, path) -> None:
    """An ssm-trial run from ground truth: the whole trial (Fig. 8) above a close-up of the first
    event (Fig. 9)."""
    distance = np.where(series["distance"] >= NOBODY_DISTANCE, np.nan, series["distance"])
    event = summary["events"][0] if summary["events"] else None
    marks = []
    closeup = ""
    if event is not None:
        marks = [
            (event["t_cross"], " distance < S", "g", "--", 0.02),
            (event["t_stop_issued"], " Issue stop", "r", "--", 0.92),
            (event["t_rest"], " at rest", "k", "--", 0.02),
        ]
        closeup = (
            f"Close-up of event {event.get('number', event['index'] + 1)}: reaction "
            f"interval {num(event.get('reaction_interval'))} s, deceleration "
            f"{num(event.get('deceleration'))} m/s²"
        )
    contact = summary["contact_threshold_m"]
    speed = np.asarray(series.get("robot_speed", np.abs(series["tcp_velocity"])), float)
    moving = summary.get("moving_speed_mps") or 0.02
    violation = (distance < contact) & (speed > moving)
    _trial_figure(
        path,
        series["t"],
        series["tcp_velocity"],
        distance,
        series["pause_threshold"],
        contact,
        stopped=series["command"] == 2,
        event=event,
        marks=marks,
        pause_title=pause_label(summary),
        violation=violation,
        events=summary["events"],
        title=(
            f"{summary['scenario']} ({summary['mode']}): verdict "
            f"{summary['verdict'].upper()}, min separation "
            f"{summary['min_separation_m']:.2f} m"
        ),
        closeup_title=closeup,
    )


def plot_trial_ims(series: dict, summary: dict, path: Path, title: str) -> None:
    """An ssm-validate trial as the IMS measured it (Figs. 8-13): the whole trial, then a
    close-up of the closest event among those with a stop from speed (else the closest)."""
    events = summary["events"]
    event = None
    marks = []
    closeup = ""
    if events:
        fast = [
            e
            for e in events
            if (e["speed_at_cross"] or 0.0) >= MIN_RAMP_SPEED and e["t_rest"] is not None
        ] or events
        event = min(
            fast, key=lambda e: e["min_distance"] if e["min_distance"] is not None else math.inf
        )
        marks = [
            (event["t_cross"], "Issue stop (distance < S)", "g", "--", 0.94),
            (event["t_rest"], "at rest", "k", "--", 0.02),
        ]
        if event["t_contact"] is not None:
            marks.append(
                (
                    event["t_contact"],
                    f"contact threshold, |v| = {event['speed_at_contact']:.2f} m/s",
                    "k",
                    ":",
                    0.86,
                )
            )
        closeup = (
            f"Close-up of event {event['index'] + 1}: reaction interval "
            f"{num(event['reaction_interval'])} s, deceleration "
            f"{num(event['deceleration'])} m/s², "
            f"{'stopped' if event['stopped_before_contact'] else 'NOT stopped'} "
            "before contact"
        )
    contact = summary["contact_threshold_m"]
    distance = np.asarray(series["distance"], float)
    violation = (distance < contact) & (np.abs(np.asarray(series["tcp_velocity"], float)) > 0.02)
    _trial_figure(
        path,
        series["t"],
        series["tcp_velocity"],
        series["distance"],
        series["pause_threshold"],
        contact,
        xlabel="time (s, common clock)",
        event=event,
        marks=marks,
        closeup_title=closeup,
        violation=violation,
        events=events,
        title=(
            f"{title}: IMS-measured, verdict {summary['verdict'].upper()}, "
            f"min distance {summary['min_distance_m']:.2f} m"
        ),
    )


# ---------------------------------------------------------------------------------------------
# Overhead XY (Fig. 16)
# ---------------------------------------------------------------------------------------------


def plot_overhead_xy(
    path: str | Path,
    robot_xy: Any,
    ims_raw_xy: Any | None = None,
    ims_hand_eye_xy: Any | None = None,
    ims_manual_xy: Any | None = None,
    *,
    title: str = "Overhead XY (0.5 m grid)",
    grid: float = 0.5,
) -> Path:
    """Fig. 16-style overhead plot on a ``grid``-metre grid, saved as PNG. Returns the path.

    Colours follow App. C's text: green = robot, red = IMS raw, cyan = hand-eye, purple =
    manual overlay.
    """
    series = [
        ("robot", robot_xy, "robot"),
        ("ims_raw", ims_raw_xy, "IMS original"),
        ("hand_eye", ims_hand_eye_xy, "IMS → robot (hand-eye)"),
        ("manual", ims_manual_xy, "IMS → robot (manual overlay)"),
    ]
    fig, ax = plt.subplots(figsize=(7, 7))
    for key, xy, label in series:
        if xy is None:
            continue
        xy = np.asarray(xy, dtype=float)
        lw = 3.0 if key == "robot" else 1.0  # drawn first and wide so the overlays don't hide it
        ax.plot(xy[:, 0], xy[:, 1], "-", color=FIG16_COLOURS[key], lw=lw, label=label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.xaxis.set_major_locator(MultipleLocator(grid))
    ax.yaxis.set_major_locator(MultipleLocator(grid))
    ax.grid(True, alpha=0.5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="best")
    path = Path(path)
    save_figure(fig, path, dpi=110)
    return path


# ---------------------------------------------------------------------------------------------
# Appendix B stop-test fits
# ---------------------------------------------------------------------------------------------


def _stop_fit_figure():
    """The two App. B panels: robot parameters (beam break) and sensor detection time."""
    return plt.subplots(1, 2, figsize=(11, 4.2))


def _finish_panel(ax, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=8)


def plot_fits(result: dict[str, Any], path: str | Path, table1: str | Path | None = None) -> None:
    """Table 1 with the fitted quadratic (beam break) and line (sensor), as a PNG."""
    tb = load_table1(table1)
    prim = next(v for v in result["robot_variants"] if v["name"] == "pct_column")
    fit = prim["fit"]
    det = result["detection_variants"][0]["fit"]
    p = result["printed"]
    fig, (ax1, ax2) = _stop_fit_figure()
    i = np.linspace(0.0, 1.0, 200)
    ax1.plot(tb.speed_pct, tb.beam_break_m * 1e3, "ko", label="Table 1 beam break")
    # The fit is in the report's convention P = y_100 - y; map it back to Table 1's coordinate.
    y100 = float(tb.beam_break_m[np.nanargmax(tb.speed_pct)])
    y_fit = y100 - (fit["intercept"] - (fit["c1"] * i + fit["c2"] * i**2))
    ax1.plot(
        100 * i,
        1e3 * y_fit,
        "b-",
        label=f"fit: t_r={fit['reaction_time']:.3f} s, a={fit['deceleration']:.2f} m/s²",
    )
    ax1.plot(
        100 * i,
        100 * p["c1_mm_per_pct"] * i + 1e4 * p["c2_mm_per_pct2"] * i**2,
        "r--",
        label="printed c1, c2",
    )
    _finish_panel(
        ax1,
        "speed (% of V100)",
        "stop position past zero-speed stop (mm)",
        "Robot parameters (beam break)",
    )
    ok = np.isfinite(tb.sensor_m)
    v = np.linspace(0.0, float(np.nanmax(tb.speed_mps[ok])), 50)
    ax2.plot(tb.speed_mps[ok] * 1e3, tb.sensor_m[ok] * 1e3, "ks", label="Table 1 sensor column")
    ax2.plot(
        v * 1e3,
        1e3 * (det["intercept"] + det["detection_time"] * v),
        "b-",
        label=f"fit: t_d={det['detection_time']:.3f} s (+{det['detection_time_ci']:.3f})",
    )
    _finish_panel(
        ax2, "speed (mm/s)", "sensor - beam-break stop position (mm)", "Sensor detection time"
    )
    save_figure(fig, path, dpi=120)


def plot_sim(result: dict[str, Any], path: str | Path) -> None:
    """The simulated stop tests: rest positions with the fitted quadratic (beam) and line (SSM
    minus beam), as a PNG."""
    runs = result["runs"]
    fig, (ax1, ax2) = _stop_fit_figure()
    beam = [r for r in runs if r["sensor"] == "beam"]
    if "robot_fit" in result:
        f = result["robot_fit"]
        i = np.linspace(0.0, 1.0, 200)
        ax1.plot(
            [100 * r["speed"] / result["v100_mps"] for r in beam],
            [1e3 * r["stop_position"] for r in beam],
            "ko",
            ms=4,
            label="beam-break stops",
        )
        ax1.plot(
            100 * i,
            1e3 * (f["intercept"] + f["direction"] * (f["c1"] * i + f["c2"] * i**2)),
            "b-",
            label=f"fit: t_r={f['reaction_time']:.4f} s, a={f['deceleration']:.2f} m/s²",
        )
    _finish_panel(
        ax1, "speed (% of V100)", "rest position on the rail (mm)", "Robot parameters (beam break)"
    )
    if "detection_fit" in result:
        d = result["detection_fit"]
        means: dict[float, list[float]] = {}
        for r in beam:
            means.setdefault(r["speed"], []).append(r["stop_position"])
        ssm = [r for r in runs if r["sensor"] == "ssm" and r["speed"] in means]
        v = np.array([r["speed"] for r in ssm])
        diff = np.array([r["stop_position"] - np.mean(means[r["speed"]]) for r in ssm])
        ax2.plot(1e3 * v, 1e3 * diff, "ks", ms=4, label="SSM stop - mean beam stop")
        vv = np.linspace(0.0, result["v100_mps"], 50)
        ax2.plot(
            1e3 * vv,
            1e3 * (d["intercept"] + d["detection_time"] * vv),
            "b-",
            label=f"fit: t_d={d['detection_time']:.4f} s (+{d['detection_time_ci']:.4f})",
        )
    _finish_panel(
        ax2,
        "speed (mm/s)",
        "difference of rest positions (mm)",
        "Sensor detection time (SSM chain)",
    )
    save_figure(fig, path, dpi=120)
