"""The bands of K_A that keep the sampled loop stable (or within a growth bound), exactly.

K_A enters the loop through the motor command alone, (K_A - 1) times the predicted force
(eq. 8), so Phi(K_A) is Phi(0) plus K_A times a rank-one matrix and the folded
characteristic function is affine in the gain: f(lambda; K_A) = A(lambda) + K_A B(lambda).
A root sits on the circle |lambda| = rho at a gain K_A only where K_A = -A / B is real
there: the D-decomposition of the gain axis. Between two such crossing gains the number
of roots outside the circle cannot change, so one verdict per interval gives every band,
with edges where a root is on the circle (no bisection of the gain, no grid of gains).
rho = exp(-sigma h) asks for growth <= -sigma instead of stability.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from fad_analysis.theory import sampled
from fad_core.tick import period_ns

__all__ = ["LOWEST_GAIN", "HIGHEST_GAIN", "gain_crossings", "gain_bands", "describe_bands"]

#: the gains every report searches for bands: K_A below 1 attenuates the operator's force
LOWEST_GAIN, HIGHEST_GAIN = 1.0, 1e6

_REFINEMENTS = 60  # bisections of each crossing's frequency: far below rounding in K_A
_SUBSTEPS, _DEPTH = 64, 3  # how a grid step that passes a root near the circle is cut


def _characteristic(p: Mapping[str, float], rate: float, d1: float, d2: float,
                    radius: float):
    """A function of frequencies w giving (A, B) at lambda = radius e^{iw}; history taps."""
    cores = []
    for gain in (0.0, 1.0):
        core, layout = sampled._core_rows({**p, "KA": gain}, rate, d1, d2)
        cores.append((core, sampled._history_taps(core, layout)))
    log_radius = math.log(radius)

    def at(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lam = radius * np.exp(1j * w)
        f0, f1 = (sampled.folded_characteristic(
            core, layout, taps, lam, lambda back: np.exp(-back * (log_radius + 1j * w)))
            for core, taps in cores)
        return f0, f1 - f0
    return at, layout


def gain_crossings(p: Mapping[str, float], rate: float, d1: float, d2: float,
                   radius: float = 1.0, lowest: float = LOWEST_GAIN,
                   highest: float = HIGHEST_GAIN) -> list[float]:
    """The gains in (lowest, highest) at which a root of the sampled loop lies on the
    circle |lambda| = radius, ascending: where Im(-A/B) changes sign on a grid of
    frequencies as fine as the winding count's (16 per history sample, at least 4096
    round the circle), refined by bisection; and lambda = +-radius, where -A/B is real."""
    return _Decomposition(p, rate, d1, d2, radius).crossings(lowest, highest)


class _Decomposition:
    """A and B on the upper half of the circle |lambda| = radius, on the winding count's
    grid: the crossing gains, and the count of roots outside the circle at any gain."""

    def __init__(self, p: Mapping[str, float], rate: float, d1: float, d2: float,
                 radius: float):
        self.at, layout = _characteristic(p, rate, d1, d2, radius)
        self.core = layout.core
        self.w = np.linspace(0.0, np.pi, max(4096, 16 * (layout.size - layout.core)) // 2 + 1)
        self.a, self.b = self.at(self.w)

    def crossings(self, lowest: float, highest: float) -> list[float]:
        w, a, b = self.w, self.a, self.b
        imag = (a * np.conj(b)).imag
        imag[[0, -1]] = 0.0  # real at lambda = +-radius; rounding left a residue
        changes = np.flatnonzero(np.sign(imag[1:-2]) * np.sign(imag[2:-1]) < 0) + 1
        lo, hi, sign_lo = w[changes], w[changes + 1], np.sign(imag[changes])
        for _ in range(_REFINEMENTS):  # every crossing's bisection at once
            mid = 0.5 * (lo + hi)
            a_mid, b_mid = self.at(mid)
            below = np.sign((a_mid * np.conj(b_mid)).imag) == sign_lo
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        found = np.concatenate([[0.0, np.pi], 0.5 * (lo + hi),
                                w[np.flatnonzero(imag[1:-1] == 0.0) + 1]])
        a, b = self.at(found)
        with np.errstate(divide="ignore", invalid="ignore"):
            gains = (-a / b).real
        return sorted(float(g) for g in gains[np.isfinite(gains)] if lowest < g < highest)

    def outside(self, gain: float) -> int | None:
        """Roots outside the circle at `gain`, by the argument principle: f = A + gain B
        has real coefficients, so the whole circle turns f twice as far as the upper half.
        A step of the grid that turns f by more than a quarter turn passes a root near the
        circle and is cut into _SUBSTEPS (up to _DEPTH times); None where that does not
        suffice."""
        w = self.w[None, :]  # each row a stretch of the circle, its steps summed apart
        f = (self.a + gain * self.b)[None, :]
        turned = 0.0
        for cuts in range(_DEPTH + 1):
            steps = np.angle(f[:, 1:] / f[:, :-1])
            if not np.all(np.isfinite(steps)):
                return None
            coarse = np.abs(steps) > np.pi / 2
            turned += float(np.sum(steps[~coarse]))
            if not np.any(coarse):
                return self.core - int(round(turned / np.pi))
            if cuts < _DEPTH:
                row, column = np.nonzero(coarse)
                start, end = w[row, column], w[row, column + 1]
                w = start[:, None] + (end - start)[:, None] * np.linspace(0, 1, _SUBSTEPS + 1)
                a, b = self.at(w.ravel())
                f = (a + gain * b).reshape(w.shape)
        return None


def gain_bands(p: Mapping[str, float], rate: float, d1: float, d2: float,
               lowest: float = LOWEST_GAIN, highest: float = HIGHEST_GAIN,
               growth_at_most: float = 0.0) -> list[tuple[float, float]]:
    """Every band [a, b] of K_A in [lowest, highest] where the sampled loop's growth rate
    is below `growth_at_most` (1/s; 0: stable). The edges are crossing gains (a root on
    the circle), or `lowest` / `highest`; each interval between crossings is judged at
    its geometric middle by the winding count on the crossings' own grid (eigenvalues
    where a root sits too near the circle for that grid)."""
    radius = math.exp(growth_at_most * period_ns(rate) * 1e-9)
    decomposition = _Decomposition(p, rate, d1, d2, radius)
    edges = [lowest, *decomposition.crossings(lowest, highest), highest]
    bands: list[tuple[float, float]] = []
    for a, b in zip(edges, edges[1:]):
        if b <= a or not _inside(decomposition, {**p, "KA": math.sqrt(a * b)}, rate, d1, d2,
                                 radius):
            continue
        if bands and bands[-1][1] == a:  # a tangent crossing: the same band goes on
            bands[-1] = (bands[-1][0], b)
        else:
            bands.append((a, b))
    return bands


def _inside(decomposition: _Decomposition, q: Mapping[str, float], rate: float, d1: float,
            d2: float, radius: float) -> bool:
    """Every root inside the circle at q's K_A."""
    outside = decomposition.outside(q["KA"])
    if outside is None:
        return sampled._stable(q, rate, d1, d2, radius)
    return outside == 0


def describe_bands(bands: list[tuple[float, float]], lowest: float = LOWEST_GAIN,
                   highest: float = HIGHEST_GAIN) -> str:
    """The one wording of `gain_bands`' answer."""
    if not bands:
        return f"none from {lowest:g} to {highest:g}"
    return ", ".join(f"{a:.4g} to {b:.4g}" + (" (the search's limit)" if b >= highest else "")
                     for a, b in bands) + f" (searched {lowest:g} to {highest:g})"
