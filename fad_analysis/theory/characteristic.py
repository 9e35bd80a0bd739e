"""The characteristic quasi-polynomial of the human-FAD loop, derived from eqs. 1-8.

With x = [theta_h, theta_h', y_e, y_e'] the loop is the delay equation

    x' = A0 x + A1 x(t - d1) + A2 x(t - d2) + (inputs W, theta_vd, theta_vd')

and its characteristic function is (J M) det(sI - A0 - A1 e^{-s d1} - A2 e^{-s d2})

    P(s; d1, d2) = a(s) + b(s) e^{-s d1} + c(s) e^{-s d2}
    R(s) = M s^2 + (Kd + Kf) s + Kp + KA E                      (carriage + controller)
    a(s) = (J s^2 + B s + K + E la^2) R(s) - KA E^2 la^2
    b(s) = K Gp R(s),   c(s) = K Gv s R(s)

which is eq. 9 with its C_i (eqs. 10-14) once their typos are mended: eq. 12 has "E t_a"
for E la^2 and drops d1 from e^{-s d1}. Polynomials are numpy coefficient arrays, highest
power first.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

__all__ = ["QuasiPolynomial", "quasi_polynomial", "state_space", "zero_delay_coefficients"]


@dataclass(frozen=True)
class QuasiPolynomial:
    """P(s) = a(s) + b(s) e^{-s d1} + c(s) e^{-s d2}."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def __call__(self, s, d1: float, d2: float):
        s = np.asarray(s, dtype=complex)
        return (np.polyval(self.a, s) + np.polyval(self.b, s) * np.exp(-s * d1)
                + np.polyval(self.c, s) * np.exp(-s * d2))

    def derivative(self, s, d1: float, d2: float):
        """dP/ds."""
        s = np.asarray(s, dtype=complex)
        e1, e2 = np.exp(-s * d1), np.exp(-s * d2)
        return (np.polyval(np.polyder(self.a), s)
                + (np.polyval(np.polyder(self.b), s) - d1 * np.polyval(self.b, s)) * e1
                + (np.polyval(np.polyder(self.c), s) - d2 * np.polyval(self.c, s)) * e2)

    def at_zero_delay(self) -> np.ndarray:
        return np.polyadd(np.polyadd(self.a, self.b), self.c)

    def equal_delay(self) -> tuple[np.ndarray, np.ndarray]:
        """(a, b + c): P(s; d, d) = a(s) + (b + c)(s) e^{-s d}."""
        return self.a, np.polyadd(self.b, self.c)


def quasi_polynomial(p: Mapping[str, float]) -> QuasiPolynomial:
    """a(s), b(s), c(s) of the module docstring from the physical parameters."""
    M, Kf, J, B, K, Gp, Gv, E, la, KA, Kd, Kp = (
        p[s] for s in ("M", "Kf", "J", "B", "K", "Gp", "Gv", "E", "la", "KA", "Kd", "Kp"))
    carriage = np.array([M, Kd + Kf, Kp + KA * E])
    arm = np.array([J, B, K + E * la**2])
    a = np.polysub(np.polymul(arm, carriage), [KA * E**2 * la**2])
    b = K * Gp * carriage
    c = np.polymul([K * Gv, 0.0], carriage)
    return QuasiPolynomial(a, b, c)


def zero_delay_coefficients(p: Mapping[str, float]) -> np.ndarray:
    """[A4, A3, A2, A1, A0] of eqs. 16-20."""
    return quasi_polynomial(p).at_zero_delay()


def state_space(p: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A0, A1, A2) of x' = A0 x + A1 x(t - d1) + A2 x(t - d2), x = [th, th', ye, ye']."""
    M, Kf, J, B, K, Gp, Gv, E, la, KA, Kd, Kp = (
        p[s] for s in ("M", "Kf", "J", "B", "K", "Gp", "Gv", "E", "la", "KA", "Kd", "Kp"))
    A0 = np.zeros((4, 4))
    A0[0, 1] = 1.0
    A0[1] = [-(K + E * la**2) / J, -B / J, E * la / J, 0.0]  # eqs. 3, 4, 7
    A0[2, 3] = 1.0
    # re-derived from eq. 8 by hand on purpose, not from fad_control (tests/test_models.py)
    A0[3] = [KA * E * la / M, 0.0, -(Kp + KA * E) / M, -(Kd + Kf) / M]  # eqs. 1, 2, 5, 8
    A1 = np.zeros((4, 4))
    A1[1, 0] = -K * Gp / J
    A2 = np.zeros((4, 4))
    A2[1, 1] = -K * Gv / J
    return A0, A1, A2
