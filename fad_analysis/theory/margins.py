"""Stability margins of one operating point, as the analysis node reports them live."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from fad_analysis.theory.equal_delay import critical_delays, equal_delay
from fad_analysis.theory.gain_bands import gain_bands
from fad_analysis.theory.independent import crossing_curves
from fad_analysis.theory.sampled import sampled_stability
from fad_analysis.theory.spectrum import rightmost_roots
from fad_core.fail_safe import hold_loop_params

__all__ = ["ray_margin", "margins", "safe_hold", "one_tick_late", "verdict"]

#: Below this delay margin along the current ray the verdict is WARN.
WARN_MARGIN = 1.2


def ray_margin(p: Mapping[str, float], d1: float, d2: float, limit: float = 4.0,
               samples: int = 20000) -> float | None:
    """Smallest scale m such that delays (m d1, m d2) put a root on the imaginary axis.

    m > 1: the delays can grow by that factor before a root reaches the axis; m < 1: the
    point (d1, d2) is already past a crossing. Found where the crossing curves cut the ray
    (interpolated between curve samples), so it costs one vectorised curve computation.
    None when no crossing up to `limit`, or when both delays are zero.
    """
    if d1 == 0.0 and d2 == 0.0:
        return None
    if d1 == 0.0 or d2 == 0.0:  # along an axis: the single-delay sweep is exact
        key, delay = ("d2_c", d2) if d1 == 0.0 else ("d1_c", d1)
        critical = critical_delays(p, max_delay=limit * delay)[key]
        return None if critical is None else critical / delay
    curves = crossing_curves(p, limit * d1 if d1 else 1e-9, limit * d2 if d2 else 1e-9,
                             samples)
    direction = np.array([d1, d2]) / np.hypot(d1, d2)
    normal = np.array([-direction[1], direction[0]])
    best = None
    for branch in curves.branches:
        points = branch[:, :2]
        side = points @ normal  # signed distance from the ray's line
        along = points @ direction
        ok = np.all(np.isfinite(points[:-1] + points[1:]), axis=1)  # NaN: out of the window
        cut = ok & (np.sign(side[:-1]) * np.sign(side[1:]) <= 0) & (side[:-1] != side[1:])
        for i in np.nonzero(cut)[0]:
            w = side[i] / (side[i] - side[i + 1])
            distance = along[i] + w * (along[i + 1] - along[i])
            if distance > 0:
                m = distance / np.hypot(d1, d2)
                best = m if best is None else min(best, m)
    return None if best is None or best > limit else float(best)


def verdict(continuous_stable: bool, sampled_stable: bool, margin: float | None) -> str:
    """OK, WARN (stable but close, or the two models disagree) or ERROR (the graph grows)."""
    if not sampled_stable:
        return "ERROR"
    if not continuous_stable or (margin is not None and margin < WARN_MARGIN):
        return "WARN"
    return "OK"


def safe_hold(p: Mapping[str, float]):
    """The sampled loop the safe state's hold closes with the human (eq. 8, K_A = 1).

    The plant's drive computes the hold from its own state, so the command has no latency;
    the hand position still reaches the plant `pipeline` ticks late."""
    return sampled_stability(hold_loop_params(p), p["rate"], p["d1"], p["d2"], latency=0,
                             hand_latency=p["pipeline"])


def one_tick_late(p: Mapping[str, float]):
    """The loop if every answer came a tick later than the scheme has it, for good."""
    return sampled_stability(p, p["rate"], p["d1"], p["d2"], latency=p["pipeline"] + 1)


def margins(p: Mapping[str, float]) -> dict[str, Any]:
    """Everything the live report needs, for the parameters and delays in force."""
    d1, d2, rate = p["d1"], p["d2"], p["rate"]
    continuous = rightmost_roots(p, d1, d2)
    sampled = sampled_stability(p, rate, d1, d2)
    margin = ray_margin(p, d1, d2)
    top = continuous.roots[0]
    hold = safe_hold(p)
    late = one_tick_late(p)
    return {
        "d1": d1, "d2": d2, "KA": p["KA"], "rate": rate,
        "d_c_equal": equal_delay(p).sweep.critical_delay,
        "ray_margin": margin,
        "spectral_abscissa": continuous.spectral_abscissa,
        "dominant_frequency_hz": abs(top.imag) / (2 * 3.141592653589793),
        "sampled_spectral_radius": sampled.spectral_radius,
        "sampled_growth_rate": sampled.growth_rate,
        "sampled_frequency_hz": sampled.dominant_frequency_hz,
        "one_tick_late_growth_rate": late.growth_rate, "one_tick_late_stable": late.stable,
        "continuous_stable": continuous.stable, "sampled_stable": sampled.stable,
        "safe_hold_growth_rate": hold.growth_rate, "safe_hold_stable": hold.stable,
        # every band of K_A (1 to 1e6) that keeps this loop stable: need not be one
        "stable_KA_bands": [list(band) for band in gain_bands(p, rate, d1, d2)],
        "verdict": verdict(continuous.stable, sampled.stable, margin),
    }
