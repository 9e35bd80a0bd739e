"""Independent delays: stability crossing curves in the (d1, d2) plane and the stability chart.

Crossing curves (the geometric method of Gu, Niculescu and Chen): s = j w is a root for
some (d1, d2) iff the phasors a(jw), b(jw) e^{-j w d1}, c(jw) e^{-j w d2} close a triangle,
which fixes both angles up to a mirror image and multiples of 2 pi.

Chart: along each row d2 = const the loop is a single-delay problem in d1 with
p(s) = a(s) + c(s) e^{-s d2}. Its crossing frequencies solve |p(jw)| = |b(jw)| (found on a
fine w grid, refined by Brent's method), each crossing changes the number of unstable roots
by 2 x its direction, and the count at d1 = 0 comes from the exact single-delay sweep in d2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
from scipy.optimize import brentq

from fad_analysis.theory.characteristic import QuasiPolynomial, quasi_polynomial
from fad_analysis.theory.single_delay import delay_sweep
from fad_analysis.theory.spectrum import frequency_bound

__all__ = ["CrossingCurves", "crossing_curves", "StabilityChart", "stability_chart",
           "row_crossings", "unstable_at"]


@dataclass(frozen=True)
class CrossingCurves:
    """Branches of points (d1, d2, w) on which a root pair sits on the imaginary axis.

    Each branch is one continuous curve (NaN rows where it leaves the window): a mirror
    image (the triangle's orientation) and one multiple of 2 pi for each angle, over one
    frequency interval where the triangle closes. The interval's ends, where the
    triangle degenerates (a fold), are found by root-finding and end both mirror branches,
    so that they meet there exactly."""

    branches: list[np.ndarray]  # each an array of shape (n, 3)


#: Extra frequencies on each side of a fold, spaced as t^2: near a fold a curve's delays
#: move as the square root of w - w_fold, so an even w grid would draw it with long chords.
FOLD_POINTS = 24


def _cos_alpha(q: QuasiPolynomial, w: np.ndarray) -> np.ndarray:
    """cos of the triangle's angle between a and b e^{-j w d1}, (|a|^2 + |b|^2 - |c|^2) /
    (2 |a| |b|): the triangle closes where it is within [-1, 1]."""
    s = 1j * w
    A, B, C = (np.abs(np.polyval(poly, s)) for poly in (q.a, q.b, q.c))
    with np.errstate(invalid="ignore", divide="ignore"):
        return (A**2 + B**2 - C**2) / (2 * A * B)


def _closing_intervals(q: QuasiPolynomial, w: np.ndarray, samples: int
                       ) -> list[tuple[np.ndarray, np.ndarray]]:
    """(frequencies, cos alpha) of each interval of the grid `w` on which the triangle
    closes: `samples` frequencies across it (the delays move as 1/w: a grid even over the
    whole band drew the curves at low w with chords 3e-4 s off), and at each end that is a
    fold (not the grid's own end) the fold itself, found by Brent's method where
    |cos alpha| = 1 and set to exactly +-1 there (arccos would turn the root's last 1e-14
    into 1e-7 of angle), with FOLD_POINTS clustered towards it."""
    def excess(x: float) -> float:
        return float(np.abs(_cos_alpha(q, np.array([x])))[0]) - 1.0

    cos = _cos_alpha(q, w)
    closes = np.isfinite(cos) & (np.abs(cos) <= 1.0)
    change = np.flatnonzero(np.diff(closes.astype(np.int8)))
    firsts = ([0] if closes[0] else []) + [i + 1 for i in change if not closes[i]]
    lasts = [i for i in change if closes[i]] + ([len(w) - 1] if closes[-1] else [])
    t = np.linspace(0.0, 1.0, FOLD_POINTS + 2)[1:-1] ** 2
    out = []
    for first, last in zip(firsts, lasts):
        start_fold = first > 0 and np.isfinite(cos[first - 1])
        end_fold = last < len(w) - 1 and np.isfinite(cos[last + 1])
        low = brentq(excess, w[first - 1], w[first], xtol=1e-14, rtol=1e-14) \
            if start_fold else w[first]
        high = brentq(excess, w[last], w[last + 1], xtol=1e-14, rtol=1e-14) \
            if end_fold else w[last]
        even = np.linspace(low, high, samples)
        step = even[1] - even[0]
        frequencies = np.unique(np.concatenate([even, low + step * t, high - step * t]))
        cos_here = np.clip(_cos_alpha(q, frequencies), -1.0, 1.0)
        if start_fold:
            cos_here[0] = np.sign(cos_here[0])
        if end_fold:
            cos_here[-1] = np.sign(cos_here[-1])
        out.append((frequencies, cos_here))
    return out


def crossing_curves(p: Mapping[str, float], d1_max: float, d2_max: float,
                    samples: int = 4000) -> CrossingCurves:
    """Crossing curves inside [0, d1_max] x [0, d2_max] (s), from a grid of `samples`
    frequencies up to the spectrum's frequency bound."""
    q = quasi_polynomial(p)
    branches = []
    band = np.linspace(1e-4, frequency_bound(p), samples)
    for w, cos_alpha in _closing_intervals(q, band, samples):
        s = 1j * w
        a, b, c = np.polyval(q.a, s), np.polyval(q.b, s), np.polyval(q.c, s)
        alpha = np.arccos(cos_alpha)
        for sign in (1.0, -1.0):
            u = np.abs(b) * np.exp(1j * (np.angle(-a) + sign * alpha))  # b e^{-j w d1}
            v = -a - u  # c e^{-j w d2}
            # unwrapped along w, the angles are continuous, so d1 = (theta1 + 2 pi m) / w
            # is one curve for each m: never a chord across a wrap of 2 pi
            theta1 = np.unwrap(np.angle(b) - np.angle(u))
            theta2 = np.unwrap(np.angle(c) - np.angle(v))
            for m in _turns(theta1, w, d1_max):
                d1 = (theta1 + 2 * np.pi * m) / w
                for n in _turns(theta2, w, d2_max):
                    d2 = (theta2 + 2 * np.pi * n) / w
                    keep = (d1 >= 0) & (d1 <= d1_max) & (d2 >= 0) & (d2 <= d2_max)
                    if keep.any():
                        points = np.column_stack([d1, d2, w])
                        points[~keep] = np.nan  # gaps split a branch where it leaves
                        branches.append(points)
    return CrossingCurves(branches)


def _turns(theta: np.ndarray, w: np.ndarray, d_max: float) -> range:
    """The multiples m of 2 pi for which (theta + 2 pi m) / w reaches [0, d_max]."""
    low = int(np.floor(-np.max(theta) / (2 * np.pi)))
    high = int(np.ceil((d_max * np.max(w) - np.min(theta)) / (2 * np.pi)))
    return range(low, high + 1)


def _sign_changes(f: Callable[[np.ndarray], np.ndarray], grid: np.ndarray) -> list[float]:
    values = f(grid)
    roots = []
    for i in np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]:
        roots.append(brentq(lambda x: float(f(np.array([x]))[0]), grid[i], grid[i + 1],
                            xtol=1e-13, rtol=1e-13))
    return roots


def row_crossings(q: QuasiPolynomial, d2: float, d1_max: float, w_max: float,
                  grid_points: int = 6000) -> list[tuple[float, int, float]]:
    """(d1, direction, w) of every crossing along the row d2 = const, 0 < d1 < d1_max."""
    def p_of(s):
        return np.polyval(q.a, s) + np.polyval(q.c, s) * np.exp(-s * d2)

    def gap(w):
        s = 1j * w
        return np.abs(p_of(s)) ** 2 - np.abs(np.polyval(q.b, s)) ** 2

    grid = np.linspace(1e-6, w_max, grid_points)
    out = []
    for w in _sign_changes(gap, grid):
        s = 1j * w
        bs = np.polyval(q.b, s)
        d0 = np.mod(-np.angle(-p_of(s) / bs), 2 * np.pi) / w
        for d1 in np.arange(d0, d1_max, 2 * np.pi / w):
            if d1 <= 0:
                continue
            dP_ds = q.derivative(s, d1, d2)
            dP_dd1 = -s * bs * np.exp(-s * d1)
            out.append((float(d1), int(np.sign((-dP_dd1 / dP_ds).real)), float(w)))
    return sorted(out)


@dataclass(frozen=True)
class StabilityChart:
    d1: np.ndarray  # grid columns (s)
    d2: np.ndarray  # grid rows (s)
    unstable: np.ndarray  # shape (len(d2), len(d1)): number of roots in Re s > 0

    @property
    def stable(self) -> np.ndarray:
        return self.unstable == 0


def unstable_at(p: Mapping[str, float], d1: float, d2: float) -> int:
    """Roots in Re s > 0 at exactly (d1, d2), by the chart's direct method (no grid)."""
    q = quasi_polynomial(p)
    column = delay_sweep(np.polyadd(q.a, q.b), q.c, max_delay=d2 * 1.0001 + 1e-9)
    count = column.count_at(d2)
    for where, direction, _ in row_crossings(q, d2, d1 * 1.0001 + 1e-9, frequency_bound(p)):
        if where < d1:
            count += 2 * direction
    return count


def stability_chart(p: Mapping[str, float], d1_max: float, d2_max: float, n1: int = 100,
                    n2: int = 100, progress: Callable[[int, int], None] | None = None
                    ) -> StabilityChart:
    """Number of unstable roots on an n2 x n1 grid of (d1, d2) by the direct method."""
    q = quasi_polynomial(p)
    w_max = frequency_bound(p)
    d1 = np.linspace(0.0, d1_max, n1)
    d2 = np.linspace(0.0, d2_max, n2)
    column = delay_sweep(np.polyadd(q.a, q.b), q.c, max_delay=d2_max * 1.0001 + 1e-9)
    counts = np.zeros((n2, n1), dtype=int)
    for i, row_delay in enumerate(d2):
        start = column.count_at(row_delay)
        row = np.full(n1, start)
        for where, direction, _ in row_crossings(q, row_delay, d1_max * 1.0001 + 1e-9, w_max):
            row[d1 > where] += 2 * direction
        counts[i] = row
        if progress:
            progress(i + 1, n2)
    return StabilityChart(d1, d2, counts)
