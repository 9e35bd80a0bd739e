"""The effective K_A moving toward the governor's target at a bounded rate.

F_A = (K_A - 1) F_e - ...: a step of K_A by dK steps F_A by dK F_e (at the paper's 2 N, a
move from 125 to 160 would be a 70 N jolt). Moved by at most `KA_slew` h per tick, F_A
changes by at most KA_slew h F_e per tick from the gain (0.2 N at 100/s, 1 kHz, 2 N).
"""

from __future__ import annotations

from typing import Mapping

from fad_core.tick import period_ns

__all__ = ["GainSlew"]


class GainSlew:
    def __init__(self, p: Mapping[str, float], KA: float):
        self.KA = float(KA)  # in force this tick
        self.target = float(KA)
        self.retune(p)

    def retune(self, p: Mapping[str, float]) -> None:
        self.step_limit = p["KA_slew"] * period_ns(p["rate"]) * 1e-9

    def step(self) -> float:
        """The gain of the next tick: one bounded step toward the target."""
        move = min(max(self.target - self.KA, -self.step_limit), self.step_limit)
        self.KA = self.target if abs(self.target - self.KA) <= self.step_limit else \
            self.KA + move
        return self.KA
