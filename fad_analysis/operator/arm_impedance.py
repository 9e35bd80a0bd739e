"""The operator's arm as the device's recordings see it: an impedance, and its derivatives.

With the brain's command held (theta_vd constant) eqs. 3, 4 and 7 leave, for deviations,

    Z(s) Theta(s) = -la F_e(s),   Z(s) = J s^2 + B s + K + K Gp e^{-s d1} + K Gv s e^{-s d2}

and theta_h = (y_e + F_e / E) / la is measured: the carriage position and the force sensor
(eqs. 5, 6). The graph samples this: the arm holds each tick's F_e over the tick (a
zero-order hold, Zoh(s) = (1 - e^{-sh}) / (sh)), and the plant hears the hand `pipeline`
ticks L late, so the ratio of the recorded spectra is

    -la F_e / Theta = Z(s) e^{sLh} / Zoh(s)                       (`measured_impedance`)

(to (wh)^2 / 12 in the reflex terms, whose delayed samples the arm interpolates: 0.13 % at
20 Hz and 1 kHz). The parameters, in this order everywhere: J, B, K, Gp, Gv, d1, d2.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

__all__ = ["NAMES", "UNITS", "sampling_factor", "measured_impedance", "linear_jacobian",
           "regressors", "params_with", "to_linear", "from_linear", "gains_jacobian"]

NAMES = ("J", "B", "K", "Gp", "Gv", "d1", "d2")
UNITS = {"J": "kg m^2", "B": "N m s/rad", "K": "N m/rad", "Gp": "1", "Gv": "s", "d1": "s",
         "d2": "s"}


def sampling_factor(s: np.ndarray, h: float, lag_ticks: int) -> np.ndarray:
    """e^{sLh} / Zoh(s): what the graph's sampling does to the arm's impedance."""
    zoh = (1.0 - np.exp(-s * h)) / (s * h)
    return np.exp(s * lag_ticks * h) / zoh


def measured_impedance(theta: np.ndarray, s: np.ndarray, h: float, lag_ticks: int
                       ) -> np.ndarray:
    """Z(s) e^{sLh} / Zoh(s) for parameters `theta` (J, B, K, Gp, Gv, d1, d2), or for
    each row of an n x 7 `theta` (then n x lines)."""
    J, B, K, Gp, Gv, d1, d2 = np.moveaxis(np.asarray(theta, dtype=float), -1, 0)[..., None]
    z = J * s**2 + B * s + K + K * Gp * np.exp(-s * d1) + K * Gv * s * np.exp(-s * d2)
    return z * sampling_factor(s, h, lag_ticks)


def to_linear(theta: np.ndarray) -> np.ndarray:
    """(J, B, K, K Gp, K Gv, d1, d2): the coordinates the fit works in. The impedance is
    linear in them but for the delays, so that K traded against K Gp (the arm's stiffness
    against its position reflex, which a record often cannot separate) is a straight
    valley of the cost, not a curved one running off to Gp = 1000."""
    J, B, K, Gp, Gv, d1, d2 = theta
    return np.array([J, B, K, K * Gp, K * Gv, d1, d2])


def from_linear(phi: np.ndarray) -> np.ndarray:
    """The inverse of `to_linear`, for one point or rows of points."""
    J, B, K, a, b, d1, d2 = np.asarray(phi, dtype=float).T
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([J, B, K, a / K, b / K, d1, d2], axis=-1)


def gains_jacobian(phi: np.ndarray) -> np.ndarray:
    """d theta / d phi at `phi` (Gp = a / K, Gv = b / K)."""
    K, a, b = phi[2], phi[3], phi[4]
    out = np.eye(7)
    out[3, 2], out[3, 3] = -a / K**2, 1.0 / K
    out[4, 2], out[4, 4] = -b / K**2, 1.0 / K
    return out


def linear_jacobian(phi: np.ndarray, s: np.ndarray, h: float, lag_ticks: int) -> np.ndarray:
    """d(measured impedance)/d(phi): one complex column per coordinate of `to_linear`."""
    a, b, d1, d2 = phi[3], phi[4], phi[5], phi[6]
    e1, e2 = np.exp(-s * d1), np.exp(-s * d2)
    columns = np.stack([s**2, s, np.ones_like(s), e1, s * e2, -s * a * e1, -s**2 * b * e2],
                       axis=1)
    return columns * sampling_factor(s, h, lag_ticks)[:, None]


def regressors(s: np.ndarray, h: float, lag_ticks: int, d1: np.ndarray, d2: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For fixed delays the impedance is linear in (J, B, K, K Gp, K Gv): the columns
    s^2, s, 1 (lines x 3), e^{-s d1} (delays1 x lines) and s e^{-s d2} (delays2 x lines),
    each times the sampling factor."""
    g = sampling_factor(s, h, lag_ticks)
    fixed = np.stack([s**2, s, np.ones_like(s)], axis=1) * g[:, None]
    position = np.exp(-np.outer(d1, s)) * g
    velocity = s * np.exp(-np.outer(d2, s)) * g
    return fixed, position, velocity


def params_with(p: Mapping[str, float], theta) -> dict:
    """`p` with the operator's parameters `theta` in place."""
    return {**p, **dict(zip(NAMES, (float(v) for v in theta)))}
