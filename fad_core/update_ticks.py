"""When the live tracker's updates and the K_A governor's decisions fall, in ticks, and
the gain in force before the first decision.

Pure functions of the parameters, shared by the analysis node (which makes the updates)
and the loop's nodes (which, in lockstep, wait for each decision due by the tick they are
at, so that it takes effect at the same tick in every run).
"""

from __future__ import annotations

from typing import Any, Mapping

from fad_core.tick import period_ns

__all__ = ["update_every", "update_due", "decision_delay", "last_decision_due",
           "starting_gain"]


def _ticks(p: Mapping[str, Any], seconds: float) -> int:
    return int(round(seconds / (period_ns(p["rate"]) * 1e-9)))


def update_every(p: Mapping[str, Any]) -> int:
    """Ticks between two updates: `track_every` seconds of run time (0: no updates)."""
    return _ticks(p, p["track_every"])


def update_due(p: Mapping[str, Any], tick: int) -> bool:
    """Whether an update is made with the window that ends at `tick`: every
    `track_every` seconds of run time, counted from tick 0 (0: never)."""
    every = update_every(p)
    return every > 0 and tick > 0 and tick % every == 0


def decision_delay(p: Mapping[str, Any]) -> int:
    """Ticks from a governor decision's window end to its taking effect."""
    return _ticks(p, p["governor_delay"])


def last_decision_due(p: Mapping[str, Any], tick: int) -> int | None:
    """The window tick of the newest governor decision in effect by `tick`; None: none."""
    every = update_every(p)
    if every <= 0:
        return None
    last = (tick - decision_delay(p)) // every * every
    return last if last > 0 else None


def starting_gain(p: Mapping[str, Any]) -> float:
    """The gain in force before the governor's first decision: the request KA, within
    [KA_min, KA_max]."""
    return float(min(max(p["KA"], p["KA_min"]), p["KA_max"]))
