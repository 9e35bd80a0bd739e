"""The augmenting controller of eq. 8, evaluated once per tick from that tick's samples.

    F_A = (KA - 1) F_e - Kd ye' - Kp ye

The motor holds F_A for a whole tick, which lags the stiff K_A E loop by half a tick; at
1 kHz that alone can destabilise it (see `fad_analysis.theory.sampled`). With `zoh_lead` = 0.5 the
controller extrapolates F_e half a tick ahead to offset that lag; 0 is eq. 8 as written.
The controller knows only the force sensor and the carriage state: whether the plant is
simulated or real is not its business.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

__all__ = ["AugmentingController", "augmenting_force"]


def augmenting_force(KA, Kd, Kp, zoh_lead, force, previous_force, y_e, v_e):
    """Eq. 8 with the lead: F_A from F_e (and the previous tick's), ye and ye'. The one
    definition of the law: the controller node evaluates it on numbers, the sampled-data
    analysis (`fad_analysis.theory.sampled`) on the rows of its transition matrix."""
    predicted = force + zoh_lead * (force - previous_force)
    return (KA - 1.0) * predicted - Kd * v_e - Kp * y_e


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
        return augmenting_force(self.KA, self.Kd, self.Kp, self.zoh_lead, force_sensor,
                                previous, y_e, v_e)
