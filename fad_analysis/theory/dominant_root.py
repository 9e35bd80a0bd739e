"""The sampled loop's growth rate from a root nearby, without the eigenvalues of Phi.

The eigenvalues of Phi are the roots of lambda^L f(lambda), f the folded characteristic
function of the loop's core (`folded.folded_determinant`), a c x c determinant (c = 5
or 6) whatever the delays. Given a root of a nearby loop (an operator the same record
allows, the same operator at a nearby gain), Newton's method on f finds this loop's root
on that branch; the winding count on a circle just outside it (`gain_bands.outside_of`,
its steps cut where they pass a root) then proves that no root lies farther out. Each check
is f on a few thousand points of a circle (`folded`), against the O(n^3) eigenvalues of the n-state Phi
(0.35 s at 551 states). Where Newton does not converge, or a root lies farther out (the
branch was not the dominant one), the answer is None and the caller takes the eigenvalues.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from fad_analysis.theory import sampled
from fad_analysis.theory.folded import folded_determinant
from fad_analysis.theory.gain_bands import outside_of
from fad_core.tick import period_ns

__all__ = ["root_of", "growth_from"]

NEWTON_STEPS = 40
NEWTON_TOLERANCE = 1e-13  # |step| / |lambda| at which the root has converged
#: the proof's circle lies this much (relative) outside the root: the growth rate is then
#: exact to rate * VERIFY_MARGIN (1e-4 1/s at 1 kHz)
VERIFY_MARGIN = 1e-7
COMPLEX_ROOT = 1e-6  # |Im| / |lambda| above which a root is one of a conjugate pair


def root_of(result: sampled.SampledResult) -> complex | None:
    """The dominant root (upper half-plane) of a loop `sampled_stability` analysed."""
    if result.spectral_radius is None:
        return None
    h = period_ns(result.rate) * 1e-9
    return result.spectral_radius * np.exp(2j * np.pi * result.dominant_frequency_hz * h)


def growth_from(p: Mapping[str, float], rate: float, d1: float, d2: float,
                start: complex) -> tuple[float, complex] | None:
    """(growth rate in 1/s, the dominant root) of the sampled loop at `rate` Hz with delays
    d1, d2, by Newton's method from `start`, proved dominant by the winding count; None
    where that fails (the caller then takes the eigenvalues)."""
    folded, layout = sampled.folded_of(p, rate, d1, d2)

    def f(points: list[complex]) -> np.ndarray:
        at = np.array(points)
        return folded_determinant(folded.core, layout.core, folded.taps, at,
                                  lambda back: at ** -back)

    lam = complex(start)
    for _ in range(NEWTON_STEPS):
        if not (np.isfinite(lam) and abs(lam) > 0.0):
            return None
        delta = 1e-7 * abs(lam)
        value, above, below = f([lam, lam + delta, lam - delta])  # one call: 3x cheaper
        slope = complex(above - below) / (2.0 * delta)
        if slope == 0.0:
            return None
        step = complex(value) / slope
        lam -= step
        if abs(step) <= NEWTON_TOLERANCE * abs(lam):
            break
    else:
        return None
    radius = abs(lam) * (1.0 + VERIFY_MARGIN)
    # a complex root is divided out of the count (`outside_of`); a real one, or one too
    # near the real axis to tell from a double real root, is counted as it is
    pair = lam if abs(lam.imag) > COMPLEX_ROOT * abs(lam) else None
    if outside_of(folded, layout, radius, pair) != 0:
        return None
    h = period_ns(rate) * 1e-9
    return math.log(abs(lam)) / h, complex(lam.real, abs(lam.imag))
