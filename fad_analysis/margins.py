"""Stability margins of one operating point, as the analysis node reports them live."""

from __future__ import annotations

from typing import Any, Mapping

from fad_analysis.equal_delay import equal_delay
from fad_analysis.sampled import sampled_stability
from fad_analysis.spectrum import rightmost_roots

__all__ = ["ray_margin", "margins", "verdict"]

#: Below this delay margin along the current ray the verdict is WARN.
WARN_MARGIN = 1.2


def ray_margin(p: Mapping[str, float], d1: float, d2: float, limit: float = 4.0,
               steps: int = 40) -> float | None:
    """Smallest scale m such that delays (m d1, m d2) put a root on the imaginary axis.

    m > 1: the delays can grow by that factor before the loop loses stability; m < 1: the
    loop at (d1, d2) is already past a crossing. None when no crossing up to `limit`, or
    when both delays are zero (the ray is a point).
    """
    if d1 == 0.0 and d2 == 0.0:
        return None

    def abscissa(m: float) -> float:
        return rightmost_roots(p, m * d1, m * d2, count=3).spectral_abscissa

    low, low_value = 0.0, abscissa(0.0)
    for i in range(1, steps + 1):
        high = limit * i / steps
        high_value = abscissa(high)
        if (high_value >= 0) != (low_value >= 0):
            for _ in range(40):
                mid = 0.5 * (low + high)
                if (abscissa(mid) >= 0) == (low_value >= 0):
                    low = mid
                else:
                    high = mid
            return 0.5 * (low + high)
        low, low_value = high, high_value
    return None


def verdict(continuous_stable: bool, sampled_stable: bool, margin: float | None) -> str:
    """OK, WARN (stable but close, or the two models disagree) or ERROR (the graph grows)."""
    if not sampled_stable:
        return "ERROR"
    if not continuous_stable or (margin is not None and margin < WARN_MARGIN):
        return "WARN"
    return "OK"


def margins(p: Mapping[str, float]) -> dict[str, Any]:
    """Everything the live report needs, for the parameters and delays in force."""
    d1, d2, rate = p["d1"], p["d2"], p["rate"]
    continuous = rightmost_roots(p, d1, d2)
    sampled = sampled_stability(p, rate, d1, d2)
    margin = ray_margin(p, d1, d2)
    top = continuous.roots[0]
    return {
        "d1": d1, "d2": d2, "KA": p["KA"], "rate": rate,
        "d_c_equal": equal_delay(p).sweep.critical_delay,
        "ray_margin": margin,
        "spectral_abscissa": continuous.spectral_abscissa,
        "dominant_frequency_hz": abs(top.imag) / (2 * 3.141592653589793),
        "sampled_spectral_radius": sampled.spectral_radius,
        "sampled_growth_rate": sampled.growth_rate,
        "sampled_frequency_hz": sampled.dominant_frequency_hz,
        "continuous_stable": continuous.stable, "sampled_stable": sampled.stable,
        "verdict": verdict(continuous.stable, sampled.stable, margin),
    }
