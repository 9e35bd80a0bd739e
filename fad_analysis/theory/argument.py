"""Roots of P(s; d1, d2) in Re s > 0 counted by the argument principle on the imaginary axis.

Independent of the spectral method: no discretisation of the delay equation, only P(jw).
P is retarded (deg a = 4 > deg b, deg c), so for a P with no root on the axis

    N = deg a / 2 - (1 / pi) Delta_{w: 0 -> inf} arg P(jw).

Beyond W = `frequency_bound`, |b| + |c| < |a| on the axis, so P = a (1 + x) with |x| < 1 and
the rest of the change of argument is exact: that of a (from its roots) minus arg(1 + x(jW)).
On [0, W] the argument is unwrapped on a grid fine enough that no step turns it by more
than a quarter turn; the grid is refined until it is, or the count is reported uncertain.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from fad_analysis.theory.characteristic import QuasiPolynomial, quasi_polynomial

__all__ = ["ArgumentCount", "unstable_count_argument", "axis_bound", "dominant_radius"]

_MAX_SAMPLES = 4_000_000  # of the grid on [0, W]: about 100 MB of complex work arrays
_CHUNK = 1 << 18


@dataclass(frozen=True)
class ArgumentCount:
    count: int  # roots in Re s > 0, each complex pair twice
    certain: bool  # False: a root sits (numerically) on the axis, or the grid is too coarse
    samples: int


def dominant_radius(excess: Callable[[float], float], limit: float) -> float:
    """The first radius 1.25^k with excess(radius) > 0, or the first one >= `limit`: where
    the leading term of a polynomial bound beats the rest (`spectrum.frequency_bound` too)."""
    radius = 1.0
    while radius < limit:
        if excess(radius) > 0:
            return radius
        radius *= 1.25
    return radius


def axis_bound(q: QuasiPolynomial) -> float:
    """A frequency W beyond which |b(jw)| + |c(jw)| < |a(jw)|, from coefficient bounds."""
    lead = abs(q.a[0])
    rest = np.abs(q.a[1:])
    others = np.polyadd(np.abs(q.b), np.abs(q.c))
    radius = dominant_radius(
        lambda r: lead * r ** 4 - np.polyval(rest, r) - np.polyval(others, r), 1e12)
    if radius >= 1e12:
        raise ValueError("no frequency bound below 1e12 rad/s: the coefficients are degenerate")
    return radius


def _turn(q: QuasiPolynomial, d1: float, d2: float, w: np.ndarray) -> tuple[float, float]:
    """(total change of arg P over the grid w, largest single step), in chunks."""
    total, largest, previous = 0.0, 0.0, None
    for start in range(0, w.size, _CHUNK):
        values = q(1j * w[start:start + _CHUNK], d1, d2)
        chain = values if previous is None else np.concatenate([[previous], values])
        steps = np.angle(chain[1:] / chain[:-1])
        total += float(np.sum(steps))
        if steps.size:
            largest = max(largest, float(np.max(np.abs(steps))))
        previous = values[-1]
    return total, largest


def unstable_count_argument(p: Mapping[str, float], d1: float, d2: float) -> ArgumentCount:
    """Roots of the loop's characteristic function in Re s > 0 (see the module docstring)."""
    q = quasi_polynomial(p)
    top = axis_bound(q)
    tau = max(d1, d2)
    # each delay term turns by tau per rad/s; a's own phase by less than pi per root spacing
    samples = int(min(_MAX_SAMPLES, max(20_000, 16 * top * max(tau, 1e-3))))
    while True:
        w = np.linspace(0.0, top, samples)
        turned, largest = _turn(q, d1, d2, w)
        if largest < np.pi / 2 or samples >= _MAX_SAMPLES:
            break
        samples = min(_MAX_SAMPLES, samples * 4)
    s_top = 1j * top
    roots_a = np.roots(q.a)
    tail_a = float(np.sum(np.pi / 2 - np.angle(s_top - roots_a)))  # arg a(jw), W -> inf
    x_top = (q(s_top, d1, d2) - np.polyval(q.a, s_top)) / np.polyval(q.a, s_top)
    turned += tail_a - float(np.angle(1 + x_top))
    exact = (len(q.a) - 1) / 2 - turned / np.pi
    count = int(round(exact))
    probe = 1j * w[:: max(1, samples // 20_000)]  # |P| against |a| on 20 000 points
    on_axis = bool(np.min(np.abs(q(probe, d1, d2)) / (np.abs(np.polyval(q.a, probe)) + 1e-300))
                   < 1e-9)
    certain = largest < np.pi / 2 and abs(exact - count) < 0.05 and not on_axis
    return ArgumentCount(max(count, 0), certain, samples)
