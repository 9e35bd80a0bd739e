"""That operator's stability margins on this device at its rate, with what certainty.

The point values are the analysis of `fad_analysis.theory` for the device's parameters
with the fitted arm in place; their 95 % intervals are first order, from the fit's
covariance in the coordinates (J, B, K, K Gp, K Gv, d1, d2) and each margin's gradient
there (`_spread`). A direction the record cannot pin down (equal delays: d1 with G_v; a
short record: K with K Gp) has a large variance but, for a margin set by the arm's
impedance near the crossing frequency, which the record does measure, a small gradient.
Tried first and dropped: Gaussian draws importance-weighted by the likelihood (1-5
effective draws of 22-52) and Metropolis chains (R-hat 1.2-1.3 after 16 x 16 000 steps in
the curved K - K Gp valley of a 30 s record): both too slow to be trusted here. The
largest stable K_A gets its interval from the implicit function theorem at the boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from fad_analysis.operator.arm_impedance import from_linear, params_with, to_linear
from fad_analysis.operator.fit import ArmFit, FisherEstimate
from fad_analysis.theory.dominant_root import growth_from, root_of
from fad_analysis.theory.equal_delay import equal_delay
from fad_analysis.theory.margins import ray_margin
from fad_analysis.theory.gain_bands import HIGHEST_GAIN, gain_bands
from fad_analysis.theory.sampled import largest_stable, sampled_stability
from fad_analysis.theory.spectrum import rightmost_roots

__all__ = ["operator_margins", "point_margins", "stable_probability",
           "growth_interval", "linear_gradient", "sampled_growth", "growth_and_root",
           "GrowthAt", "growth_at"]

GAIN_TOLERANCE = 1e-4  # relative, of the largest stable K_A (0.002 was wider than its interval)
RAY_LIMIT = 10.0  # the ray margin is searched up to this factor; beyond, None
D_C_LIMIT = 2.0  # s, equal_delay's search for d_c


def sampled_growth(q: Mapping[str, float], theta, near: complex | None = None) -> float:
    """The sampled loop's growth rate (1/s) of the device `q` with the arm `theta`
    (`growth_and_root`)."""
    return growth_and_root(q, theta, near)[0]


def growth_and_root(q: Mapping[str, float], theta, near: complex | None = None
                    ) -> tuple[float, complex | None]:
    """(growth rate, dominant root) of the device `q` with the arm `theta`. `near`: the
    dominant root of a nearby loop, from which Newton's method finds this one's
    (`fad_analysis.theory.dominant_root`: no eigenvalues of the long delay queues of the
    operators a window allows); the eigenvalues where it cannot, or without `near`."""
    r = params_with(q, theta)
    if near is not None:
        found = growth_from(r, r["rate"], r["d1"], r["d2"], near)
        if found is not None:
            return found
    result = sampled_stability(r, r["rate"], r["d1"], r["d2"])
    return result.growth_rate, root_of(result)


@dataclass(frozen=True)
class GrowthAt:
    """The sampled growth rate at one gain for the fitted arm, its dominant root and its
    gradient in the fit's linear coordinates (NaN where one cannot be had)."""

    KA: float
    growth: float
    root: complex | None
    gradient: np.ndarray


def growth_at(p: Mapping[str, float], fit: FisherEstimate, KA: float,
              near: complex | None = None) -> GrowthAt:
    """The growth at `KA` for `fit`'s arm and its gradient (`near`: as `growth_and_root`)."""
    q = {**p, "KA": float(KA)}
    growth, root = growth_and_root(q, fit.theta, near)
    gradient = linear_gradient(lambda theta: sampled_growth(q, theta, root),
                               to_linear(fit.theta), growth)
    return GrowthAt(float(KA), growth, root, gradient)


def linear_gradient(value, phi: np.ndarray, base: float) -> np.ndarray:
    """d value / d phi by forward differences (1e-4 s for a delay, 1e-3 relative else)."""
    gradient = np.zeros(7)
    for i in range(7):
        step = 1e-4 if i >= 5 else 1e-3 * max(abs(phi[i]), 1e-6)
        moved = phi.copy()
        moved[i] += step
        changed = value(from_linear(moved))
        gradient[i] = np.nan if changed is None or base is None else (changed - base) / step
    return gradient


def _spread(value, fit: FisherEstimate, base: float | None) -> float | None:
    """First-order 1 sigma of `value(theta)` from the fit's covariance in (J, B, K, K Gp,
    K Gv, d1, d2): the directions the record cannot tell apart carry a large variance but,
    for a margin that depends on the arm's impedance near the crossing, a small gradient."""
    if base is None:
        return None
    return _sigma(linear_gradient(value, to_linear(fit.theta), base), fit)


def _sigma(gradient: np.ndarray, fit: FisherEstimate) -> float | None:
    """First-order 1 sigma of a value whose gradient in the fit's linear coordinates is
    `gradient`; None where the gradient could not be had."""
    if not np.all(np.isfinite(gradient)):
        return None
    return float(np.sqrt(max(gradient @ fit.phi_covariance @ gradient, 0.0)))


def _interval(base: float | None, sigma: float | None, floor: float | None = None,
              limit: float | None = None) -> list | None:
    """base -+ 1.96 sigma, the lower end no lower than `floor` (a margin is never negative);
    [limit, inf] when there is no base because the search found nothing up to `limit`."""
    if base is None:
        return None if limit is None else [limit, math.inf]
    if sigma is None:  # no gradient (a search's end nearby): the plausible sets widen it
        return [base, base]
    low = base - 1.96 * sigma
    return [low if floor is None else max(floor, low), base + 1.96 * sigma]


def stable_probability(growth: float | None, interval: list | None, stable: bool) -> float:
    """P(the sampled growth rate < 0) under a normal spread about `growth` whose 95 % reach
    toward the boundary is the reported `interval`'s (the first-order one, or as widened to
    every plausible parameter set): an interval that just touches 0 gives 0.975. Without
    a growth rate or a spread: the verdict itself, 1 or 0."""
    if growth is None or interval is None:
        return float(stable)
    reach = interval[1] - growth if growth < 0 else growth - interval[0]
    if not reach > 0:
        return float(growth < 0)
    if not math.isfinite(reach):
        return 0.5
    return float(0.5 * math.erfc(growth * 1.96 / (reach * math.sqrt(2.0))))


def _bounded_gain(stable, lowest: float) -> float | None:
    """The largest stable K_A from `lowest`; None when none is found up to HIGHEST_GAIN."""
    gain = largest_stable(stable, lowest, HIGHEST_GAIN, GAIN_TOLERANCE)
    return None if gain is None or gain * 2.0 > HIGHEST_GAIN else gain


def _continuous_gain(q: Mapping[str, float], lowest: float) -> float | None:
    return _bounded_gain(lambda g: rightmost_roots({**q, "KA": g}, q["d1"], q["d2"]).stable,
                         lowest)


def _sampled_gain(q: Mapping[str, float], lowest: float) -> float | None:
    return _bounded_gain(
        lambda g: sampled_stability({**q, "KA": g}, q["rate"], q["d1"], q["d2"]).stable, lowest)


def _gain_interval(q: Mapping[str, float], fit: FisherEstimate, gain: float | None,
                   growth) -> list | None:
    """First-order 95 % interval of the largest stable K_A from the implicit function
    theorem at the boundary (g, the growth rate there, stays 0): dK = -(dg/dphi) dphi /
    (dg/dK). None when there is no boundary (stable to the search's end)."""
    if gain is None:
        return None
    at = {**q, "KA": gain}
    base = growth(at)
    d_gain = (growth({**at, "KA": gain * 1.01}) - base) / (0.01 * gain)
    if not np.isfinite(d_gain) or d_gain <= 0:
        return None
    sigma = _spread(lambda theta: growth(params_with(at, theta)), fit, base)
    if sigma is None:
        return None
    sigma /= d_gain
    # the search stops with the boundary between `gain` (stable) and gain (1 + tolerance):
    # the interval holds that whole bracket (a first-order spread narrower than the
    # tolerance once excluded the true boundary)
    return [max(q["KA"], gain - 1.96 * sigma), gain * (1.0 + GAIN_TOLERANCE) + 1.96 * sigma]


def point_margins(p: Mapping[str, float], theta: np.ndarray, KA: float | None = None
                  ) -> dict[str, Any]:
    """The ray margin, d_c and sampled verdict and growth rate of one parameter set."""
    q = params_with(p, theta)
    if KA is not None:
        q["KA"] = float(KA)
    sampled = sampled_stability(q, q["rate"], q["d1"], q["d2"])
    return {"ray_margin": ray_margin(q, q["d1"], q["d2"], RAY_LIMIT),
            "d_c": equal_delay(q, D_C_LIMIT).sweep.critical_delay,
            "sampled_stable": bool(sampled.stable), "sampled_growth_rate": sampled.growth_rate}


def operator_margins(p: Mapping[str, float], fit: FisherEstimate, KA: float | None = None
                     ) -> dict[str, Any]:
    """The margins of the JSON contract for the device `p` (the bag's parameters) with the
    fitted arm, at `KA` (default: the run's). The largest stable K_A is searched upward
    from the run's K_A, at which the experiment ran."""
    q = params_with(p, fit.theta)
    run_gain = float(p["KA"])
    if KA is not None:
        q["KA"] = float(KA)
    rate = q["rate"]

    def margin_of(theta):
        r = params_with(q, theta)
        return ray_margin(r, r["d1"], r["d2"], RAY_LIMIT)

    def critical_of(theta):
        return equal_delay(params_with(q, theta), D_C_LIMIT).sweep.critical_delay

    def growth_of(theta):
        return sampled_growth(q, theta)

    margin, d_c, growth = margin_of(fit.theta), critical_of(fit.theta), growth_of(fit.theta)
    sampled_ok = bool(sampled_stability(q, rate, q["d1"], q["d2"]).stable)
    continuous_ok = bool(rightmost_roots(q, q["d1"], q["d2"]).stable)
    growth_interval = _interval(growth, _spread(growth_of, fit, growth))
    gains = {"continuous": _continuous_gain(q, run_gain), "sampled": _sampled_gain(q, run_gain)}
    growth_at = {"continuous": lambda r: rightmost_roots(r, r["d1"], r["d2"]).spectral_abscissa,
                 "sampled": lambda r: sampled_stability(r, rate, r["d1"], r["d2"]).growth_rate}
    return {
        "KA": q["KA"], "rate": rate,
        "d_c": d_c, "ray_margin": margin,
        "continuous_stable": continuous_ok, "sampled_stable": sampled_ok,
        "verdict_certain": True,  # False when a plausible parameter set disagrees
        "sampled_growth_rate": growth,
        "max_stable_KA": gains, "max_stable_KA_searched_to": HIGHEST_GAIN,
        # every band of K_A from 1 where the sampled loop with the fitted arm is stable
        # (point values: the stable set need not be one interval, docs/analysis.md)
        "stable_KA_bands": [list(band) for band in gain_bands(q, rate, q["d1"], q["d2"])],
        "ray_margin_searched_to": RAY_LIMIT, "d_c_searched_to": D_C_LIMIT,
        # P(sampled growth rate < 0) under the growth rate's interval (`stable_probability`)
        "stable_probability": stable_probability(growth, growth_interval, sampled_ok),
        "ci95": {"d_c": _interval(d_c, _spread(critical_of, fit, d_c), 0.0, D_C_LIMIT),
                 "ray_margin": _interval(margin, _spread(margin_of, fit, margin), 0.0,
                                         RAY_LIMIT),
                 "sampled_growth_rate": growth_interval,
                 "max_stable_KA": {k: _gain_interval(q, fit, g, growth_at[k])
                                   for k, g in gains.items()}},
    }


def growth_interval(p: Mapping[str, float], fit: ArmFit, KA: float,
                    at: GrowthAt | None = None) -> list[float] | None:
    """The 95 % interval of the sampled loop's growth rate (1/s) at `KA` for the fitted
    arm, as `identify` reports it: first order, widened to hold every plausible parameter
    set's growth. None when the first-order spread cannot be had (no gradient). `at`: the
    growth at KA already found (`growth_at`)."""
    at = growth_at(p, fit, KA) if at is None else at
    sigma = _sigma(at.gradient, fit)
    if sigma is None:
        return None
    low, high = at.growth - 1.96 * sigma, at.growth + 1.96 * sigma
    q = {**p, "KA": float(KA)}
    for other in fit.plausible:
        value = sampled_growth(q, other, at.root)
        low, high = min(low, value), max(high, value)
    return [float(low), float(high)]
