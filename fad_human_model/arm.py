"""The human arm of eqs. 3-4: a servo model with delayed position and velocity reflexes.

    J th'' + B th' + K (th - th_v) = tau_h,            tau_h = -la F_e      (eqs. 3, 7)
    th_v = th_vd + Gp (th_vd - th(t - d1)) + Gv (th_vd' - th'(t - d2))      (eq. 4)

One tick of length h goes from t_k to t_k + h: the interaction force F_e_k is held, the
delayed samples th(t - d1) and th'(t - d2) ramp linearly between their values at the two
ends of the tick (read from delay queues with interpolation), and so does the brain's
command; the arm's own dynamics are integrated exactly.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np

from fad_human_model.delay_queue import DelayQueue
from fad_core.trajectory import (MinimumJerkLift, equilibrium_angles, lift_for,
                                        steady_force)
from fad_core.operator_schedule import OPERATOR, largest, operator_at, parse_schedule
from fad_core.tick import HoldDiscretization, period_ns

__all__ = ["ArmState", "ArmModel"]


class ArmState(NamedTuple):
    k: int  # tick index
    theta: float  # arm angle theta_h (rad)
    omega: float  # arm rate (rad/s)
    y_h: float  # hand position la * theta_h (m)
    torque: float  # external joint torque tau_h over the last tick (N m)
    theta_vd: float  # the brain's virtual desired angle (rad)


def arm_dynamics(p: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of x = [th, th'] with inputs u = [th(t-d1), th'(t-d2), r, F_e].

    r = (1 + Gp) th_vd + Gv th_vd' is the brain's part of K th_v / K.
    """
    J, B, K, Gp, Gv, la = (p[s] for s in ("J", "B", "K", "Gp", "Gv", "la"))
    A = np.array([[0.0, 1.0], [-K / J, -B / J]])
    Bu = np.array([[0.0, 0.0, 0.0, 0.0], [-K * Gp / J, -K * Gv / J, K / J, -la / J]])
    return A, Bu


class ArmModel:
    """The arm, its reflex delay queues and the brain's trajectory; `step(F_e)` is one tick."""

    def __init__(self, params: Mapping[str, float], trajectory: MinimumJerkLift | None = None):
        theta0, _ = equilibrium_angles(params, 0.0)
        self.k = 0
        self.x = [theta0, 0.0]
        self.force = steady_force(params, 0.0)
        self.theta_queue = DelayQueue(theta0)
        self.omega_queue = DelayQueue(0.0)
        self.retune(params, trajectory)

    def retune(self, params: Mapping[str, float],
               trajectory: MinimumJerkLift | None = None) -> None:
        """Apply new parameters; the arm's state and its reflex history carry over.

        With an `operator_schedule` the operator's parameters follow it from the values
        given (`fad_core.operator_schedule`). Retuned during a run, the operator's
        parameters set now take effect now, the others stay as in force, and of the
        schedule only the changes that begin from now on are kept (one under way ends)."""
        previous = getattr(self, "params", None)
        self.params = dict(params)
        self.h = period_ns(params["rate"]) * 1e-9
        self.trajectory = trajectory or lift_for(params)
        changes = parse_schedule(params.get("operator_schedule", ""))
        base = {name: params[name] for name in OPERATOR}
        if previous is not None and self.k > 0:
            now = self.k * self.h
            changes = tuple(c for c in changes if c.at >= now)
            base = {**self.operator, **{name: params[name] for name in OPERATOR
                                        if params[name] != previous[name]}}
        self.base, self.schedule = base, changes
        for queue, delay in ((self.theta_queue, "d1"), (self.omega_queue, "d2")):
            queue.ensure_capacity(DelayQueue.capacity_for(largest(base, changes, delay), self.h))
        self._desired: dict[int, tuple[float, float]] = {}  # tick -> trajectory, two newest
        self._apply(operator_at(base, changes, self.k * self.h))

    def _apply(self, operator: Mapping[str, float]) -> None:
        """Put the operator's parameters in force: reflex lags, gains, the arm's one-tick map."""
        self.operator = dict(operator)
        p = {**self.params, **operator}
        self.lag1 = p["d1"] / self.h
        self.lag2 = p["d2"] / self.h
        # how each queue is read at a tick's two ends (th(t - d1), th'(t - d2))
        self._theta_reads = (DelayQueue.plan(self.lag1), DelayQueue.plan(self.lag1 - 1.0))
        self._omega_reads = (DelayQueue.plan(self.lag2), DelayQueue.plan(self.lag2 - 1.0))
        self._gains = (1.0 + p["Gp"], p["Gv"])
        self._next_reference = None  # (tick, r) of the tick after the last step, these gains
        self.hold = HoldDiscretization.of(*arm_dynamics(p), self.h)

    def desired(self, k: int) -> tuple[float, float]:
        """(th_vd, th_vd') at tick k; each tick asks for k and k + 1, so the two newest
        are kept."""
        found = self._desired.get(k)
        if found is None:
            found = self._desired[k] = self.trajectory(k * self.h)
            if len(self._desired) > 2:
                del self._desired[min(self._desired)]
        return found

    def reference(self, k: int) -> float:
        """r = (1 + Gp) th_vd + Gv th_vd' at tick k."""
        theta_vd, rate_vd = self.desired(k)
        position_gain, velocity_gain = self._gains
        return position_gain * theta_vd + velocity_gain * rate_vd

    def state(self) -> ArmState:
        theta, omega = self.x
        la = self.params["la"]
        return ArmState(self.k, float(theta), float(omega), float(la * theta),
                        -la * self.force, self.desired(self.k)[0])

    def _follow_schedule(self, now: float) -> None:
        """The operator in force at run time `now`. A change that has ended becomes the
        base, so that ticks before the next change cost a comparison, not `operator_at`."""
        if not self.schedule or now < self.schedule[0].at:
            return
        operator = operator_at(self.base, self.schedule, now)
        if operator != self.operator:
            self._apply(operator)
        while self.schedule and now >= self.schedule[0].at + self.schedule[0].ramp:
            self.base = operator_at(self.base, self.schedule[:1], now)
            self.schedule = self.schedule[1:]

    def step(self, force: float) -> ArmState:
        """Advance one tick with the interaction force F_e (N) held; return the new state.
        (Once a tick in the human node: written for few Python calls, each value computed
        as `reference`, `DelayQueue.read` and `state` compute it.)"""
        k = self.k
        if self.schedule:
            self._follow_schedule(k * self.h)
        self.force = force
        theta_start, theta_end = self.theta_queue.read_tick(*self._theta_reads)
        omega_start, omega_end = self.omega_queue.read_tick(*self._omega_reads)
        known = self._next_reference
        r_start = known[1] if known is not None and known[0] == k else self.reference(k)
        theta_vd, rate_vd = self.desired(k + 1)
        position_gain, velocity_gain = self._gains
        r_end = position_gain * theta_vd + velocity_gain * rate_vd
        self._next_reference = (k + 1, r_end)
        self.x = x = self.hold.step((*self.x, theta_start, omega_start, r_start, force,
                                     theta_end, omega_end, r_end, force))
        self.k = k + 1
        theta, omega = x
        self.theta_queue.push(theta)
        self.omega_queue.push(omega)
        la = self.params["la"]
        return ArmState(k + 1, theta, omega, la * theta, -la * force, theta_vd)
