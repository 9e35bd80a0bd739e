"""The augmenting controller of eq. 8, evaluated once per tick from that tick's samples.

    F_A = (KA - 1) F_e - Kd ye' - Kp ye

The motor holds F_A for a whole tick, which lags the stiff K_A E loop by half a tick; at
1 kHz that alone can destabilise it (see `fad_analysis.sampled`). With `zoh_lead` = 0.5 the
controller extrapolates F_e half a tick ahead to offset that lag; 0 is eq. 8 as written.
The controller knows only the force sensor and the carriage state: whether the plant is
simulated or real is not its business.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

__all__ = ["AugmentingController"]


@dataclass
class AugmentingController:
    KA: float
    Kd: float
    Kp: float
    zoh_lead: float = 0.0
    _previous_force: float | None = field(default=None, repr=False)

    @classmethod
    def from_params(cls, p: Mapping[str, float]) -> "AugmentingController":
        return cls(p["KA"], p["Kd"], p["Kp"], p["zoh_lead"])

    def retune(self, p: Mapping[str, float]) -> None:
        self.KA, self.Kd, self.Kp, self.zoh_lead = p["KA"], p["Kd"], p["Kp"], p["zoh_lead"]

    def motor_force(self, force_sensor: float, y_e: float, v_e: float) -> float:
        """F_A (N) from this tick's F_e (N), carriage position (m) and velocity (m/s)."""
        previous = force_sensor if self._previous_force is None else self._previous_force
        self._previous_force = force_sensor
        predicted = force_sensor + self.zoh_lead * (force_sensor - previous)
        return (self.KA - 1.0) * predicted - self.Kd * v_e - self.Kp * y_e
