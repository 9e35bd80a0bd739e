"""A fixed-rate loop on the wall clock for realtime mode, in its own thread.

rcl timers skip a period whenever a callback runs late, so under load a 1 kHz timer
delivers less than 1 kHz. This loop keeps absolute deadlines t0 + k h instead: a late tick
is followed by on-time ones and the average rate stays exact; only a stall of more than
`MAX_BEHIND` ticks drops ticks (and counts them). An exception in a tick ends the loop
and is kept in `failure` for the node to raise on its executor thread.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Callable

import numpy as np

from fad_core.tick import period_ns

__all__ = ["FixedRateLoop", "raise_priority", "tick_priority"]

MAX_BEHIND = 50
LATENESS_BIN_NS, LATENESS_BINS = 10_000, 10_000  # 10 us bins up to 100 ms


def raise_priority(priority: int, whole_process: bool = False) -> str:
    """Put the calling thread (or every thread of this process: the executor's and DDS's
    own) in SCHED_FIFO at `priority` (1-99; 0: leave it); say how it went. A FIFO thread
    preempts every ordinary one the moment it wakes, so a tick or an answer is not held up
    by the recorder, a probe or another graph's work. Only for threads that sleep between
    short bursts, and only once DDS has started: its discovery threads busy-wait on each
    other at start-up, and FIFO threads among them starved the machine."""
    if priority <= 0:
        return "off"
    threads = [int(t) for t in os.listdir("/proc/self/task")] if whole_process else [0]
    try:
        for thread in threads:
            if whole_process and _fifo_above(thread, priority):
                continue  # the tick thread, already above the rest (FixedRateLoop)
            os.sched_setscheduler(thread, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:  # no CAP_SYS_NICE or rtprio limit
        return f"not granted ({exc.strerror or exc})"
    return f"SCHED_FIFO {priority}" + (f", {len(threads)} threads" if whole_process else "")


def tick_priority(priority: int) -> int:
    """The tick thread's FIFO priority: one above its node's other threads (`priority`),
    so that it starts its tick the moment it wakes instead of waiting for a DDS or executor
    thread of the graph, FIFO at `priority`, to block (0: ordinary, as they are)."""
    return min(priority + 1, 99) if priority > 0 else 0


def _fifo_above(thread: int, priority: int) -> bool:
    try:
        return (os.sched_getscheduler(thread) == os.SCHED_FIFO
                and os.sched_getparam(thread).sched_priority > priority)
    except OSError:  # the thread has ended
        return False


class FixedRateLoop:
    """Calls `tick(index)` at t0 + index * period: index counts periods since the start,
    skipped ones included, so that a tick's nominal time is known exactly."""

    def __init__(self, rate: float, tick: Callable[[int], None], priority: int = 0):
        self.period = period_ns(rate)
        self.tick = tick
        self.priority = priority
        self.scheduling = "not started"
        self.ticks = 0
        self.dropped = 0
        self.failure: Exception | None = None
        # how late each tick started: a histogram, so that reading it is cheap (the GIL)
        self._lateness = np.zeros(LATENESS_BINS, dtype=np.int64)
        self._latest_max = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="fad-realtime")

    def lateness_us(self) -> dict[str, float]:
        """p50, p99 (to the bin's upper edge) and max of how late the ticks started (us)."""
        counts = np.cumsum(self._lateness)
        if not counts[-1]:
            return {}
        p50, p99 = (float(np.searchsorted(counts, q * counts[-1]) + 1) * LATENESS_BIN_NS * 1e-3
                    for q in (0.5, 0.99))
        return {"p50": p50, "p99": p99, "max": round(self._latest_max * 1e-3, 1)}

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Idempotent, and safe before `start` (a node stopped before its peers appeared)."""
        self._stop.set()
        if self._thread.ident is not None:
            self._thread.join(timeout=1.0)

    def _run(self) -> None:
        self.scheduling = raise_priority(self.priority)
        deadline = time.monotonic_ns()
        while not self._stop.is_set():
            wait = deadline - time.monotonic_ns()
            if wait > 0:
                time.sleep(wait * 1e-9)
            late = time.monotonic_ns() - deadline
            self._lateness[min(late // LATENESS_BIN_NS, LATENESS_BINS - 1)] += 1
            self._latest_max = max(self._latest_max, late)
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
