"""That operator's stability margins on this device at its rate, with what certainty.

The point values are the analysis of `fad_analysis.theory` for the device's parameters
with the fitted arm in place. Their spread comes from the fit's confidence region, sampled
by a Metropolis chain over the likelihood (`weighted_draws`), so that a direction the data
do not pin down (equal delays: d1 with G_v) is explored as far as the data allow and no
further. The ray margin, the equal-delay d_c and the sampled verdict are computed for
every draw (`stable_probability` is the weighted share of stable draws); the largest stable
K_A, a search of its own, gets a first-order interval from the implicit function theorem
at the boundary (dK/dtheta = -(dg/dtheta) / (dg/dK), g the growth rate there).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from fad_analysis.operator.arm_impedance import NAMES, from_linear, params_with, to_linear
from fad_analysis.operator.fit import LOWER, UPPER, ArmFit, cost
from fad_analysis.operator.spectra import LineSpectra
from fad_analysis.theory.equal_delay import equal_delay
from fad_analysis.theory.margins import ray_margin
from fad_analysis.theory.sampled import largest_stable, sampled_stability
from fad_analysis.theory.spectrum import rightmost_roots

__all__ = ["operator_margins", "weighted_draws"]

GAIN_TOLERANCE = 0.002  # relative, of the largest stable K_A
HIGHEST_GAIN = 1e6  # searched up to; beyond, "no bound found" (null)


CHAIN_STEPS, BURN_IN = 30000, 5000  # Metropolis steps over the cost (about 50 us each)


def weighted_draws(fit: ArmFit, spectra: LineSpectra, count: int, seed: int = 0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(draws x 7, equal weights summing to 1) of the confidence region: a random-walk
    Metropolis chain over exp(-cost / 2) (flat within the physical bounds), in the
    coordinates of `to_linear`, its steps shaped by the fit's covariance and their size
    tuned during the burn-in to accept about a quarter; thinned to `count` draws. The
    delays' phase makes the likelihood far from Gaussian where the record is short: a
    chain follows its true shape, which draws from the Gaussian (importance-weighted,
    tried first) did not (2 effective draws of 40)."""
    rng = np.random.default_rng(seed)
    covariance = fit.phi_covariance
    values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
    root = vectors * np.sqrt(np.clip(values, 0.0, None))
    scale = max(1.0, fit.cost / (fit.inflation * max(fit.dof, 1)))
    here, here_cost = to_linear(fit.theta), fit.cost
    step, accepted, kept = 2.38 / np.sqrt(7), 0, []
    for k in range(CHAIN_STEPS):
        trial = here + step * (root @ rng.standard_normal(7))
        theta = from_linear(trial)
        if np.all((theta >= LOWER) & (theta <= UPPER)):
            trial_cost = cost(theta, spectra, fit.la)
            if np.log(rng.uniform()) < -(trial_cost - here_cost) / (2 * scale):
                here, here_cost = trial, trial_cost
                accepted += 1
        if k < BURN_IN and k % 100 == 99:  # aim at a quarter accepted
            step *= np.exp(accepted / 100 - 0.25)
            accepted = 0
        elif k >= BURN_IN:
            kept.append(here)
    chosen = np.array(kept)[np.linspace(0, len(kept) - 1, count).astype(int)]
    return from_linear(chosen), np.full(count, 1.0 / count)


def _quantiles(values: np.ndarray, weights: np.ndarray, qs=(0.025, 0.975)) -> list | None:
    ok = np.isfinite(values)
    if not np.any(ok):
        return None
    order = np.argsort(values[ok])
    v, w = values[ok][order], weights[ok][order]
    cumulative = np.cumsum(w) / np.sum(w)
    return [float(v[min(np.searchsorted(cumulative, q), v.size - 1)]) for q in qs]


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


def _gain_interval(q: Mapping[str, float], fit: ArmFit, gain: float | None, growth) -> list | None:
    """First-order 95 % interval of the largest stable K_A from the growth rate's gradient
    at the boundary; None when there is no boundary (stable to the search's end)."""
    if gain is None:
        return None
    at = {**q, "KA": gain}
    base = growth(at)
    d_gain = (growth({**at, "KA": gain * 1.01}) - base) / (0.01 * gain)
    if not np.isfinite(d_gain) or d_gain <= 0:
        return None
    gradient = np.zeros(7)
    for i, name in enumerate(NAMES):
        step = 1e-4 if name.startswith("d") else 1e-3 * max(abs(fit.theta[i]), 1e-6)
        gradient[i] = (growth({**at, name: at[name] + step}) - base) / step
    sigma = float(np.sqrt(gradient @ fit.covariance @ gradient)) / d_gain
    return [max(q["KA"], gain - 1.96 * sigma), gain + 1.96 * sigma]


def operator_margins(p: Mapping[str, float], fit: ArmFit, spectra: LineSpectra,
                     KA: float | None = None, draws: int = 100, seed: int = 0
                     ) -> dict[str, Any]:
    """The margins of the JSON contract for the device `p` (the bag's parameters) with the
    fitted arm, at `KA` (default: the run's). The largest stable K_A is searched upward
    from the run's K_A, at which the experiment ran."""
    q = params_with(p, fit.theta)
    run_gain = float(p["KA"])
    if KA is not None:
        q["KA"] = float(KA)
    rate = q["rate"]

    def point(r):
        return (ray_margin(r, r["d1"], r["d2"]), equal_delay(r).sweep.critical_delay,
                bool(sampled_stability(r, rate, r["d1"], r["d2"]).stable))

    margin, d_c, sampled_ok = point(q)
    continuous_ok = bool(rightmost_roots(q, q["d1"], q["d2"]).stable)
    samples, weights = weighted_draws(fit, spectra, draws, seed)
    per_draw = [point(params_with(q, d)) for d in samples]
    margins_ = np.array([np.nan if m is None else m for m, _, _ in per_draw], dtype=float)
    criticals = np.array([np.nan if c is None else c for _, c, _ in per_draw], dtype=float)
    stable = np.array([s for _, _, s in per_draw], dtype=float)
    gains = {"continuous": _continuous_gain(q, run_gain), "sampled": _sampled_gain(q, run_gain)}
    growth = {"continuous": lambda r: rightmost_roots(r, r["d1"], r["d2"]).spectral_abscissa,
              "sampled": lambda r: sampled_stability(r, rate, r["d1"], r["d2"]).growth_rate}
    return {
        "KA": q["KA"], "rate": rate,
        "d_c": d_c, "ray_margin": margin,
        "continuous_stable": continuous_ok, "sampled_stable": sampled_ok,
        "max_stable_KA": gains, "max_stable_KA_searched_to": HIGHEST_GAIN,
        "stable_probability": float(np.sum(weights * stable)) if samples.size else None,
        "ci95": {"d_c": _quantiles(criticals, weights),
                 "ray_margin": _quantiles(margins_, weights),
                 "max_stable_KA": {k: _gain_interval(q, fit, g, growth[k])
                                   for k, g in gains.items()}},
        "draws": int(samples.shape[0]),
        "effective_draws": float(1.0 / np.sum(weights**2)) if samples.size else 0.0,
    }
