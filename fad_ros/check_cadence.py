"""A realtime node's periodic checks, carried by its input callbacks while inputs flow.

Every timer firing wakes two threads of the EventsExecutor (its timers thread, then the
executor's): with its 500 Hz and 100 Hz timers slowed to 1 Hz, the human made as few
context switches a tick as its bare counterpart and cost 20-35 % less CPU (BENCHMARKS.md,
"Checks carried by the inputs"). So each check runs at the end
of an input callback once it is due, on the executor thread as before, and the timer only
backs them up: at `backup` s while the callbacks carry them, at the checks' own period
(`fast`) once it finds that no callback ran them for that long (the inputs stopped, or come
slower), until inputs come faster than the checks again. A silence is then seen by a check
at most `backup` + 2 `fast` s after it began. The executor's idleness is measured here too
(`idle_since_asked`: the longest time without an input callback or a firing of this timer):
longer than the cadence allows, the node itself was starved (`GraphNode._check_stale`).
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

__all__ = ["CheckCadence", "backup_period"]


def backup_period(fast: float, stale_timeout: float) -> float:
    """The timer's period while inputs carry the checks (s): a quarter of the stale
    timeout, so that in a silence the executor is idle for half as long as the starvation
    test (half the stale timeout) allows."""
    return max(fast, stale_timeout / 4)


class CheckCadence:
    """Runs each `(period, check)` at most every `period` s: from `after_input` (an input
    callback has returned) when due, and from its own timer when the inputs do not."""

    def __init__(self, node, checks: Sequence[tuple[float, Callable[[], None]]],
                 backup: float, clock):
        self.checks = [[period, check, 0.0] for period, check in checks]  # [.., next due]
        self.fast = min(period for period, _ in checks)
        self.backup = backup  # at least `fast` (backup_period)
        self.last_active = None  # when the executor last ran an input callback or the timer
        self.longest_idle = 0.0  # s, since `idle_since_asked`
        self.last_input = None  # when an input callback last returned
        self.carried = False  # the inputs carry the checks: the timer is at `backup`
        self.timer = node.create_timer(self.fast, self.on_timer, clock=clock)

    def retune(self, backup: float) -> None:
        self.backup = backup
        if self.carried:
            self._period(self.backup)

    def idle_since_asked(self) -> float:
        """The longest the executor went without an input callback or a firing of this
        timer since the last call (s; the time before its first is not counted)."""
        longest, self.longest_idle = self.longest_idle, 0.0
        return longest

    def _active(self, now: float) -> None:
        if self.last_active is not None:
            self.longest_idle = max(self.longest_idle, now - self.last_active)
        self.last_active = now

    def after_input(self) -> None:
        now = time.monotonic()
        self._active(now)
        recent = self.last_input is not None and now - self.last_input < self.fast
        self.last_input = now
        self.run_due(now, self.fast / 8)
        if recent and not self.carried:  # inputs come faster than the checks are due
            self.carried = True
            self._period(self.backup)

    def on_timer(self) -> None:
        now = time.monotonic()
        self._active(now)
        if self.carried:  # only the callbacks have run them since it began
            if now - self.last_input < self.fast:
                return  # and still do
            self.carried = False  # they stopped: the timer takes over at once
            self._period(self.fast)
        self.run_due(now, self.fast / 2)

    def run_due(self, now: float, early: float) -> None:
        """Run the checks due by `now` + `early` (s): the timer, at the fast period itself,
        must not miss every other check by its jitter; an input, every tick, must not run
        them a tick early."""
        for entry in self.checks:
            period, check, due = entry
            if now + early >= due:
                entry[2] = now + period
                check()

    def _period(self, seconds: float) -> None:
        self.timer.timer_period_ns = round(seconds * 1e9)
        self.timer.reset()  # from now: the next firing one new period away
