"""What the analysis predicts for the run's parameters, printed before it starts."""

from __future__ import annotations


def prediction(params: dict) -> dict:
    from fad_analysis.theory.gain_bands import gain_bands
    from fad_analysis.theory.margins import one_tick_late, safe_hold
    from fad_analysis.theory.sampled import sampled_stability
    from fad_analysis.theory.spectrum import rightmost_roots
    continuous = rightmost_roots(params, params["d1"], params["d2"])
    sampled = sampled_stability(params, params["rate"], params["d1"], params["d2"])
    late = one_tick_late(params)
    hold = safe_hold(params)
    return {"continuous_abscissa": continuous.spectral_abscissa,
            "continuous_stable": continuous.stable, "sampled_stable": sampled.stable,
            "sampled_growth_rate": sampled.growth_rate,
            "one_tick_late_stable": late.stable, "one_tick_late_growth_rate": late.growth_rate,
            "safe_hold_stable": hold.stable, "safe_hold_growth_rate": hold.growth_rate,
            "stable_KA_bands": [list(band) for band in gain_bands(
                params, params["rate"], params["d1"], params["d2"])],
            "operator_changes": _after_each_change(params)}


def _after_each_change(params: dict) -> list[dict]:
    """The sampled loop with the operator as each change of its schedule leaves it."""
    from fad_analysis.theory.gain_bands import gain_bands
    from fad_analysis.theory.sampled import sampled_stability
    from fad_core.operator_schedule import operator_at, parse_schedule
    changes = parse_schedule(params["operator_schedule"])
    out = []
    for change in changes:
        end = change.at + change.ramp
        operator = operator_at(params, changes, end)
        q = {**params, **operator}
        loop = sampled_stability(q, q["rate"], q["d1"], q["d2"])
        out.append({"from_s": end, "operator": operator,
                    "sampled_stable": loop.stable, "sampled_growth_rate": loop.growth_rate,
                    "stable_KA_bands": [list(b) for b in gain_bands(q, q["rate"], q["d1"],
                                                                    q["d2"])]})
    return out


def describe_prediction(params: dict, pred: dict) -> str:
    from fad_analysis.theory.gain_bands import describe_bands
    rate = params["rate"]
    lines = [f"continuous loop: spectral abscissa {pred['continuous_abscissa']:+.3f} 1/s "
             f"({'stable' if pred['continuous_stable'] else 'UNSTABLE'})"]
    growth = pred["sampled_growth_rate"]
    if pred["sampled_stable"]:
        lines.append(f"sampled loop at {rate:g} Hz: stable (growth {growth:+.3f} 1/s)")
    else:
        doubling = 0.693 / growth if growth else None
        detail = "" if doubling is None else (
            f", growth {growth:+.3f} 1/s: x2 every "
            + (f"{doubling:.2f} s" if doubling >= 0.1 else f"{1e3 * doubling:.2f} ms"))
        lines.append(f"WARNING: sampled loop at {rate:g} Hz is UNSTABLE{detail}. "
                     "See `fad-analysis sampled` for the rate it needs.")
    lines.append(f"stable K_A at {rate:g} Hz with this operator: "
                 + describe_bands(pred["stable_KA_bands"]))
    for change in pred["operator_changes"]:
        growth = change["sampled_growth_rate"]
        lines.append(f"{'' if change['sampled_stable'] else 'WARNING: '}from "
                     f"{change['from_s']:g} s (operator_schedule): sampled loop "
                     f"{'stable' if change['sampled_stable'] else 'UNSTABLE'} (growth "
                     f"{growth:+.3f} 1/s), stable K_A: "
                     + describe_bands(change["stable_KA_bands"]))
    late = pred["one_tick_late_growth_rate"]
    lines.append("with every answer a tick later, for good: "
                 + ("stable" if pred["one_tick_late_stable"] else "UNSTABLE")
                 + ("" if late is None else f" (growth {late:+.3f} 1/s)"))
    hold = pred["safe_hold_growth_rate"]
    lines.append(f"safe state's hold with this human: stable (growth {hold:+.3f} 1/s)"
                 if pred["safe_hold_stable"] else
                 f"WARNING: the safe state's hold is UNSTABLE with these reflex delays "
                 f"(growth {hold:+.3f} 1/s): a fault would not bring the carriage to rest")
    return "\n".join(lines)
