"""The brain's virtual desired trajectory theta_vd: a minimum-jerk lift, then hold.

The brain aims the *carriage* at a target height and commands the virtual arm angle that
holds the hand there in steady state against the force it expects to feel.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

__all__ = ["steady_force", "equilibrium_angles", "MinimumJerkLift", "lift_for", "input_quiet_from",
           "input_quiet_over", "last_second"]


def last_second(stamps_ns: np.ndarray) -> np.ndarray:
    """Which of the (sorted) stamps fall in the run's last second: within 1 s of the last
    one, so 1000 samples at 1 kHz; every sample of a shorter run. The one window of "the
    human force over the last second" the runner and the bag report both give."""
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    if not stamps_ns.size:
        return np.zeros(0, dtype=bool)
    return stamps_ns > stamps_ns[-1] - 1_000_000_000


def steady_force(p: Mapping[str, float], ye: float) -> float:
    """Force F_e the human applies at rest with the carriage at `ye` (N).

    At rest eqs. 1, 2 and 8 give 0 = F_A + F_e - W with F_A = (KA - 1) F_e - Kp ye,
    so F_e = (W + Kp ye) / KA: the paper's headline (about 1.9 N for 24 kg).
    """
    return (p["M"] * p["g"] + p["Kp"] * ye) / p["KA"]


def equilibrium_angles(p: Mapping[str, float], ye: float) -> tuple[float, float]:
    """(theta_h, theta_vd) that hold the carriage at rest at `ye` (rad).

    The flesh is compressed by F_e / E (eq. 5), so y_h = ye + F_e / E and theta_h = y_h / la
    (eq. 6). At rest eqs. 3, 4 and 7 give K (1 + Gp)(theta_vd - theta_h) = la F_e.
    """
    force = steady_force(p, ye)
    theta_h = (ye + force / p["E"]) / p["la"]
    theta_vd = theta_h + p["la"] * force / (p["K"] * (1.0 + p["Gp"]))
    return theta_h, theta_vd


@dataclass(frozen=True)
class MinimumJerkLift:
    """theta_vd(t): `start` until `t0`, a minimum-jerk move to `end` over `duration`, hold."""

    start: float
    end: float
    t0: float
    duration: float

    def __call__(self, t: float) -> tuple[float, float]:
        """(theta_vd, d theta_vd / dt) at time t (rad, rad/s)."""
        tau = (t - self.t0) / self.duration
        if tau <= 0.0:
            return self.start, 0.0
        if tau >= 1.0:
            return self.end, 0.0
        span = self.end - self.start
        shape = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
        slope = 30.0 * tau**2 * (1.0 - tau) ** 2
        return self.start + span * shape, span * slope / self.duration


def lift_for(p: Mapping[str, float]) -> MinimumJerkLift:
    """The lift of the carriage from 0 to `lift_height` described by the parameters."""
    _, start = equilibrium_angles(p, 0.0)
    _, end = equilibrium_angles(p, p["lift_height"])
    return MinimumJerkLift(start, end, p["lift_start"], p["lift_duration"])


def input_quiet_from(p: Mapping[str, float]) -> float:
    """When the model's input is quiet (s): after the lift and any disturbance pulse. Before,
    a run's data hold the input-driven transient, which is not free growth or decay."""
    start = p["lift_start"] + p["lift_duration"] if p["lift_height"] else 0.0
    if p["pulse_force"]:
        start = max(start, p["pulse_start"] + p["pulse_duration"])
    return start


def input_quiet_over(p: Mapping[str, float], first: float, last: float) -> bool:
    """Whether the input is quiet over the whole of [first, last] (s from the run's
    start): after the lift and any pulse, and before a perturbation's multisine, which
    drives the loop from `perturb_start` to the end (a forced response, not free motion)."""
    driven_from = p["perturb_start"] if p["perturb_rms"] else float("inf")
    return first >= input_quiet_from(p) and last < driven_from
