"""Test-only oracle: the delay equations solved by the method of steps with SciPy's DOP853.

Independent of fad_analysis.theory.simulate (fixed-step RK4 + Hermite history): adaptive steps,
tight tolerances, the history read from the dense output of earlier intervals. Written
from eqs. 1-8 directly, in first-order form, without the package's state-space helpers.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from fad_core.trajectory import equilibrium_angles, lift_for


def solve_reference(p, duration, sample_times):
    J, B, K, Gp, Gv, E, la = (p[s] for s in ("J", "B", "K", "Gp", "Gv", "E", "la"))
    M, Kf, KA, Kd, Kp, d1, d2 = (p[s] for s in ("M", "Kf", "KA", "Kd", "Kp", "d1", "d2"))
    W = M * p["g"]
    lift = lift_for(p)
    theta0, _ = equilibrium_angles(p, 0.0)
    x0 = np.array([theta0, 0.0, 0.0, 0.0])
    pieces = []  # (t_start, t_end, dense solution)

    def past(t):
        if t <= 0.0:
            return x0
        for start, end, sol in reversed(pieces):
            if start - 1e-12 <= t <= end + 1e-12:  # break points carry rounding
                return sol(min(max(t, start), end))
        raise AssertionError(f"history at {t} not yet computed")

    def rhs(t, x):
        theta, omega, y, v = x
        delayed_theta = past(t - d1)[0] if d1 > 0 else theta
        delayed_omega = past(t - d2)[1] if d2 > 0 else omega
        theta_vd, rate_vd = lift(t)
        theta_v = theta_vd + Gp * (theta_vd - delayed_theta) + Gv * (rate_vd - delayed_omega)
        f_e = E * (la * theta - y)                      # eqs. 5, 6
        tau_h = -la * f_e                               # eq. 7
        f_a = (KA - 1.0) * f_e - Kd * v - Kp * y        # eq. 8
        return [omega, (tau_h - B * omega - K * (theta - theta_v)) / J,  # eq. 3
                v, (f_a + f_e - W - Kf * v) / M]        # eqs. 1, 2

    interval = min(d for d in (d1, d2) if d > 0)
    breaks = sorted(set(np.append(np.arange(0.0, duration, interval), duration)) |
                    {p["lift_start"], p["lift_start"] + p["lift_duration"]})
    breaks = [b for b in breaks if b <= duration]
    x = x0
    for start, end in zip(breaks[:-1], breaks[1:]):
        sol = solve_ivp(rhs, (start, end), x, method="DOP853", rtol=1e-11, atol=1e-13,
                        dense_output=True)
        assert sol.success, sol.message
        pieces.append((start, end, sol.sol))
        x = sol.y[:, -1]
    return np.array([past(t) for t in sample_times])
