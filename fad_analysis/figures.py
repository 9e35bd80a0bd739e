"""The paper's stability figures as PNG (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import BoundaryNorm, ListedColormap  # noqa: E402

from fad_analysis.theory.independent import crossing_curves, stability_chart  # noqa: E402
from fad_analysis.theory.paper import FIG4_POINTS  # noqa: E402
from fad_msgs_py.names import FORCE_SENSOR, MOTOR_FORCE, PLANT_STATE  # noqa: E402

__all__ = ["plot_sweep", "plot_crossing_curves", "plot_chart", "plot_boundaries_vs_gain",
           "plot_time_series", "plot_bag"]


def _mark_points(ax) -> None:
    for name, (d1, d2) in FIG4_POINTS.items():
        ax.plot(d1, d2, "o", color="tab:blue", ms=4)
        ax.annotate(name, (d1, d2), textcoords="offset points", xytext=(4, 3), fontsize=8)


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(exist_ok=True)  # a folder asked for (--out, --plots); its parent exists
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_sweep(values: Sequence[float], curves: Mapping[str, Sequence[float | None]],
               name: str, path: str | Path) -> Path:
    """Fig. 2 (and more): critical delays against a swept parameter."""
    fig, ax = plt.subplots(figsize=(6, 4))
    labels = {"d_c": "equal delays $d_c$", "d1_c": "$d_1$ alone ($d_2=0$)",
              "d2_c": "$d_2$ alone ($d_1=0$)"}
    for key, series in curves.items():
        ys = np.array([np.nan if v is None else v for v in series], dtype=float)
        ax.plot(values, ys, label=labels.get(key, key))
    ax.set_xlabel(name)
    ax.set_ylabel("critical delay (s)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_crossing_curves(p: Mapping[str, float], d1_max: float, d2_max: float,
                         path: str | Path) -> Path:
    """Fig. 3a: the stability crossing curves at the parameters' K_A."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for branch in crossing_curves(p, d1_max, d2_max).branches:
        ax.plot(branch[:, 0], branch[:, 1], color="tab:red", lw=1.2)
    _mark_points(ax)
    ax.set(xlim=(0, d1_max), ylim=(0, d2_max), xlabel="$d_1$ (s)", ylabel="$d_2$ (s)",
           title=f"Stability crossing curves, $K_A$ = {p['KA']:g}")
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def plot_chart(p: Mapping[str, float], d1_max: float, d2_max: float, path: str | Path,
               n1: int = 200, n2: int = 200, chart=None,
               progress: Callable[[int, int], None] | None = None) -> Path:
    """The stability chart: regions labelled by the number of unstable roots."""
    chart = chart or stability_chart(p, d1_max, d2_max, n1, n2, progress)
    top = max(int(chart.unstable.max()), 2)
    levels = np.arange(0, top + 3, 2) - 1
    colors = ["#ffffff"] + [plt.cm.OrRd(x) for x in np.linspace(0.3, 0.9, len(levels) - 2)]
    fig, ax = plt.subplots(figsize=(6.4, 4.5))
    mesh = ax.pcolormesh(chart.d1, chart.d2, chart.unstable, shading="nearest",
                         cmap=ListedColormap(colors), norm=BoundaryNorm(levels, len(colors)))
    cbar = fig.colorbar(mesh, ax=ax, ticks=np.arange(0, top + 1, 2))
    cbar.set_label("roots in Re s > 0 (white: stable)")
    for branch in crossing_curves(p, d1_max, d2_max).branches:
        ax.plot(branch[:, 0], branch[:, 1], color="k", lw=0.8)
    _mark_points(ax)
    ax.set(xlim=(0, d1_max), ylim=(0, d2_max), xlabel="$d_1$ (s)", ylabel="$d_2$ (s)",
           title=f"Stability chart, $K_A$ = {p['KA']:g}")
    return _save(fig, path)


def plot_boundaries_vs_gain(p: Mapping[str, float], gains: Sequence[float], d1_max: float,
                            d2_max: float, path: str | Path) -> Path:
    """Fig. 3b: the crossing curves for a range of K_A, coloured by K_A."""
    fig, ax = plt.subplots(figsize=(6.4, 4.5))
    norm = plt.Normalize(min(gains), max(gains))
    for gain in gains:
        for branch in crossing_curves({**p, "KA": gain}, d1_max, d2_max, 2000).branches:
            ax.plot(branch[:, 0], branch[:, 1], color=plt.cm.viridis(norm(gain)), lw=0.8)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax, label="$K_A$")
    ax.set(xlim=(0, d1_max), ylim=(0, d2_max), xlabel="$d_1$ (s)", ylabel="$d_2$ (s)",
           title="Crossing curves for %g <= $K_A$ <= %g" % (min(gains), max(gains)))
    return _save(fig, path)


def plot_time_series(run, p: Mapping[str, float], path: str | Path) -> Path:
    """Figs. 4-6 style: carriage position and human force against time."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 5), sharex=True)
    top.plot(run.t, run.y_e, lw=1)
    top.set_ylabel("$y_e$ (m)")
    bottom.plot(run.t, run.force_sensor, lw=1, color="tab:red")
    bottom.set_ylabel("$F_e$ (N)")
    bottom.set_xlabel("t (s)")
    top.set_title(f"$K_A$ = {p['KA']:g}, $d_1$ = {p['d1']:g} s, $d_2$ = {p['d2']:g} s, "
                  f"$G_v$ = {p['Gv']:g}")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


def plot_bag(data, folder: str | Path) -> list[Path]:
    """Figs. 4-6 style plots of a recorded run: y_e, F_e and F_A against time."""
    folder = Path(folder)
    paths = []
    for topic, label, name, column in (
            (PLANT_STATE, "$y_e$ (m)", "carriage.png", 0),
            (FORCE_SENSOR, "$F_e$ (N)", "human_force.png", None),
            (MOTOR_FORCE, "$F_A$ (N)", "motor_force.png", None)):
        stamps, y = data.in_time_order(topic, column)
        if not stamps.size:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 3.2))
        ax.plot((stamps - stamps[0]) * 1e-9, y, lw=1)
        ax.set(xlabel="t (s)", ylabel=label, title=f"{topic}, $K_A$ = {data.params['KA']:g}, "
               f"$d_1$ = {data.params['d1']:g} s, $d_2$ = {data.params['d2']:g} s")
        ax.grid(True, alpha=0.3)
        paths.append(_save(fig, folder / name))
    return paths
