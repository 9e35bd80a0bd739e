"""The per-tick scheme with the tracker and the K_A governor in the loop.

Every `track_every` s of run time the window that ends at that tick is fitted
(`tracking.window_ticks`, the drift taken away: `tracking.DRIFT_DEGREE`), the governor
decides, and the decision takes effect `governor_delay` s later: the effective K_A then
moves toward it at `KA_slew` (`fad_control.gain_slew`); a decision with no gain ends the
run in the safe state there. Everything depends on the record alone, so this is what a
lockstep run with `governor` on must do, tick for tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from fad_analysis.operator.governor import Decision, Governor
from fad_analysis.operator.report import fit_record
from fad_analysis.operator.tracking import DRIFT_DEGREE, update_due, window_ticks
from fad_analysis.theory.scheme import SchemeRun, run_scheme
from fad_control.gain_slew import GainSlew
from fad_core.tick import period_ns

__all__ = ["GovernedRun", "Update", "run_governed", "decide_at"]


@dataclass(frozen=True)
class Update:
    tick: int  # the window's last tick
    effective_tick: int  # the tick from which the decision is in force
    decision: Decision


@dataclass
class GovernedRun:
    run: SchemeRun
    KA: np.ndarray  # the effective K_A of each tick
    updates: list[Update] = field(default_factory=list)
    safe_state: dict[str, Any] | None = None  # {"t": s, "reason": ...}


def decide_at(p: Mapping[str, Any], governor: Governor, series: np.ndarray, tick: int
              ) -> Decision:
    """The governor's decision from the window of `series` (SchemeRun's rows) ending at
    `tick`."""
    now = tick * period_ns(p["rate"]) * 1e-9
    ticks = window_ticks(p, tick)
    if ticks is None:
        return governor.decide(None, now, "not yet two whole periods of the perturbation")
    window = slice(*ticks)
    record = fit_record(p, series[0, window], series[3, window], series[1, window],
                        drift=DRIFT_DEGREE)
    if record.refusal is not None:
        return governor.decide(None, now, record.refusal["reason"])
    return governor.decide(record.fit, now)


def run_governed(p: Mapping[str, Any], duration: float | None = None) -> GovernedRun:
    """The scheme of `p` with the governor on from tick 0 (`governor` need not be set)."""
    h = period_ns(p["rate"]) * 1e-9
    delay = int(round(p["governor_delay"] / h))
    governor = Governor(p)
    first = governor.first()
    slew = GainSlew(p, first.KA)
    gains: list[float] = []
    pending: list[Update] = []
    result = GovernedRun(None, None)  # type: ignore[arg-type]

    def each_tick(k: int, loop, series: np.ndarray) -> bool:
        while pending and pending[0].effective_tick <= k:
            update = pending.pop(0)
            if update.decision.KA is None:
                result.safe_state = {"t": k * h, "reason": update.decision.reason}
                gains.append(slew.KA)
                return False
            slew.target = update.decision.KA
        loop.controller.KA = slew.step()
        gains.append(loop.controller.KA)
        if update_due(p, k):
            update = Update(k, k + delay, decide_at(p, governor, series, k))
            result.updates.append(update)
            pending.append(update)
        return True

    result.run = run_scheme(p, duration, each_tick)
    result.KA = np.array(gains)
    return result
