"""Rightmost characteristic roots at any (d1, d2): a spectral method, then Newton refinement.

The delay equation's infinitesimal generator is discretised by Chebyshev collocation on
[-tau, 0], tau = max(d1, d2) (Breda, Maset and Vermiglio); its eigenvalues approximate the
rightmost roots, which Newton's method on the scalar quasi-polynomial P(s) then refines to
machine precision. The number of unstable roots is also counted by the argument principle
(`argument`, no discretisation); where the two disagree the collocation order is raised,
and a disagreement that remains is reported (`Spectrum.resolved`), never hidden.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from fad_analysis.theory.argument import dominant_radius, unstable_count_argument
from fad_analysis.theory.characteristic import quasi_polynomial, state_space

__all__ = ["Spectrum", "rightmost_roots", "chebyshev_nodes"]

_START_NODES = 160  # the largest order tried first; raised only if the counts disagree
_MAX_NODES = 480  # 1924 x 1924 generator, a few seconds of eig


# s: below this longest delay the spectrum is found from the delay-free roots (a tick of
# even 1 MHz is 1e-6 s; the roots then differ from the delay-free ones by about s * tau)
TINY_DELAY = 1e-12


@dataclass(frozen=True)
class Spectrum:
    roots: np.ndarray  # the requested number of refined roots with Im >= 0, rightmost first
    nodes: int  # Chebyshev collocation order used
    unstable: int  # roots in Re s > 0, each complex pair twice, by the argument principle
    resolved: bool  # the spectral method found every one of them, and the count is certain

    @property
    def spectral_abscissa(self) -> float:
        return float(self.roots[0].real)

    @property
    def stable(self) -> bool:
        return self.unstable == 0 and self.spectral_abscissa < 0.0

    def unstable_count(self) -> int:
        """Roots in Re s > 0, counting each complex pair twice (all of them, not only the
        ones in `roots`)."""
        return self.unstable


def _pairs_twice(roots) -> int:
    return int(sum(1 if abs(r.imag) < 1e-9 else 2 for r in roots if r.real > 0))


def chebyshev_nodes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points x_j = cos(j pi / n) on [-1, 1] and the differentiation matrix."""
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.ones(n + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(n + 1)
    dx = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (dx + np.eye(n + 1))
    D -= np.diag(D.sum(axis=1))
    return x, D


def _lagrange_row(x: np.ndarray, point: float) -> np.ndarray:
    """Weights w with f(point) = w . f(x) (barycentric interpolation on Chebyshev points)."""
    n = x.size - 1
    weights = (-1.0) ** np.arange(n + 1)
    weights[0] *= 0.5
    weights[-1] *= 0.5
    diff = point - x
    hit = np.isclose(diff, 0.0, atol=1e-14)
    if hit.any():
        row = np.zeros(n + 1)
        row[np.argmax(hit)] = 1.0
        return row
    terms = weights / diff
    return terms / terms.sum()


def frequency_bound(p: Mapping[str, float]) -> float:
    """Radius beyond which no root with Re s >= -1 exists (|a| beats |b| e^{d1} + |c| e^{d2})."""
    q = quasi_polynomial(p)
    lead = abs(q.a[0])
    others = np.abs(q.a[1:])
    rest = np.abs(np.polyadd(q.b, q.c)) * np.e
    return dominant_radius(
        lambda r: lead * r ** 4 - np.polyval(others, r) * 1.0 - np.polyval(rest, r), 1e7)


def _generator(p: Mapping[str, float], d1: float, d2: float, n: int) -> np.ndarray:
    A0, A1, A2 = state_space(p)
    tau = max(d1, d2)
    x, D = chebyshev_nodes(n)
    theta = tau * (x - 1.0) / 2.0  # theta_0 = 0 ... theta_n = -tau
    big = np.kron(D * (2.0 / tau), np.eye(4))
    big[:4, :] = 0.0
    for matrix, delay in ((A0, 0.0), (A1, d1), (A2, d2)):
        big[:4, :] += np.kron(_lagrange_row(theta, -delay)[None, :], matrix)
    return big


def _newton(q, s: complex, d1: float, d2: float) -> complex | None:
    for _ in range(50):
        step = q(s, d1, d2) / q.derivative(s, d1, d2)
        s = s - step
        if abs(step) <= 1e-13 * max(1.0, abs(s)):
            return complex(s)
    return None


def _refined(q, estimates: np.ndarray, d1: float, d2: float, keep: int) -> list[complex]:
    """The `keep` rightmost estimates (Im >= 0) refined by Newton, duplicates merged."""
    estimates = estimates[estimates.imag >= -1e-9]
    estimates = estimates[np.argsort(-estimates.real)][:keep]
    refined: list[complex] = []
    for guess in estimates:
        root = _newton(q, complex(guess), d1, d2) if max(d1, d2) > 0 else complex(guess)
        if root is None:
            continue
        root = complex(root.real, abs(root.imag))
        if all(abs(root - r) > 1e-8 * max(1.0, abs(r)) for r in refined):
            refined.append(root)
    return sorted(refined, key=lambda r: -r.real)


def rightmost_roots(p: Mapping[str, float], d1: float, d2: float, count: int = 6,
                    nodes: int | None = None) -> Spectrum:
    """The `count` rightmost characteristic roots (upper half-plane) at delays (d1, d2),
    and the number of unstable roots, cross-checked by the argument principle."""
    q = quasi_polynomial(p)
    tau = max(d1, d2)
    if tau < TINY_DELAY:
        # the delay-free roots, refined at these delays: a collocation over so short an
        # interval has entries of 1 / tau (1e186 at 2e-186 s: fuzzing found it) and no roots
        A0, A1, A2 = state_space(p)
        refined = _refined(q, np.linalg.eigvals(A0 + A1 + A2), d1, d2, 8)
        if not refined:
            raise ArithmeticError(f"no characteristic root converged at d1 = {d1:g} s, "
                                  f"d2 = {d2:g} s")
        unstable = _pairs_twice(refined)
        return Spectrum(np.array(refined[:count]), 0, unstable, True)
    counted = unstable_count_argument(p, d1, d2)
    n = nodes or int(min(_START_NODES, max(24, np.ceil(0.6 * tau * frequency_bound(p)) + 24)))
    while True:
        keep = max(3 * count, 12, 2 * counted.count + 6)
        refined = _refined(q, np.linalg.eigvals(_generator(p, d1, d2, n)), d1, d2, keep)
        found = _pairs_twice(refined)
        if found == counted.count or nodes or n >= _MAX_NODES:
            break
        n = min(_MAX_NODES, int(n * 1.6))
    if not refined:
        raise ArithmeticError(f"no characteristic root converged at d1 = {d1:g} s, "
                              f"d2 = {d2:g} s")
    resolved = found == counted.count and counted.certain
    return Spectrum(np.array(refined[:count]), n, counted.count, resolved)
