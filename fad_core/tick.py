"""The per-tick contract every node follows: tick times and how a node integrates one tick.

Tick k of a run at `rate` Hz happens at t_k = k * period_ns nanoseconds of sim time. Within
a tick a node integrates its linear dynamics exactly (matrix exponential) with its inputs
either held (zero-order hold) or ramped linearly between two known samples (first-order
hold). The sampled-data analysis in `fad_analysis.theory.sampled` models exactly this.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from operator import mul

import numpy as np

__all__ = ["period_ns", "tick_time", "HoldDiscretization"]


def period_ns(rate: float) -> int:
    """Tick period in integer nanoseconds, so that stamps are exact."""
    return int(round(1e9 / rate))


def tick_time(k: int, rate: float) -> float:
    """Time of tick k in seconds."""
    return k * period_ns(rate) * 1e-9


@dataclass(frozen=True)
class HoldDiscretization:
    """Exact one-tick map of x' = A x + B u with u ramping from u0 to u1 over the tick.

    x1 = Ad x0 + G0 u0 + G1 u1.  With u0 == u1 this is the zero-order hold.
    """

    Ad: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    # each row of [Ad G0 G1] as Python floats: `step` runs once a tick in a node, where
    # numpy's per-call cost on 2 x 4 matrices was several times the arithmetic
    _rows: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        rows = np.hstack([self.Ad, self.G0, self.G1]).tolist()
        object.__setattr__(self, "_rows", tuple(map(tuple, rows)))

    @classmethod
    def of(cls, A: np.ndarray, B: np.ndarray, h: float) -> "HoldDiscretization":
        # imported here: scipy.linalg would cost every node that needs only tick times
        # (the controller, the runner) up to a second of start-up
        from scipy.linalg import expm
        n, m = B.shape
        # Van Loan's block exponential: integrates the state, the held input and the ramp.
        big = np.zeros((n + 2 * m, n + 2 * m))
        big[:n, :n] = A * h
        big[:n, n:n + m] = B * h
        big[n:n + m, n + m:] = np.eye(m)
        block = expm(big)
        gamma_hold = block[:n, n:n + m]
        gamma_ramp = block[:n, n + m:]
        return cls(block[:n, :n], gamma_hold - gamma_ramp, gamma_ramp)

    def step(self, inputs: tuple) -> list[float]:
        """x1 from (*x0, *u0, *u1): the state and the inputs at the tick's two ends, floats
        in one tuple."""
        return [sum(map(mul, row, inputs)) for row in self._rows]


def tick_count(p) -> int:
    """Ticks in a run: 0 .. N-1, every 1 kHz topic holds exactly N messages in lockstep."""
    return max(1, int(round(p["duration"] * 1e9 / period_ns(p["rate"]))))
