"""The safe state of the FAD: hold the load where it was, ramped in, latched until restart.

Holding force, with W = M g the load's weight, y_0 the carriage position at the trip,
B_s = `safe_damping` and K_s = `safe_stiffness`:

    F_hold = W - B_s ye' - K_s (ye - y_0)

It carries the load (gravity compensation), brings the carriage to rest (damping) and
holds it at the trip point (stiffness) while the human keeps pushing: with K_s = 0 the
person's push, no longer augmented, would drift it (0.13 m in 7 s in the K_A = 20 lift).
The motor force moves from its last command F_0 to F_hold along a smoothstep
s(a) = 3a^2 - 2a^3, a = t / `safe_ramp`, so it is continuous and starts and ends with zero
slope: never a step, even when the fault strikes mid-lift. Both F_0 and the command stay
within the device's force limit `max_force`: a divergent last command (or a runaway
carriage's damping) must not become the drive's first act of the safe state.

F_hold is eq. 8 with K_A = 1, Kd = B_s, Kp = K_s (plus constants), so the loop it closes
with the human is the paper's with those gains: `hold_loop_params` gives them, and the
whole analysis (critical delay, spectrum, sampled radius) applies to the safe state too.

Both the controller (its sensors went stale) and the plant's drive (its command went
stale, or came from a second publisher) use it. Pure: time is handed in, in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

__all__ = ["FailSafe", "hold_loop_params"]


def hold_loop_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """The parameters of eq. 8 that the holding force amounts to (for the analysis)."""
    return {**params, "KA": 1.0, "Kd": params["safe_damping"], "Kp": params["safe_stiffness"],
            "zoh_lead": 0.0}


@dataclass
class _Trip:
    reason: str
    start_force: float
    start_time: float
    position: float  # the carriage position held (m)


class FailSafe:
    def __init__(self, params: Mapping[str, float]):
        self.trip_info: _Trip | None = None
        self.retune(params)

    def retune(self, params: Mapping[str, float]) -> None:
        self.weight = params["M"] * params["g"]
        self.damping = params["safe_damping"]
        self.stiffness = params["safe_stiffness"]
        self.ramp = params["safe_ramp"]
        self.force_limit = params["max_force"]

    def limited(self, force: float) -> float:
        """`force` within the device's limit (a non-finite one: the load's weight)."""
        if not math.isfinite(force):
            return self.weight
        return max(-self.force_limit, min(self.force_limit, force))

    @property
    def tripped(self) -> bool:
        return self.trip_info is not None

    @property
    def reason(self) -> str:
        return self.trip_info.reason if self.trip_info else ""

    @property
    def held_position(self) -> float:
        return self.trip_info.position

    def trip(self, reason: str, last_command: float, now: float, position: float) -> bool:
        """Enter the safe state (once: the first reason is kept); True if this call entered it.

        `position` (m) is the carriage position to hold: where it was at the trip.
        """
        if self.trip_info is not None:
            return False
        self.trip_info = _Trip(reason, self.limited(last_command), now, position)
        return True

    def holding_force(self, y_e: float, v_e: float) -> float:
        return self.weight - self.damping * v_e - self.stiffness * (y_e - self.held_position)

    def command(self, now: float, y_e: float, v_e: float) -> float:
        """The motor force (N) at time `now` (s) for carriage position `y_e` (m) and
        velocity `v_e` (m/s)."""
        trip = self.trip_info
        a = min(1.0, max(0.0, (now - trip.start_time) / self.ramp))
        blend = a * a * (3.0 - 2.0 * a)
        return self.limited((1.0 - blend) * trip.start_force
                            + blend * self.holding_force(y_e, v_e))
