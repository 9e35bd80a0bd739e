"""The per-tick scheme with the tracker and the K_A governor in the loop.

Every `track_every` s of run time the window that ends at that tick is fitted
(`tracking.window_ticks`, its drift taken away: DRIFT_DEGREE), the governor
decides, and the decision takes effect `governor_delay` s later: the effective K_A then
moves toward it at `KA_slew` (`fad_control.gain_slew`); a decision with no gain ends the
run in the safe state there. Everything depends on the record alone, so this is what a
lockstep run with `governor` on must do, tick for tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from fad_analysis.operator.arm_impedance import NAMES
from fad_analysis.operator.governor import Decision, Governor
from fad_analysis.operator.report import fit_record
from fad_analysis.operator.tracking import update_due, window_ticks
from fad_analysis.theory.scheme import SchemeRun, run_scheme
from fad_control.gain_slew import GainSlew
from fad_core.tick import period_ns
from fad_core.update_ticks import decision_delay

__all__ = ["GovernedRun", "Update", "run_governed", "decide_at", "DRIFT_DEGREE"]

# A changing operator drifts the force and position the arm holds at; in the governor's
# short windows a quadratic drift (and the loop's own free mode, `window_trend`) is taken
# away before the lines are read: 2 s windows of a co-contraction then kept a median SNR
# of 6-35 where they had 1. Not in the tracker's long windows, where the drift let a
# window across an operator swap pass as one arm.
DRIFT_DEGREE = 2


@dataclass(frozen=True)
class Update:
    tick: int  # the window's last tick
    effective_tick: int  # the tick from which the decision is in force
    decision: Decision


@dataclass(frozen=True)
class GovernedRun:
    run: SchemeRun
    KA: np.ndarray  # the effective K_A of each tick
    updates: list[Update] = field(default_factory=list)
    safe_state: dict[str, Any] | None = None  # {"t": s, "reason": ...}


def decide_at(p: Mapping[str, Any], governor: Governor, t: np.ndarray, force: np.ndarray,
              y_e: np.ndarray, tick: int) -> tuple[Decision, dict[str, Any]]:
    """The governor's decision from the window ending at `tick` of samples at times `t`
    (s of run time, ascending), and what the window gave: {"window_s", "estimate",
    "p_value"} (none where it could not tell), and "free_mode" where the loop's own free
    ringing stood out of it and was taken away."""
    h = period_ns(p["rate"]) * 1e-9
    now = tick * h
    ticks = window_ticks(p, tick)
    if ticks is None:
        return governor.decide(None, now, "not yet two whole periods of the perturbation "
                               "past its first"), {}
    k = np.rint(np.asarray(t) / h).astype(np.int64)
    window = (k >= ticks[0]) & (k < ticks[1])
    # times from the ticks, as the scheme makes them: a recorder's (stamp - origin) 1e-9
    # differs in the last bit, and the decisions then did in the 14th digit
    record = fit_record(p, k[window] * h, force[window], y_e[window], drift=DRIFT_DEGREE)
    seen = {"window_s": [ticks[0] * h, ticks[1] * h]}
    mode = None if record.spectra is None else record.spectra.mode
    if mode is not None:  # the ringing taken away (`window_trend`)
        seen["free_mode"] = {"growth_per_s": mode.real, "frequency_hz": mode.imag / (2 * np.pi)}
    if record.refusal is not None:
        return governor.decide(None, now, record.refusal["reason"], ticks[0] * h), seen
    seen.update(estimate=dict(zip(NAMES, map(float, record.fit.theta))),
                p_value=float(record.fit.p_value))
    return governor.decide(record.fit, now, window_start=ticks[0] * h), seen


def run_governed(p: Mapping[str, Any], duration: float | None = None) -> GovernedRun:
    """The scheme of `p` with the governor on from tick 0 (`governor` need not be set)."""
    h = period_ns(p["rate"]) * 1e-9
    delay = decision_delay(p)
    governor = Governor(p)
    first = governor.first()
    slew = GainSlew(p, first.KA)
    gains: list[float] = []
    updates: list[Update] = []
    pending: list[Update] = []
    safe_state: dict[str, Any] = {}

    def each_tick(k: int, loop, series: np.ndarray) -> bool:
        while pending and pending[0].effective_tick <= k:
            update = pending.pop(0)
            if update.decision.KA is None:
                safe_state.update(t=k * h, reason=update.decision.reason)
                gains.append(slew.KA)
                return False
            slew.target = update.decision.KA
        loop.controller.KA = slew.step()
        gains.append(loop.controller.KA)
        if update_due(p, k):
            decision, _ = decide_at(p, governor, series[0, :k + 1], series[3, :k + 1],
                                    series[1, :k + 1], k)
            update = Update(k, k + delay, decision)
            updates.append(update)
            pending.append(update)
        return True

    run = run_scheme(p, duration, each_tick)
    return GovernedRun(run, np.array(gains), updates, safe_state or None)
