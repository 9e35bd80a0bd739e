"""The run page's figures as PNG bytes: the run over time, its live margins over time, and
the K_A governor's decisions where it ran.

Times are seconds from the carriage's first state, the run's own clock (sim time in
lockstep, the wall clock in realtime), as the report's `safe_state.at_s`.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from fad_msgs_py.names import FORCE_SENSOR, MOTOR_FORCE, PLANT_STATE

__all__ = ["run_figure", "margins_figure", "governor_figure", "EVENTS_DRAWN"]

EVENTS_DRAWN = 12  # events marked on the time axis (all of them are in the page's table)
POINTS_DRAWN = 20_000  # per signal; a longer one is drawn as its min-max envelope


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt
    out = io.BytesIO()
    fig.tight_layout()
    fig.savefig(out, format="png", dpi=100)
    plt.close(fig)
    return out.getvalue()


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _series(data, topic: str, column: int | None, origin: int) -> tuple[np.ndarray, np.ndarray]:
    stamps, values = data.in_time_order(topic, column)
    return (stamps - origin) * 1e-9, values


def _mark(axes, report: dict[str, Any], events: list[tuple[float, str]]) -> None:
    """The safe state (red) and the first EVENTS_DRAWN events (grey) on every axis."""
    trip = report.get("safe_state")
    for ax in axes:
        for at, _ in events[:EVENTS_DRAWN]:
            ax.axvline(at, color="0.6", lw=0.8, ls=":")
        if trip:
            ax.axvline(trip["at_s"], color="tab:red", lw=1.2, ls="--",
                       label=f"safe state ({trip['node']})")
    if trip:
        axes[0].legend(loc="best", fontsize=8)


def _draw(ax, t: np.ndarray, y: np.ndarray, color: str) -> None:
    """The signal, or for more than POINTS_DRAWN samples its envelope: the least and the
    largest value of each run of samples (an hour at 1 kHz, every oscillation's extent)."""
    if t.size <= POINTS_DRAWN:
        ax.plot(t, y, lw=0.9, color=color)
        return
    width = -(-t.size // POINTS_DRAWN)
    runs = np.pad(y, (0, -t.size % width), mode="edge").reshape(-1, width)  # the last, too
    ax.fill_between(t[::width], runs.min(axis=1), runs.max(axis=1), color=color,
                    lw=0.5, label=f"min-max of each {width} samples")
    ax.legend(loc="best", fontsize=7)


def run_figure(data, report: dict[str, Any], origin: int,
               events: list[tuple[float, str]]) -> bytes | None:
    """Human force F_e, carriage position y_e and motor force F_A against time, the
    safe state and the events marked; None if the bag holds none of them."""
    rows = [(FORCE_SENSOR, None, "$F_e$, human force (N)", "tab:red"),
            (PLANT_STATE, 0, "$y_e$, carriage (m)", "tab:blue"),
            (MOTOR_FORCE, None, "$F_A$, motor force (N)", "tab:green")]
    series = [(_series(data, topic, column, origin), label, color)
              for topic, column, label, color in rows]
    series = [s for s in series if s[0][0].size]
    if not series:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(len(series), 1, figsize=(9, 2.3 * len(series)), sharex=True,
                             squeeze=False)
    axes = axes[:, 0]
    for ax, ((t, y), label, color) in zip(axes, series):
        _draw(ax, t, y, color)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    _mark(axes, report, events)
    return _png(fig)


def margins_figure(data, report: dict[str, Any], origin: int,
                   events: list[tuple[float, str]]) -> bytes | None:
    """The sampled loop's predicted growth rate (live, from the analysis node) and the
    growth rate identified from the data, against time; points coloured by the level
    the analysis node gave. None without live margins in the bag."""
    rows = []
    for stamp, level, values in data.margins:
        try:
            rows.append(((stamp - origin) * 1e-9, level, float(values["sampled_growth_rate"]),
                         float(values["identified_growth_rate"])
                         if "identified_growth_rate" in values else np.nan))
        except (KeyError, ValueError):
            continue
    if not rows:
        return None
    plt = _pyplot()
    t = np.array([r[0] for r in rows])
    predicted = np.array([r[2] for r in rows])
    identified = np.array([r[3] for r in rows])
    colors = {"OK": "tab:green", "WARN": "tab:orange", "ERROR": "tab:red"}
    fig, ax = plt.subplots(figsize=(9, 3))
    ax.plot(t, predicted, lw=1, color="0.3", label="sampled loop, predicted")
    for level, color in colors.items():
        chosen = np.array([r[1] == level for r in rows])
        if chosen.any():
            ax.plot(t[chosen], predicted[chosen], "o", ms=4, color=color, label=level)
    if np.isfinite(identified).any():
        ax.plot(t, identified, "x", ms=5, color="tab:purple", label="identified from the data")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set(xlabel="t (s)", ylabel="growth rate (1/s)")
    ax.grid(True, alpha=0.3)
    _mark([ax], report, events)
    ax.legend(loc="best", fontsize=8)
    return _png(fig)


def governor_figure(data, report: dict[str, Any], origin: int, simulated: bool
                    ) -> bytes | None:
    """The K_A governor over the run: K_A requested and the governor's target (each
    decision from the moment it takes effect; the controller slews to it at KA_slew), the
    estimate's 95 % interval of the growth at that target and, for a simulated operator
    (`simulated`), the true growth at the gain in force; and the human force. None without
    governor decisions in the bag."""
    from fad_analysis.bag.governor_log import true_growth
    from fad_core.update_ticks import starting_gain
    decisions = sorted(data.governor, key=lambda d: d["t_s"])
    if not decisions:
        return None
    p = data.params
    t = np.array([d["t_s"] - origin * 1e-9 for d in decisions])
    target = np.array([np.nan if d["KA"] is None else d["KA"] for d in decisions])
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    gain, growth, force = axes
    gain.step(np.r_[0.0, t], np.r_[starting_gain(p), target], where="post", color="tab:blue",
              label="governor's target")
    gain.axhline(p["KA"], color="0.4", ls="--", lw=0.9, label="requested")
    gain.set_ylabel("$K_A$", fontsize=9)
    ci = [(x, d["growth_ci95"]) for x, d in zip(t, decisions) if d.get("growth_ci95")]
    if ci:
        x = np.array([c[0] for c in ci])
        low, high = (np.array([c[1][i] for c in ci]) for i in (0, 1))
        growth.vlines(x, low, high, color="tab:orange", lw=2,
                      label="estimate's 95 % interval at the target")
    if simulated:  # the gain in force just before each decision, and at the run's end
        in_force = np.r_[starting_gain(p), target[:-1]]
        truth = [np.nan if np.isnan(k) else true_growth(p, x, float(k))
                 for x, k in zip(t, in_force)]
        growth.plot(t, truth, "k.-", lw=0.8, ms=4, label="true growth at the gain in force")
    growth.axhline(-p["sigma_min"], color="tab:red", ls=":", lw=1,
                   label=f"-sigma_min ({p['sigma_min']:g} 1/s)")
    growth.axhline(0.0, color="k", lw=0.6)
    growth.set_ylabel("growth rate (1/s)", fontsize=9)
    (tf, f) = _series(data, FORCE_SENSOR, None, origin)
    if tf.size:
        _draw(force, tf, f, "tab:red")
    force.set_ylabel("$F_e$, human force (N)", fontsize=9)
    force.set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    _mark(axes, report, [])
    gain.legend(loc="best", fontsize=8)
    growth.legend(loc="best", fontsize=7)
    return _png(fig)
