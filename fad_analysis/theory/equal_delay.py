"""Equal delays d1 = d2 = d: the critical delay and every crossing, by two methods."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from fad_analysis.theory.characteristic import quasi_polynomial
from fad_analysis.theory.rekasius import RekasiusRoot, rekasius_crossings
from fad_analysis.theory.single_delay import DelaySweep, delay_sweep

__all__ = ["EqualDelayResult", "equal_delay", "critical_delays"]


@dataclass(frozen=True)
class EqualDelayResult:
    sweep: DelaySweep  # direct method: crossings, directions, unstable counts per interval
    rekasius: list[RekasiusRoot]  # the paper's route, for comparison

    @property
    def stable_at_zero_delay(self) -> bool:
        return self.sweep.unstable_at_zero == 0

    @property
    def critical(self):
        """The crossing at d_c, or None (unstable at zero delay, or stable for all delays)."""
        if not self.stable_at_zero_delay or not self.sweep.crossings:
            return None
        return self.sweep.crossings[0]


def equal_delay(p: Mapping[str, float], max_delay: float = 2.0) -> EqualDelayResult:
    """Crossings for d1 = d2 = d < `max_delay` (s) by the direct method and by Rekasius."""
    q = quasi_polynomial(p)
    return EqualDelayResult(delay_sweep(*q.equal_delay(), max_delay=max_delay),
                            rekasius_crossings(q))


def critical_delays(p: Mapping[str, float], max_delay: float = 5.0) -> dict[str, float | None]:
    """d_c for equal delays, for d1 alone (d2 = 0) and for d2 alone (d1 = 0)."""
    q = quasi_polynomial(p)
    return {
        "d_c": delay_sweep(*q.equal_delay(), max_delay=max_delay).critical_delay,
        "d1_c": delay_sweep(np.polyadd(q.a, q.c), q.b, max_delay).critical_delay,
        "d2_c": delay_sweep(np.polyadd(q.a, q.b), q.c, max_delay).critical_delay,
    }
