"""The safe state of the FAD: hold the load, ramped in, latched until the node restarts.

Holding force, with W = M g the load's weight and B_s = `safe_damping`:

    F_hold = W - B_s ye'

It carries the load (gravity compensation) and brings the carriage to rest (damping),
whatever the human does. The motor force moves from its last command F_0 to F_hold along
a smoothstep s(a) = 3a^2 - 2a^3, a = t / `safe_ramp`, so it is continuous and starts and
ends with zero slope: never a step, even when the fault strikes mid-lift.

Both the controller (its sensors went stale) and the plant's drive (its command went
stale, or came from a second publisher) use it. Pure: time is handed in, in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

__all__ = ["FailSafe"]


@dataclass
class _Trip:
    reason: str
    start_force: float
    start_time: float


class FailSafe:
    def __init__(self, params: Mapping[str, float]):
        self.trip_info: _Trip | None = None
        self.retune(params)

    def retune(self, params: Mapping[str, float]) -> None:
        self.weight = params["M"] * params["g"]
        self.damping = params["safe_damping"]
        self.ramp = params["safe_ramp"]

    @property
    def tripped(self) -> bool:
        return self.trip_info is not None

    @property
    def reason(self) -> str:
        return self.trip_info.reason if self.trip_info else ""

    def trip(self, reason: str, last_command: float, now: float) -> bool:
        """Enter the safe state (once: the first reason is kept); True if this call entered it."""
        if self.trip_info is not None:
            return False
        self.trip_info = _Trip(reason, last_command, now)
        return True

    def holding_force(self, v_e: float) -> float:
        return self.weight - self.damping * v_e

    def command(self, now: float, v_e: float) -> float:
        """The motor force (N) at time `now` (s) for carriage velocity `v_e` (m/s)."""
        trip = self.trip_info
        a = min(1.0, max(0.0, (now - trip.start_time) / self.ramp))
        blend = a * a * (3.0 - 2.0 * a)
        return (1.0 - blend) * trip.start_force + blend * self.holding_force(v_e)
