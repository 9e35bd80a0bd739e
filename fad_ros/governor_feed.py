"""A loop node's view of the K_A governor's decisions (parameter `governor`).

Every loop node follows GOVERNOR. The controller takes the decisions' gains; in lockstep
every node also holds its watchdog while a decision due by its next tick has not come (the
worker takes seconds; the plant holds its next state meanwhile), so that each decision
takes effect at the same tick in every run, and a run that waits for it is not mistaken
for a stalled peer. A decision overdue by HOLD_LIMIT is a stalled analysis node.
"""

from __future__ import annotations

import time
from typing import NamedTuple

from diagnostic_msgs.msg import DiagnosticArray

from fad_core.update_ticks import last_decision_due
from fad_msgs_py.names import GOVERNOR, GOVERNOR_STATUS, governor_decision_in
from fad_msgs_py.topics import qos_of

__all__ = ["GovernorFeed", "GainDecision", "HOLD_LIMIT"]

HOLD_LIMIT = 120.0  # s a lockstep run waits for one decision (one took 1-10 s of CPU once)


class GainDecision(NamedTuple):
    window_tick: int
    stamp: int  # ns: when it takes effect, on the run's clock
    KA: float | None  # None: no gain keeps the margin, the safe state
    reason: str


def decision_in(array: DiagnosticArray) -> GainDecision | None:
    """The governor's decision an array carries (None: none, or not readable)."""
    for status in array.status:
        if status.name != GOVERNOR_STATUS:
            continue
        try:
            tick, gain, reason = governor_decision_in({kv.key: kv.value for kv in status.values})
        except (KeyError, ValueError):
            return None
        stamp = array.header.stamp.sec * 1_000_000_000 + array.header.stamp.nanosec
        return GainDecision(tick, stamp, gain, reason)
    return None


class GovernorFeed:
    def __init__(self, node, params):
        self.params = params
        self.decisions: list[GainDecision] = []  # in order, not yet taken
        self.newest = -1  # the window tick of the newest decision received
        self._waiting: tuple[int, float] | None = None  # (tick, since when)
        node.create_subscription(DiagnosticArray, GOVERNOR, self.on_decision, qos_of(GOVERNOR))
        self.on_new = lambda: None  # the node's: a decision came

    def on_decision(self, array: DiagnosticArray) -> None:
        decision = decision_in(array)
        if decision is None or decision.window_tick <= self.newest:
            return
        self.newest = decision.window_tick
        self.decisions.append(decision)
        self.on_new()

    def missing(self, tick: int) -> int | None:
        """The window tick of a decision due by `tick` that has not come; None: none."""
        due = last_decision_due(self.params, tick)
        return due if due is not None and due > self.newest else None

    def hold(self, tick: int) -> tuple[str, float] | None:
        """(what is awaited, since when) while a decision due by `tick` has not come."""
        missing = self.missing(tick)
        if missing is None:
            self._waiting = None
            return None
        if self._waiting is None or self._waiting[0] != missing:
            self._waiting = (missing, time.monotonic())
        return f"K_A governor decision for the window ending at tick {missing}", \
            self._waiting[1]

    def taken_by(self, stamp: int) -> list[GainDecision]:
        """The decisions in effect by `stamp` (ns), in order, each given once."""
        taken = [d for d in self.decisions if d.stamp <= stamp]
        self.decisions = self.decisions[len(taken):]
        return taken
