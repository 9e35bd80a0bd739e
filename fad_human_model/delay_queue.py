"""A delay line of past samples, read with linear interpolation between ticks."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DelayQueue"]

# Delays within this many ticks of a whole number are read as whole, so that a delay of
# 0.04 s at 1 kHz is exactly 40 ticks and not 39.999999 (which would blend two samples).
WHOLE_TICK_TOLERANCE = 1e-9


class DelayQueue:
    """Holds the newest samples of one signal, one per tick.

    Before the first push the queue reads as its initial value everywhere: the arm starts
    at rest, so its past equals its present.
    """

    def __init__(self, initial: float, capacity: int = 2) -> None:
        # a list of Python floats: read four times a tick, where numpy's scalar indexing
        # cost more than the arithmetic
        self._buffer = [float(initial)] * max(int(capacity), 2)
        self._newest = 0  # index of the newest sample in the ring buffer

    @staticmethod
    def capacity_for(delay: float, period: float) -> int:
        """Samples needed to read `delay` seconds back at the start and end of a tick."""
        return int(math.ceil(delay / period)) + 2

    def ensure_capacity(self, capacity: int) -> None:
        """Grow (never shrink) the queue, keeping history; older slots take the oldest value."""
        size = len(self._buffer)
        if capacity <= size:
            return
        ordered = self.newest_first(size).tolist()
        grown = ordered + [ordered[-1]] * (capacity - size)
        self._buffer = grown[::-1]
        self._newest = capacity - 1

    def push(self, value: float) -> None:
        self._newest = (self._newest + 1) % len(self._buffer)
        self._buffer[self._newest] = float(value)

    def newest_first(self, count: int) -> np.ndarray:
        """The `count` newest samples, newest first."""
        size = len(self._buffer)
        return np.array([self._buffer[(self._newest - i) % size] for i in range(count)])

    def sample(self, ticks_back: int) -> float:
        """The sample `ticks_back` ticks before the newest (clamped to the oldest held)."""
        size = len(self._buffer)
        return self._buffer[(self._newest - min(ticks_back, size - 1)) % size]

    def read(self, lag_ticks: float) -> float:
        """The signal `lag_ticks` ticks before the newest sample, linearly interpolated.

        A lag of zero or less reads the newest sample: the queue never extrapolates.
        """
        plan = self.plan(lag_ticks)
        return self.read_tick(plan, plan)[0]  # the one definition of the interpolation

    @staticmethod
    def plan(lag_ticks: float) -> tuple[int, float]:
        """How `read` reads `lag_ticks` back: (whole ticks back, fraction of the next
        older sample; 0.0 for a whole lag). Made once per lag, read every tick."""
        if lag_ticks <= 0.0:
            return 0, 0.0
        whole = round(lag_ticks)
        if abs(lag_ticks - whole) < WHOLE_TICK_TOLERANCE:
            return whole, 0.0
        i = math.floor(lag_ticks)
        return i, lag_ticks - i

    def read_tick(self, start: tuple[int, float], end: tuple[int, float]
                  ) -> tuple[float, float]:
        """`read` of two lags' plans, the delayed signal at a tick's start and end, in one
        call (the arm reads two queues so every tick; unrolled, as `sample` is)."""
        buffer, newest = self._buffer, self._newest
        size = len(buffer)
        last = size - 1
        back, frac = start
        first = buffer[(newest - min(back, last)) % size]
        if frac:
            first = (1.0 - frac) * first + frac * buffer[(newest - min(back + 1, last)) % size]
        back, frac = end
        second = buffer[(newest - min(back, last)) % size]
        if frac:
            second = (1.0 - frac) * second + frac * buffer[(newest - min(back + 1, last)) % size]
        return first, second
