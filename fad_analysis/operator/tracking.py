"""Tracking the operator while the graph runs: `fad-analysis identify` over a sliding window.

The window is the newest whole periods of the multisine (at most `track_window` seconds,
at least two periods: the noise estimate needs them) that lie past the perturbation's first
period (its transient). Over whole periods a periodic excitation's lines are exact wherever
the window starts, so the same identification as a whole record applies unchanged. What an
update says depends only on the samples of its window, never on when a worker got to it:
two lockstep runs give the same updates.

An operator who changed inside the window is not one arm: the residual test then usually
says "not identifiable", and the update says the window cannot tell.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from fad_analysis.operator.report import identification
from fad_core.perturbation import multisine_for
from fad_core.tick import period_ns

__all__ = ["window_ticks", "track", "update_due"]


def window_ticks(p: Mapping[str, Any], newest: int) -> tuple[int, int] | None:
    """[first, end) ticks of the window that ends with tick `newest`; None while the
    perturbation has not yet given two whole periods past its transient."""
    excitation = multisine_for(p)
    if excitation is None:
        return None
    h = period_ns(p["rate"]) * 1e-9
    per_period = int(round(excitation.period / h))
    settled = int(np.ceil((excitation.start + excitation.period) / h - 1e-9))
    end = newest + 1
    periods = min(int(p["track_window"] / excitation.period + 1e-9), (end - settled) // per_period)
    if periods < 2:
        return None
    return end - periods * per_period, end


def update_due(p: Mapping[str, Any], tick: int) -> bool:
    """Whether an update is made with the window that ends at `tick`: every
    `track_every` seconds of run time, counted from tick 0 (0: never)."""
    every = int(round(p["track_every"] / (period_ns(p["rate"]) * 1e-9)))
    return every > 0 and tick > 0 and tick % every == 0


def track(p: Mapping[str, Any], t: np.ndarray, force: np.ndarray, y_e: np.ndarray,
          KA: float | None = None) -> dict[str, Any]:
    """The update for samples `t` (s), `force` (N), `y_e` (m) whose last is the newest
    tick: `identify`'s JSON contract for the window, with the window itself
    (`window_s`), for the gain `KA` in force (default p's)."""
    newest = int(round(t[-1] / (period_ns(p["rate"]) * 1e-9)))
    ticks = window_ticks(p, newest)
    if ticks is None:
        reason = ("no perturbation (perturb_rms = 0): tracking needs one" if
                  multisine_for(p) is None else "not yet two whole periods of the "
                  "perturbation past its first")
        return {"identifiable": False, "reason": f"cannot tell: {reason}", "window_s": None}
    take = slice(t.size - (ticks[1] - ticks[0]), t.size)
    doc = identification(p, t[take], force[take], y_e[take], KA=KA).doc
    return {**doc, "window_s": [float(t[take][0]), float(t[-1])]}
