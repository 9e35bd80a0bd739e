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

import functools
import math
from typing import Callable, Mapping

import numpy as np

from fad_analysis.theory import sampled
from fad_analysis.theory.folded import FoldedCharacteristic
from fad_core.tick import period_ns

__all__ = ["LOWEST_GAIN", "HIGHEST_GAIN", "gain_crossings", "gain_bands", "describe_bands",
           "roots_outside", "outside_of", "keeps_growth"]

#: the gains every report searches for bands: K_A below 1 attenuates the operator's force
LOWEST_GAIN, HIGHEST_GAIN = 1.0, 1e6

_REFINEMENTS = 60  # steps refining each crossing's frequency, at most (to rounding)
_SUBSTEPS, _DEPTH = 64, 3  # how a grid step that passes a root near the circle is cut


def _half_circle(layout: sampled._Layout) -> np.ndarray:
    """The frequencies from 0 to pi of the winding count's points (`winding_points`)."""
    return np.linspace(0.0, np.pi, sampled.winding_points(layout) // 2 + 1)


def _on_circle(folded: FoldedCharacteristic, radius: float, w: np.ndarray) -> np.ndarray:
    """The folded characteristic at lambda = radius e^{iw}."""
    log_radius = math.log(radius)
    return folded(radius * np.exp(1j * w),
                  lambda shifts: np.exp(-shifts[:, None] * (log_radius + 1j * w)[None, :]))


def _on_half_circle(folded: FoldedCharacteristic, layout: sampled._Layout,
                    radius: float) -> np.ndarray:
    """`_on_circle` at `_half_circle`'s frequencies w_k = 2 pi k / n: each e^{-i s w_k}
    looked up by its exact phase (s k mod n), not computed."""
    n = sampled.winding_points(layout)

    def sizes(shifts: np.ndarray) -> np.ndarray:
        return radius ** -shifts[:, None].astype(float)

    def powers(shifts: np.ndarray) -> np.ndarray:
        table = _phases if n <= _CACHED_POINTS else _phases.__wrapped__
        return sizes(shifts) * table(n, tuple(shifts))
    return folded(radius * _grid(n)[: n // 2 + 1], powers, sizes)


#: the grids and phase tables kept for reuse are of circles of at most this many points
#: (a governor's loops at 1 kHz; not a long history at a high rate): a table of twelve
#: shifts on the half circle is then 0.75 MiB at most
_CACHED_POINTS = 8192


def _grid(n: int) -> np.ndarray:
    return (_unit_circle if n <= _CACHED_POINTS else _unit_circle.__wrapped__)(n)


@functools.lru_cache(maxsize=4)
def _unit_circle(n: int) -> np.ndarray:
    """The n-th roots of unity: every winding count of a layout takes the same grid."""
    unit = np.exp(2j * np.pi * np.arange(n) / n)
    unit.flags.writeable = False  # shared
    return unit


@functools.lru_cache(maxsize=16)
def _phases(n: int, shifts: tuple[int, ...]) -> np.ndarray:
    """e^{-i s w_k} on the upper half of the n-point grid (`_on_half_circle`), one row per
    shift s: the loops a decision judges share their delays, so their shifts, often."""
    k = np.arange(n // 2 + 1)
    phases = _grid(n)[(-np.array(shifts)[:, None] * k[None, :]) % n]
    phases.flags.writeable = False  # shared
    return phases


def _characteristic(p: Mapping[str, float], rate: float, d1: float, d2: float,
                    radius: float):
    """A function of frequencies w giving (A, B) at lambda = radius e^{iw} (w None: on
    `_half_circle`); the layout."""
    (f_0, layout), (f_1, _) = (sampled.folded_of({**p, "KA": gain}, rate, d1, d2)
                               for gain in (0.0, 1.0))

    def at(w: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        if w is None:
            a = _on_half_circle(f_0, layout, radius)
            return a, _on_half_circle(f_1, layout, radius) - a
        a = _on_circle(f_0, radius, w)
        return a, _on_circle(f_1, radius, w) - a
    return at, layout


def gain_crossings(p: Mapping[str, float], rate: float, d1: float, d2: float,
                   radius: float = 1.0, lowest: float = LOWEST_GAIN,
                   highest: float = HIGHEST_GAIN) -> list[float]:
    """The gains in (lowest, highest) at which a root of the sampled loop lies on the
    circle |lambda| = radius, ascending: where Im(-A/B) changes sign on a grid of
    frequencies as fine as the winding count's (16 per history sample, at least 4096
    round the circle), each refined by the Illinois method; and lambda = +-radius, where
    -A/B is real."""
    return _Decomposition(p, rate, d1, d2, radius).crossings(lowest, highest)


class _Decomposition:
    """A and B on the upper half of the circle |lambda| = radius, on the winding count's
    grid: the crossing gains, and the count of roots outside the circle at any gain."""

    def __init__(self, p: Mapping[str, float], rate: float, d1: float, d2: float,
                 radius: float):
        self.at, layout = _characteristic(p, rate, d1, d2, radius)
        self.core = layout.core
        self.w = _half_circle(layout)
        self.a, self.b = self.at(None)

    def crossings(self, lowest: float, highest: float) -> list[float]:
        w, a, b = self.w, self.a, self.b
        imag = (a * np.conj(b)).imag
        imag[[0, -1]] = 0.0  # real at lambda = +-radius; rounding left a residue
        changes = np.flatnonzero(np.sign(imag[1:-2]) * np.sign(imag[2:-1]) < 0) + 1
        found = np.concatenate([[0.0, np.pi], self._refined(w[changes], w[changes + 1],
                                                            imag[changes], imag[changes + 1]),
                                w[np.flatnonzero(imag[1:-1] == 0.0) + 1]])
        a, b = self.at(found)
        with np.errstate(divide="ignore", invalid="ignore"):
            gains = (-a / b).real
        return sorted(float(g) for g in gains[np.isfinite(gains)] if lowest < g < highest)

    def _refined(self, lo: np.ndarray, hi: np.ndarray, g_lo: np.ndarray, g_hi: np.ndarray
                 ) -> np.ndarray:
        """Where g = Im(A conj B) = 0 in each bracket [lo, hi] (g of opposite signs at its
        ends), all brackets at once: the Illinois method (false position, the value at an
        end that stayed twice running halved), bisection where its point falls outside."""
        moved = np.zeros(lo.size)  # the end that moved last: -1 lo, +1 hi
        for _ in range(_REFINEMENTS):
            open_ = hi - lo > 4.0 * np.spacing(np.abs(hi))
            if not np.any(open_):
                break
            with np.errstate(divide="ignore", invalid="ignore"):
                mid = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
            mid = np.where((mid > lo) & (mid < hi), mid, 0.5 * (lo + hi))
            a_mid, b_mid = self.at(mid)
            g_mid = (a_mid * np.conj(b_mid)).imag
            low_side = np.sign(g_mid) == np.sign(g_lo)
            exact = g_mid == 0.0
            g_hi = np.where(low_side & (moved == -1), 0.5 * g_hi, g_hi)
            g_lo = np.where(~low_side & (moved == 1), 0.5 * g_lo, g_lo)
            lo_new = np.where(low_side | exact, mid, lo)
            hi_new = np.where(low_side & ~exact, hi, mid)
            g_lo = np.where(low_side, g_mid, g_lo)
            g_hi = np.where(low_side, g_hi, g_mid)
            lo, hi = np.where(open_, lo_new, lo), np.where(open_, hi_new, hi)
            moved = np.where(low_side, -1.0, 1.0)
        return 0.5 * (lo + hi)

    def outside(self, gain: float) -> int | None:
        """Roots outside the circle at `gain` (`_winding_outside` of A + gain B)."""
        def f(w: np.ndarray) -> np.ndarray:
            a, b = self.at(w)
            return a + gain * b
        return _winding_outside(f, self.w, self.a + gain * self.b, self.core)


def _winding_outside(f: Callable[[np.ndarray], np.ndarray], w: np.ndarray,
                     values: np.ndarray, core: int) -> int | None:
    """Roots of the loop outside the circle, by the argument principle from `values` of its
    folded characteristic f (real coefficients: the whole circle turns f twice as far as
    the upper half) at the frequencies `w` from 0 to pi. A step that turns f by more than
    a quarter turn passes a root near the circle and is cut into _SUBSTEPS (f evaluated
    there), up to _DEPTH times; None where that does not suffice."""
    w, values = w[None, :], values[None, :]  # each row a stretch of the circle
    turned = 0.0
    for cuts in range(_DEPTH + 1):
        steps = np.angle(values[:, 1:] / values[:, :-1])
        if not np.all(np.isfinite(steps)):
            return None
        coarse = np.abs(steps) > np.pi / 2
        turned += float(np.sum(steps[~coarse]))
        if not np.any(coarse):
            return core - int(round(turned / np.pi))
        if cuts < _DEPTH:
            row, column = np.nonzero(coarse)
            start, end = w[row, column], w[row, column + 1]
            w = start[:, None] + (end - start)[:, None] * np.linspace(0, 1, _SUBSTEPS + 1)
            values = f(w.ravel()).reshape(w.shape)
    return None


def roots_outside(p: Mapping[str, float], rate: float, d1: float, d2: float,
                  radius: float) -> int | None:
    """The sampled loop's roots outside the circle |lambda| = radius (`_winding_outside`
    on the winding count's grid); None where a root is too near the circle to tell."""
    return outside_of(*sampled.folded_of(p, rate, d1, d2), radius)


def outside_of(folded: FoldedCharacteristic, layout: sampled._Layout, radius: float,
               inside: complex | None = None) -> int | None:
    """`roots_outside` of the loop whose folded characteristic is `folded`. `inside`: a
    complex root (upper or lower half-plane) known to lie inside the circle and near it;
    f is counted divided by (lambda - root)(lambda - conj root), whose turn round the
    circle is known (two roots inside), so that the grid's steps near the root need not
    be cut (a root 1e-7 inside the circle took three rounds of cuts, each point computed
    as the determinant near lambda = 1)."""
    def divided(w: np.ndarray, values: np.ndarray) -> np.ndarray:
        if inside is None:
            return values
        lam = radius * np.exp(1j * w)
        return values / ((lam - inside) * (lam - np.conj(inside)))

    def f(w: np.ndarray) -> np.ndarray:
        return divided(w, _on_circle(folded, radius, w))
    w = _half_circle(layout)
    values = divided(w, _on_half_circle(folded, layout, radius))
    return _winding_outside(f, w, values, layout.core - (0 if inside is None else 2))


def keeps_growth(p: Mapping[str, float], rate: float, d1: float, d2: float,
                 growth_at_most: float) -> bool:
    """Whether the loop of `p` (its K_A) grows at most `growth_at_most` (1/s): no root
    outside the circle exp(growth_at_most h), by the winding count (the eigenvalues where
    a root sits too near the circle for it). The verdict that one gain is in one
    operator's bands, without the bands."""
    radius = math.exp(growth_at_most * period_ns(rate) * 1e-9)
    outside = roots_outside(p, rate, d1, d2, radius)
    if outside is None:
        return sampled._stable(p, rate, d1, d2, radius)
    return outside == 0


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
