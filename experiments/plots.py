"""Plots in the style of NISTIR 7851 Figs. 8-13."""

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _trace(ax, series, summary, window=None):
    t = series["t"]
    mask = np.ones(t.size, bool) if window is None else (t >= window[0]) & (t <= window[1])
    ax.plot(t[mask], series["tcp_velocity"][mask], "b-", label="TCP velocity (m/s)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("TCP velocity (m/s)", color="b")
    ax2 = ax.twinx()
    distance = np.where(series["distance"] >= 999.0, np.nan, series["distance"])  # nobody there
    ax2.plot(t[mask], distance[mask], "r:", lw=1.5, label="Distance (m)")
    static = summary.get("pause_threshold_m")
    label = (f"Pause threshold S = {static:.2f} m" if static is not None
             else "S(t) of the controller (m)")
    ax2.plot(t[mask], series["pause_threshold"][mask], "m--", label=label)
    ax2.axhline(summary["contact_threshold_m"], color="k", ls="-.",
                label=f"Contact threshold {summary['contact_threshold_m']:.2f} m")
    ax2.set_ylabel("distance (m)", color="r")
    finite = distance[mask]
    finite = finite[np.isfinite(finite)]
    pause = series["pause_threshold"][mask]
    pause = pause[np.isfinite(pause)]
    top = max(float(finite.max()) if finite.size else 5.0,
              float(pause.max()) if pause.size else 0.0) * 1.1
    ax2.set_ylim(0, min(top, 8.0))
    stopped = series["command"][mask] == 2
    ax.fill_between(t[mask], 0, 1, where=stopped, transform=ax.get_xaxis_transform(),
                    color="red", alpha=0.08, label="stop commanded (incl. start-up)")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax2.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper right", fontsize=7)
    return ax2


def plot_trial(series: dict, summary: dict, path) -> None:
    """The whole trial (Fig. 8) above a close-up of the first event (Fig. 9)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 8))
    _trace(top, series, summary)
    top.set_title(f"{summary['scenario']} ({summary['mode']}): verdict "
                  f"{summary['verdict'].upper()}, min separation "
                  f"{summary['min_separation_m']:.2f} m")
    events = summary["events"]
    if events:
        event = events[0]
        rest = event["t_rest"] if event["t_rest"] is not None else event["t_cross"] + 2.0
        window = (event["t_cross"] - 1.0, rest + 1.0)
        ax2 = _trace(bottom, series, summary, window)
        bottom.axvline(event["t_cross"], color="g", ls="--")
        bottom.annotate(" distance < S", (event["t_cross"], 0.02), xycoords=("data", "axes fraction"),
                        fontsize=8, color="g")
        if event["t_stop_issued"] is not None and not math.isnan(event["t_stop_issued"]):
            bottom.axvline(event["t_stop_issued"], color="r", ls="--")
            bottom.annotate(" Issue stop", (event["t_stop_issued"], 0.92),
                            xycoords=("data", "axes fraction"), fontsize=8, color="r")
        if event["t_rest"] is not None:
            bottom.axvline(event["t_rest"], color="k", ls="--")
            bottom.annotate(" at rest", (event["t_rest"], 0.02), xycoords=("data", "axes fraction"),
                            fontsize=8)
        ax2.set_title(f"Close-up of event 1: reaction interval "
                      f"{_num(event.get('reaction_interval'))} s, deceleration "
                      f"{_num(event.get('deceleration'))} m/s^2")
    else:
        bottom.text(0.5, 0.5, "no approach events", ha="center", transform=bottom.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _num(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.3f}"
