"""Imaginary-axis crossings of P(s) = p(s) + q(s) e^{-s d} as the delay d grows (direct method).

Used for equal delays (p = a, q = b + c) and for one delay with the other at zero.
A root s = j w exists for some d only where |p(jw)| = |q(jw)|, a polynomial equation in w^2;
at each such w the crossing delays are d_0 + 2 pi n / w and every crossing moves the root
pair the same way (sign of Re ds/dd).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fad_analysis.theory.budget import MAX_CROSSINGS, BeyondBudget

__all__ = ["Crossing", "DelaySweep", "crossing_frequencies", "delay_sweep",
           "unstable_roots_of_polynomial"]


@dataclass(frozen=True)
class Crossing:
    omega: float  # rad/s
    delay: float  # s
    T: float  # Rekasius parameter: e^{-j w d} = (1 - j w T) / (1 + j w T)
    direction: int  # +1 the root pair moves right (destabilising), -1 left


@dataclass(frozen=True)
class DelaySweep:
    """All crossings up to `max_delay`, in order, and the unstable-root count between them."""

    unstable_at_zero: int
    crossings: list[Crossing] = field(default_factory=list)
    max_delay: float = 2.0
    beyond: Crossing | None = None  # the first crossing at or after max_delay, if any

    @property
    def intervals(self) -> list[tuple[float, float, int]]:
        """(from, to, number of roots in Re s > 0) on each delay interval."""
        out, start, count = [], 0.0, self.unstable_at_zero
        for c in self.crossings:
            out.append((start, c.delay, count))
            start, count = c.delay, count + 2 * c.direction
        out.append((start, self.max_delay, count))
        return out

    @property
    def critical_delay(self) -> float | None:
        """First delay at which the loop loses stability; 0 if unstable at d = 0, None if never."""
        if self.unstable_at_zero:
            return 0.0
        return self.crossings[0].delay if self.crossings else None

    def count_at(self, delay: float) -> int:
        for start, stop, count in self.intervals:
            if start <= delay < stop:
                return count
        return self.intervals[-1][2]


def _on_imaginary_axis(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real and imaginary parts of p(jw) as real polynomials in w."""
    n = len(p) - 1
    powers = np.arange(n, -1, -1)
    rotated = np.asarray(p, dtype=float) * (1j ** powers)
    return rotated.real, rotated.imag


def _abs_squared(p: np.ndarray) -> np.ndarray:
    re, im = _on_imaginary_axis(p)
    return np.polyadd(np.polymul(re, re), np.polymul(im, im))


def crossing_frequencies(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Positive w with |p(jw)| = |q(jw)|, ascending."""
    f = np.polysub(_abs_squared(p), _abs_squared(q))
    f = np.trim_zeros(f, "f")
    if f.size <= 1:
        return np.array([])
    even = f[::-1][::2][::-1]  # f is even in w: coefficients of w^0, w^2, ... as a poly in u
    roots = np.roots(even)
    scale = max(1.0, float(np.max(np.abs(roots)))) if roots.size else 1.0
    u = roots.real[(np.abs(roots.imag) <= 1e-7 * scale) & (roots.real > 0)]
    omegas = []
    for w in np.sqrt(u):
        for _ in range(3):  # polish on f(w) itself; np.roots of the u-polynomial loses digits
            slope = np.polyval(np.polyder(f), w)
            if slope != 0.0:
                w -= np.polyval(f, w) / slope
        omegas.append(w)
    return np.unique(np.round(np.sort(np.array(omegas)), 12))


def unstable_roots_of_polynomial(coefficients: np.ndarray) -> int:
    """Number of roots with Re s > 0 (the count at zero delay)."""
    return int(np.sum(np.roots(coefficients).real > 0.0))


def delay_sweep(p: np.ndarray, q: np.ndarray, max_delay: float = 2.0) -> DelaySweep:
    """Every crossing of P(s) = p + q e^{-s d} for 0 < d < max_delay."""
    crossings = []
    omegas = crossing_frequencies(p, q)
    if np.sum(max_delay * omegas / (2 * np.pi)) > MAX_CROSSINGS:
        raise BeyondBudget(f"the loop crosses the imaginary axis up to w = {omegas.max():.3g} "
                           f"rad/s: over {MAX_CROSSINGS} crossings below a delay of "
                           f"{max_delay:g} s")
    beyond: list[Crossing] = []
    for w in omegas:
        s = 1j * w
        qs = np.polyval(q, s)
        if qs == 0:
            continue
        phasor = -np.polyval(p, s) / qs  # e^{-j w d}
        d0 = np.mod(-np.angle(phasor), 2 * np.pi) / w
        T = float(np.tan(w * d0 / 2) / w)

        def crossing(d: float) -> Crossing:
            e = np.exp(-s * d)
            dP_ds = np.polyval(np.polyder(p), s) + (np.polyval(np.polyder(q), s) - d * qs) * e
            dP_dd = -s * qs * e
            return Crossing(float(w), float(d), T, int(np.sign((-dP_dd / dP_ds).real)))
        last = int(np.floor((max_delay - d0) * w / (2 * np.pi)))
        for n in range(last + 1):
            d = d0 + 2 * np.pi * n / w
            if 0.0 < d < max_delay:
                crossings.append(crossing(d))
        # the first one past the range: where the answer lies when none is inside it
        d = next(d0 + 2 * np.pi * n / w for n in range(max(last, 0), last + 3)
                 if d0 + 2 * np.pi * n / w >= max_delay and d0 + 2 * np.pi * n / w > 0.0)
        beyond.append(crossing(d))
    crossings.sort(key=lambda c: c.delay)
    unstable = unstable_roots_of_polynomial(np.polyadd(p, q))
    return DelaySweep(unstable, crossings, max_delay,
                      min(beyond, key=lambda c: c.delay) if beyond else None)
