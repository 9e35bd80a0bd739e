"""A fixed-rate loop on the wall clock for realtime mode, in its own thread.

rcl timers skip a period whenever a callback runs late, so under load a 1 kHz timer
delivers less than 1 kHz. This loop keeps absolute deadlines t0 + k h instead: a late tick
is followed by on-time ones and the average rate stays exact; only a stall of more than
`MAX_BEHIND` ticks drops ticks (and counts them). An exception in a tick ends the loop
and is kept in `failure` for the node to raise on its executor thread.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

from fad_msgs_py.tick import period_ns

__all__ = ["FixedRateLoop"]

MAX_BEHIND = 50


class FixedRateLoop:
    """Calls `tick(index)` at t0 + index * period: index counts periods since the start,
    skipped ones included, so that a tick's nominal time is known exactly."""

    def __init__(self, rate: float, tick: Callable[[int], None]):
        self.period = period_ns(rate)
        self.tick = tick
        self.ticks = 0
        self.dropped = 0
        self.failure: Exception | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="fad-realtime")

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)

    def _run(self) -> None:
        deadline = time.monotonic_ns()
        while not self._stop.is_set():
            wait = deadline - time.monotonic_ns()
            if wait > 0:
                time.sleep(wait * 1e-9)
            try:
                self.tick(self.ticks + self.dropped)
            except Exception as exc:  # noqa: BLE001 - handed to the node, never lost
                self.failure = exc
                return
            self.ticks += 1
            deadline += self.period
            behind = (time.monotonic_ns() - deadline) // self.period
            if behind > MAX_BEHIND:
                self.dropped += behind
                deadline += behind * self.period
