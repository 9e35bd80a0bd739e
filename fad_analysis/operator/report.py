"""`fad-analysis identify`: a recorded perturbation run in, the operator and margins out.

Only what a real device records is read: the force sensor and the carriage position
(`/fad/plant/force_sensor`, `/fad/plant/joint_states`) and the bag's parameters, from which
the perturbation is re-derived; never `/fad/human/joint_states`. The JSON contract is
`identify` below; a record that cannot tell says "identifiable": false and why, and
presents no number as an estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fad_analysis.operator.arm_impedance import NAMES, UNITS, measured_impedance
from fad_analysis.operator.fit import (DETERMINED_DELAY, DETERMINED_RELATIVE, LOWER, UPPER,
                                      ArmFit, fit_arm)
from fad_analysis.operator.margins import operator_margins, point_margins, stable_probability
from fad_analysis.operator.spectra import LineSpectra, NotIdentifiable, line_spectra
from fad_msgs_py.names import FORCE_SENSOR, PLANT_STATE

__all__ = ["identify", "identify_bag", "Identification", "identification", "RecordFit",
           "fit_record", "identification_of_bag", "bag_series", "finite", "MIN_SNR",
           "P_VALUE_FLOOR"]

MIN_SNR = 10.0  # median power signal-to-noise ratio over the lines, below: no excitation
P_VALUE_FLOOR = 1e-3  # of the residual test: below, the arm model does not explain the data
AMBIGUITY = 5.99  # cost within chi2(2) 95 % of the best at other delays: ambiguous delays
REALTIME_NOTE = ("a realtime record: the fit assumes the lockstep timing (each answer in "
                 "the tick after its state); answers the plant took late are not modelled")


def bag_series(path: str | Path) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """(parameters, t s, F_e N, y_e m) of a bag, on the ticks both topics hold (BagError).
    t is the plant's time, which the perturbation follows: a lockstep run's stamps are
    it; a realtime run's are wall-clock, from its first state's."""
    from fad_analysis.bag.report import read_bag
    data = read_bag(path)
    force = dict(zip(data.stamps.get(FORCE_SENSOR, []), data.values.get(FORCE_SENSOR, [])))
    carriage = dict(zip(data.stamps.get(PLANT_STATE, []), data.values.get(PLANT_STATE, [])))
    stamps = np.array(sorted(set(force) & set(carriage)), dtype=np.int64)
    origin = 0 if data.params.get("mode") != "realtime" or not carriage else min(carriage)
    return (data.params, (stamps - origin) * 1e-9,
            np.array([force[s] for s in stamps], dtype=float),
            np.array([carriage[s][0] for s in stamps], dtype=float))


def _fit_summary(spectra: LineSpectra, fit: ArmFit | None) -> dict[str, Any]:
    out: dict[str, Any] = {"lines": int(spectra.frequencies.size), "periods": spectra.periods,
                           "window_s": list(spectra.window),
                           "median_snr": float(np.median(spectra.snr()))}
    if fit is None:
        return out
    # the share of the force's power at the lines the fitted arm accounts for
    model = measured_impedance(fit.theta, spectra.s, spectra.h, spectra.lag_ticks)
    error = fit.la * spectra.force + model * spectra.theta
    vaf = 1.0 - np.sum(np.abs(error)**2) / np.sum(np.abs(fit.la * spectra.force)**2)
    out.update({"vaf": float(vaf), "cost": fit.cost, "dof": fit.dof, "p_value": fit.p_value,
                "sigma": dict(zip(NAMES, map(float, fit.sigma))),
                "determined": fit.determined(),
                "confounded": [list(c) for c in fit.confounded()],
                "other_minima": [{"d1": float(t[5]), "d2": float(t[6]), "cost": float(c)}
                                 for t, c in fit.alternatives[:5]]})
    return out


def _not_identifiable(reason: str, fit: dict | None = None) -> dict[str, Any]:
    return {"identifiable": False, "reason": reason, "estimate": {n: None for n in NAMES},
            "ci95": {}, "fit": fit or {}, "margins": None, "units": UNITS}


@dataclass(frozen=True)
class Identification:
    """What the identification decided (`doc`, the JSON contract of `identify`) and what
    it decided it from, so that a plot need not read and transform the record again."""

    doc: dict[str, Any]
    params: Mapping[str, Any] | None = None
    spectra: LineSpectra | None = None  # None: the record gave no line spectra


def identify(p: Mapping[str, Any], t: np.ndarray, force: np.ndarray, y_e: np.ndarray,
             fixed: Mapping[str, float] | None = None, KA: float | None = None
             ) -> dict[str, Any]:
    """The JSON contract for a run with parameters `p` and its recorded samples."""
    return identification(p, t, force, y_e, fixed, KA).doc


@dataclass(frozen=True)
class RecordFit:
    """A record's line spectra and the arm fitted to them, before any margin; or, where the
    record cannot tell, `refusal`: the JSON contract's answer saying why."""

    spectra: LineSpectra | None
    fit: ArmFit | None
    summary: dict[str, Any]
    refusal: dict[str, Any] | None = None


def fit_record(p: Mapping[str, Any], t: np.ndarray, force: np.ndarray, y_e: np.ndarray,
               fixed: Mapping[str, float] | None = None, drift: int | None = None
               ) -> RecordFit:
    """The arm fitted to a record (`drift`: see `line_spectra`), or why it cannot be."""
    try:
        spectra = line_spectra(p, t, force, y_e, drift)
    except NotIdentifiable as exc:
        return RecordFit(None, None, {}, _not_identifiable(f"not identifiable: {exc}"))
    snr = float(np.median(spectra.snr()))
    if not snr >= MIN_SNR:
        summary = _fit_summary(spectra, None)
        return RecordFit(spectra, None, summary, _not_identifiable(
            f"not identifiable: no excitation above the noise (median SNR {snr:.2g} over "
            f"{spectra.frequencies.size} lines; at least {MIN_SNR:g} needed)", summary))
    fit = fit_arm(spectra, p["la"], fixed)
    summary = _fit_summary(spectra, fit)
    if fit.p_value < P_VALUE_FLOOR:
        return RecordFit(spectra, fit, summary, _not_identifiable(
            f"not identifiable: the arm model leaves structured residuals (cost "
            f"{fit.cost:.1f} for {fit.dof} degrees of freedom, p = {fit.p_value:.1e})",
            summary))
    return RecordFit(spectra, fit, summary)


def identification(p: Mapping[str, Any], t: np.ndarray, force: np.ndarray, y_e: np.ndarray,
                   fixed: Mapping[str, float] | None = None, KA: float | None = None,
                   drift: int | None = None) -> Identification:
    """`identify`, with the line spectra it fitted."""
    record = fit_record(p, t, force, y_e, fixed, drift)
    if record.refusal is not None:
        return Identification(record.refusal, p, record.spectra)
    fit, summary = record.fit, record.summary
    low, high, determined, notes = _intervals(fit, dict(fixed or {}))
    summary["confounded"] = [list(c) for c in fit.confounded(determined)]  # as `reason` says
    summary["determined"] = {n: bool(v) for n, v in determined.items()}  # as the estimates
    if p.get("mode") == "realtime":
        notes.append(REALTIME_NOTE)
    margins = operator_margins(p, fit, KA)
    for other in fit.plausible:
        _widen(margins, point_margins(p, other, KA))
    margins["stable_probability"] = stable_probability(  # as sure as the widened interval
        margins["sampled_growth_rate"], margins["ci95"]["sampled_growth_rate"],
        margins["sampled_stable"])
    return Identification({"identifiable": True, "reason": "; ".join(notes),
            "estimate": {n: float(v) if determined[n] else None
                         for n, v in zip(NAMES, fit.theta)},
            "best_fit": dict(zip(NAMES, map(float, fit.theta))),
            "ci95": {n: [float(a), float(b)] for n, a, b in zip(NAMES, low, high)},
            "fixed": dict(fixed or {}), "fit": summary, "margins": finite(margins),
            "units": UNITS}, p, record.spectra)


def _intervals(fit: ArmFit, fixed: dict) -> tuple[np.ndarray, np.ndarray, dict, list]:
    """(low, high, determined, notes): the Fisher intervals widened to hold every parameter
    set the record cannot reject (`fit.plausible`); a parameter is an estimate when its
    interval's half-width is within 1.96 x 15 % (1.96 x 3 ms for a delay)."""
    low = np.maximum(fit.theta - 1.96 * fit.sigma, LOWER)
    high = np.minimum(fit.theta + 1.96 * fit.sigma, UPPER)
    if fit.plausible.size:
        low = np.minimum(low, fit.plausible.min(axis=0))
        high = np.maximum(high, fit.plausible.max(axis=0))
    allowed = 1.96 * np.where(np.arange(7) >= 5, DETERMINED_DELAY,
                              DETERMINED_RELATIVE * np.abs(fit.theta))
    determined = {name: name in fixed or (fit.determined()[name] and (high[k] - low[k]) / 2
                                          <= allowed[k]) for k, name in enumerate(NAMES)}
    notes = []
    rivals = [t for t, c in fit.alternatives if c - fit.cost < AMBIGUITY]
    if rivals:  # other delays fit as well: neither is an estimate; the intervals hold both
        determined["d1"] = determined["d2"] = False
        notes.append("the delays are ambiguous: " + " and ".join(
            f"d1 = {t[5]:.4f}, d2 = {t[6]:.4f} s" for t in [fit.theta, *rivals])
            + " fit equally well (every interval holds each)")
    pairs = ", ".join(f"{a} with {b} (correlation {r:+.3f})"
                      for a, b, r in fit.confounded(determined))
    undetermined = [n for n in NAMES if not determined[n]]
    if undetermined:
        notes.append(f"not determined by this record: {', '.join(undetermined)}"
                     + (f"; confounded: {pairs}" if pairs else ""))
    return low, high, determined, notes


def _widen(margins: dict, other: dict) -> None:
    """Stretch the intervals of `margins` to hold `other`'s values (another plausible
    parameter set's point margins); a margin None there (its search found nothing up to
    its limit) opens the interval upward."""
    for key in ("ray_margin", "d_c", "sampled_growth_rate"):
        interval = margins["ci95"][key]
        if interval is None:
            continue
        value = other[key]
        margins["ci95"][key] = ([interval[0], math.inf] if value is None else
                                [min(interval[0], value), max(interval[1], value)])
    if other["sampled_stable"] != margins["sampled_stable"]:
        margins["verdict_certain"] = False


def finite(value):
    """JSON has no infinity: an unbounded end is null."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [finite(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def identify_bag(path: str | Path, fixed: Mapping[str, float] | None = None,
                 KA: float | None = None) -> dict[str, Any]:
    """`identify` of a bag (BagError if it cannot be read)."""
    return identification_of_bag(path, fixed, KA).doc


def identification_of_bag(path: str | Path, fixed: Mapping[str, float] | None = None,
                          KA: float | None = None) -> Identification:
    p, t, force, y_e = bag_series(path)
    if t.size == 0:
        return Identification(_not_identifiable(
            "not identifiable: the bag holds no force-sensor and carriage samples of the "
            "same ticks"), p)
    found = identification(p, t, force, y_e, fixed, KA)
    return Identification({"bag": str(path), **found.doc}, p, found.spectra)
