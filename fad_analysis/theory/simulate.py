"""Continuous reference simulation of the delay equations (the paper's section 7 model).

    J th'' = -B th' - K th + K [(1 + Gp) th_vd + Gv th_vd' - Gp th(t - d1) - Gv th'(t - d2)]
             - la F_e                                               (eqs. 3, 4, 7)
    M ye'' = F_A + F_e - W - Kf ye' (+ disturbance pulse)          (eqs. 1, 2)
    F_e = E (la th - ye),  F_A = sat((KA - 1) F_e - Kd ye' - Kp ye) (eqs. 5, 6, 8)

Classical RK4 on a fixed step, the delayed states read from the stored solution by cubic
Hermite interpolation (fourth-order, like the stepper). The paper used RK4 at 1 ms in
Simulink; the default here is 0.1 ms. No sampling, no hold: this is the loop the paper's
analysis is about, and the oracle the node graph is tested against.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from fad_analysis.theory.characteristic import state_space
from fad_core.trajectory import equilibrium_angles, lift_for

__all__ = ["ContinuousRun", "simulate", "rk4_step_limit"]

_RK4_REACH = 2.5  # |h lambda| RK4 stays stable within: 2.79 on the real axis, 2.83 on the
                  # imaginary one; a little less, for the modes in between


@dataclass(frozen=True)
class ContinuousRun:
    t: np.ndarray
    x: np.ndarray  # columns th, th', ye, ye'
    force_sensor: np.ndarray  # F_e (N)
    motor_force: np.ndarray  # F_A (N)

    @property
    def y_e(self) -> np.ndarray:
        return self.x[:, 2]


class _History:
    """The solution so far on the step grid, read back by cubic Hermite interpolation."""

    def __init__(self, x0: np.ndarray, f0: np.ndarray, h: float, steps: int):
        self.h = h
        self.x = np.empty((steps + 1, x0.size))
        self.f = np.empty((steps + 1, x0.size))
        self.x[0], self.f[0] = x0, np.zeros_like(f0)  # at rest before t = 0
        self.count = 1

    def at(self, t: float, component: int) -> float:
        """One component of the state at time t (the initial state before t = 0)."""
        position = t / self.h
        i = min(int(position), self.count - 2)
        if t <= 0.0 or i < 0:
            return float(self.x[0, component])
        u = position - i
        x, f = self.x, self.f
        h00 = (1 + 2 * u) * (1 - u) ** 2
        h10 = u * (1 - u) ** 2
        h01 = u * u * (3 - 2 * u)
        h11 = u * u * (u - 1)
        return (h00 * x[i, component] + h01 * x[i + 1, component]
                + self.h * (h10 * f[i, component] + h11 * f[i + 1, component]))


def rk4_step_limit(p: Mapping[str, float]) -> float:
    """Largest step (s) at which RK4 is stable on this loop: `_RK4_REACH` over a bound on
    its fastest rate, |lambda(A0)| + ||A1|| + ||A2|| (the delayed terms add at most their
    norms). Conservative: beyond it the integration is not to be trusted at any delay."""
    A0, A1, A2 = state_space(p)  # only for the bound; the dynamics below are re-derived
    fastest = float(np.max(np.abs(np.linalg.eigvals(A0))) + np.linalg.norm(A1, 2)
                    + np.linalg.norm(A2, 2))
    return _RK4_REACH / fastest


def simulate(p: Mapping[str, float], duration: float | None = None, step: float = 1e-4
             ) -> ContinuousRun:
    """Integrate the loop from rest at y_e = 0 through the parameters' lift."""
    duration = p["duration"] if duration is None else duration
    steps = int(round(duration / step))
    J, B, K, Gp, Gv, E, la = (p[s] for s in ("J", "B", "K", "Gp", "Gv", "E", "la"))
    M, Kf, KA, Kd, Kp = (p[s] for s in ("M", "Kf", "KA", "Kd", "Kp"))
    d1, d2, weight, limit = p["d1"], p["d2"], p["M"] * p["g"], p["motor_force_limit"]
    lift = lift_for(p)
    pulse = (p["pulse_force"], p["pulse_start"], p["pulse_start"] + p["pulse_duration"])

    def forces(x):
        fe = E * (la * x[0] - x[2])
        # eq. 8 written out again on purpose: an independent reference (tests/test_models.py)
        fa = (KA - 1.0) * fe - Kd * x[3] - Kp * x[2]
        return fe, (float(np.clip(fa, -limit, limit)) if limit > 0 else fa)

    def rhs(t, x, history):
        theta_past = x[0] if d1 == 0.0 else history.at(t - d1, 0)
        omega_past = x[1] if d2 == 0.0 else history.at(t - d2, 1)
        theta_vd, rate_vd = lift(t)
        fe, fa = forces(x)
        push = pulse[0] if pulse[1] <= t < pulse[2] else 0.0
        torque = K * ((1 + Gp) * theta_vd + Gv * rate_vd - Gp * theta_past - Gv * omega_past)
        return np.array([
            x[1],
            (-B * x[1] - K * x[0] + torque - la * fe) / J,
            x[3],
            (fa + fe - weight - Kf * x[3] + push) / M,
        ])

    theta0, _ = equilibrium_angles(p, 0.0)
    x = np.array([theta0, 0.0, 0.0, 0.0])
    history = _History(x, x, step, steps)
    history.f[0] = rhs(0.0, x, history)
    t_grid = np.arange(steps + 1) * step
    for n in range(steps):
        t = t_grid[n]
        k1 = history.f[n]
        k2 = rhs(t + step / 2, x + step / 2 * k1, history)
        k3 = rhs(t + step / 2, x + step / 2 * k2, history)
        k4 = rhs(t + step, x + step * k3, history)
        x = x + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        history.x[n + 1] = x
        history.count = n + 2
        history.f[n + 1] = rhs(t + step, x, history)
    fe, fa = np.array([forces(row) for row in history.x]).T
    return ContinuousRun(t_grid, history.x.copy(), fe, fa)
