"""The paper's own route to the equal-delay crossings: Rekasius substitution and Routh in T.

e^{-s d} = (1 - T s) / (1 + T s) (eq. 24) turns P(s; d, d) into a polynomial of degree 5
whose coefficients are affine in T (eq. 26). A root pair sits on the imaginary axis where
the s^1 entry of its Routh array vanishes (B11 = 0 in section 5). The Routh first column is
Delta_k / Delta_{k-1}, ratios of Hurwitz minors, so B11 = 0 is Delta_{n-1}(T) = 0: a
polynomial in T whose real roots are the candidates; the s^2 row is the auxiliary
polynomial B21 s^2 + B0 giving w. Delays follow from d = (2 / w)(arctan(w T) + l pi) (eq. 25
prints "+ l pi" outside the 2 / w: the period in d is 2 pi / w).
This is independent of `single_delay`, and the tests check that both agree.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial

from fad_analysis.theory.characteristic import QuasiPolynomial

__all__ = ["RekasiusRoot", "substituted_coefficients", "hurwitz_minor", "rekasius_crossings"]


@dataclass(frozen=True)
class RekasiusRoot:
    T: float
    omega: float  # rad/s; imaginary for the roots the paper discards (T = 2.44372)
    real_omega: bool

    def delays(self, max_delay: float) -> list[float]:
        if not self.real_omega:
            return []
        base = 2.0 / self.omega * np.arctan(self.omega * self.T)
        period = 2.0 * np.pi / self.omega
        first = base if base > 0 else base + period
        return list(np.arange(first, max_delay, period))


def substituted_coefficients(quasi: QuasiPolynomial) -> list[Polynomial]:
    """Coefficients of (1 + T s) P(s; d, d) after eq. 24, highest power of s first, in T."""
    a, q = quasi.equal_delay()
    # (1 + T s) a(s) + (1 - T s) q(s):  s^k coefficient = a_k + q_k + T (a_{k-1} - q_{k-1})
    n = len(a)  # degree of a is n - 1, the result has degree n
    a_low = np.concatenate([np.asarray(a, float)[::-1], [0.0]])
    q_low = np.concatenate([np.asarray(q, float)[::-1], np.zeros(n + 1 - len(q))])
    coeffs = []
    for k in range(n, -1, -1):
        const = a_low[k] + q_low[k]
        slope = (a_low[k - 1] - q_low[k - 1]) if k >= 1 else 0.0
        coeffs.append(Polynomial([const, slope]))
    return coeffs


def _hurwitz_entry(coeffs: list[Polynomial], row: int, col: int) -> Polynomial:
    index = 2 * (col + 1) - (row + 1)  # H[i][j] = c_{2j - i} (1-based, c_0 leading)
    return coeffs[index] if 0 <= index < len(coeffs) else Polynomial([0.0])


def hurwitz_minor(coeffs: list[Polynomial], order: int) -> Polynomial:
    """Leading principal minor Delta_order of the Hurwitz matrix, as a polynomial in T."""
    total = Polynomial([0.0])
    for perm in itertools.permutations(range(order)):
        sign = 1
        for i in range(order):
            for j in range(i + 1, order):
                if perm[i] > perm[j]:
                    sign = -sign
        term = Polynomial([float(sign)])
        for i, j in enumerate(perm):
            term = term * _hurwitz_entry(coeffs, i, j)
        total = total + term
    return total


def rekasius_crossings(quasi: QuasiPolynomial) -> list[RekasiusRoot]:
    """Real T with B11(T) = 0 and the w they give, ascending in T."""
    coeffs = substituted_coefficients(quasi)
    n = len(coeffs) - 1
    delta_last = hurwitz_minor(coeffs, n - 1)  # numerator of B11
    delta_prev = hurwitz_minor(coeffs, n - 2)  # numerator of B21 (and denominator of B11)
    delta_prev2 = hurwitz_minor(coeffs, n - 3)
    roots = []
    for T in delta_last.roots():
        if abs(T.imag) > 1e-9 * max(1.0, abs(T)):
            continue
        T = float(T.real)
        b21 = delta_prev(T) / delta_prev2(T)  # s^2 entry of the first column
        w_squared = coeffs[-1](T) / b21  # auxiliary polynomial B21 s^2 + B0 = 0
        roots.append(RekasiusRoot(T, float(np.sqrt(abs(w_squared))), bool(w_squared > 0)))
    return sorted(roots, key=lambda r: r.T)
