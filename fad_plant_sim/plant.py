"""The ball-screw FAD: the carriage of eq. 2 and the flesh contact / force sensor of eq. 5.

    M ye'' + Kf ye' = F = F_A + F_e - W,   F_e = E (y_h - ye),   W = M g   (eqs. 1, 2, 5)

One tick goes from t_k to t_k + h: the motor force F_A_k is held (the drive's zero-order
hold), the hand position ramps linearly from y_h(t_k) to y_h(t_k + h) (both are known in
lockstep), and the carriage with the flesh spring is integrated exactly.
Options (off by default): motor force saturation, travel end-stops, a disturbance pulse,
the identification experiment's multisine perturbation (`fad_core.perturbation`) and
sensor noise on what the plant publishes (`reading`, `sensor_noise`).
The device's limits (`max_position`, `max_velocity`, `max_force`) are checked after every
tick: `past_limits` says which one the state went beyond (the node then puts the drive in
its safe state). The divergence guard (always on) raises `Diverged` once the state is
DIVERGENCE_FACTOR times past them: a run that keeps growing ends with a clear report,
never with NaN or inf.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np

from fad_core.perturbation import multisine_for
from fad_core.trajectory import equilibrium_angles
from fad_core.tick import HoldDiscretization, period_ns
from fad_plant_sim.sensor_noise import SensorNoise

__all__ = ["PlantState", "PlantModel", "plant_dynamics", "Diverged", "DIVERGENCE_FACTOR"]

#: How far past the device's limits a state is taken as numerically diverged.
DIVERGENCE_FACTOR = 1000.0


class Diverged(ArithmeticError):
    """The carriage state left the physical limits: the message says where and when."""


class PlantState(NamedTuple):
    k: int  # tick index
    y_e: float  # carriage position (m)
    v_e: float  # carriage velocity (m/s)
    force_sensor: float  # F_e = E (y_h - y_e), the force the human applies (N)
    total_force: float  # F over the tick that ended at t_k (N)
    motor_force: float  # F_A applied over that tick, after saturation (N)


def plant_dynamics(p: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of x = [ye, ye'] with inputs u = [y_h, F_A + F_dist - W]."""
    M, Kf, E = p["M"], p["Kf"], p["E"]
    A = np.array([[0.0, 1.0], [-E / M, -Kf / M]])
    Bu = np.array([[0.0, 0.0], [E / M, 1.0 / M]])
    return A, Bu


class PlantModel:
    """Carriage state and options; `step(F_A, y_h_next)` is one tick."""

    def __init__(self, params: Mapping[str, float], y_h: float | None = None):
        self.k = 0
        self.x = [0.0, 0.0]
        theta_h, _ = equilibrium_angles(params, 0.0)
        self.y_h = params["la"] * theta_h if y_h is None else y_h
        self.applied = 0.0
        self.end_stop_contacts = 0  # ticks that ended on an end-stop
        self.past_limits = ""  # which device limit the last state went beyond, if any
        self.retune(params)
        self.applied = self.params["M"] * self.params["g"] - self.force_sensor()

    def retune(self, params: Mapping[str, float]) -> None:
        self.params = dict(params)
        self.h = period_ns(params["rate"]) * 1e-9
        self.hold = HoldDiscretization.of(*plant_dynamics(params), self.h)
        self.perturbation = multisine_for(params)
        self.noise = SensorNoise(params)
        self._last_disturbance: tuple[int, float] | None = None  # (tick, N): asked 4 times

    def force_sensor(self) -> float:
        return self.params["E"] * (self.y_h - self.x[0])

    def state(self) -> PlantState:
        fe = self.force_sensor()
        weight = self.params["M"] * self.params["g"]
        total = self.applied + self._disturbance(self.k - 1) + fe - weight
        return PlantState(self.k, float(self.x[0]), float(self.x[1]), float(fe),
                          float(total), float(self.applied))

    def reading(self) -> PlantState:
        """The state as the device's sensors measure it: what the plant publishes."""
        state = self.state()
        if not self.noise.on:
            return state
        n_y, n_v, n_f = self.noise.at(self.k)
        return PlantState(state.k, state.y_e + n_y, state.v_e + n_v, state.force_sensor + n_f,
                          state.total_force, state.motor_force)

    def saturate(self, motor_force: float) -> float:
        limit = self.params["motor_force_limit"]
        return float(np.clip(motor_force, -limit, limit)) if limit > 0 else motor_force

    def _disturbance(self, k: int) -> float:
        """The pulse and the perturbation on the carriage over tick k, remembered for the
        tick last asked about (`state` and `step` ask in tick order)."""
        if self._last_disturbance is not None and self._last_disturbance[0] == k:
            return self._last_disturbance[1]
        p = self.params
        t = k * self.h
        active = p["pulse_force"] != 0.0 and p["pulse_start"] <= t < p["pulse_start"] + \
            p["pulse_duration"]
        pulse = p["pulse_force"] if active else 0.0
        value = pulse + (self.perturbation(t) if self.perturbation is not None else 0.0)
        self._last_disturbance = (k, value)
        return value

    def step(self, motor_force: float, y_h_next: float) -> PlantState:
        """Advance one tick: F_A held, y_h ramping to `y_h_next`; return the new state."""
        self.applied = self.saturate(motor_force)
        push = self.applied + self._disturbance(self.k) - self.params["M"] * self.params["g"]
        self.x = self.hold.step((*self.x, self.y_h, push, y_h_next, push))
        self.y_h = y_h_next
        self.k += 1
        if self.params["end_stops"]:
            self._clamp_to_travel()
        state = self.state()
        self.past_limits = self._beyond(state, 1.0)
        if self.past_limits and self._beyond(state, DIVERGENCE_FACTOR):
            raise Diverged(f"diverged at t = {self.k * self.h:.3f} s: "
                           f"{self._beyond(state, DIVERGENCE_FACTOR)} (the run is unstable; "
                           "end_stops or a lower K_A would bound it)")
        return state

    def _beyond(self, state: PlantState, factor: float) -> str:
        """'' within `factor` times the device's limits; else which value went past."""
        p = self.params
        for what, value, limit, unit in (
                ("|y_e|", state.y_e, p["max_position"], "m"),
                ("|y_e'|", state.v_e, p["max_velocity"], "m/s"),
                ("|F_e|", state.force_sensor, p["max_force"], "N"),
                ("|F|", state.total_force, p["max_force"], "N")):
            if not abs(value) <= factor * limit:  # also catches NaN
                return f"{what} = {abs(value):.4g} {unit} > {factor * limit:g} {unit}"
        return ""

    def _clamp_to_travel(self) -> None:
        """An end-stop absorbs the impact: position clamped, velocity into the stop zeroed."""
        low, high = self.params["travel_min"], self.params["travel_max"]
        if self.x[0] < low:
            self.x = [low, max(self.x[1], 0.0)]
        elif self.x[0] > high:
            self.x = [high, min(self.x[1], 0.0)]
        else:
            return
        self.end_stop_contacts += 1
