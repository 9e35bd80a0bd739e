"""The K_A governor's changes as a bag holds them (its decisions on /fad/analysis/governor),
each with the estimate it came from and, for a simulated operator, the true margin then.

The truth: the bag's parameters give the simulated human's operator at every moment
(`operator_schedule`), so each change gets the sampled growth rate of the true operator
at the gain it left and at the gain it went to, at the time it took effect.
"""

from __future__ import annotations

import json
from typing import Any, Mapping

from fad_core.update_ticks import starting_gain
from fad_msgs_py.names import GOVERNOR_STATUS, governor_decision_in

__all__ = ["decisions_in", "governor_changes", "governor_lines", "true_growth"]


def decisions_in(msg, stamp_ns) -> list[dict[str, Any]]:
    """The governor decisions of one recorded DiagnosticArray (rosbags' message)."""
    out = []
    for status in msg.status:
        if status.name != GOVERNOR_STATUS:
            continue
        values = {kv.key: kv.value for kv in status.values}
        try:
            tick, gain, reason = governor_decision_in(values)
        except (KeyError, ValueError):
            continue  # not a decision fad wrote: left out
        out.append({"t_s": stamp_ns(msg.header.stamp) * 1e-9, "window_tick": tick,
                    "KA": gain, "reason": reason or status.message,
                    "window": json.loads(values.get("window", "{}") or "{}"),
                    "growth_ci95": json.loads(values.get("growth_ci95_at_target", "null"))})
    return out


def true_growth(p: Mapping[str, Any], t: float, KA: float) -> float:
    """The sampled growth rate (1/s) of the simulated operator at run time `t` (s) at `KA`."""
    from fad_analysis.theory.sampled import sampled_stability
    from fad_core.operator_schedule import operator_at, parse_schedule
    q = {**p, **operator_at(p, parse_schedule(p.get("operator_schedule", "")), t), "KA": KA}
    return sampled_stability(q, q["rate"], q["d1"], q["d2"]).growth_rate


def governor_changes(decisions: list[dict[str, Any]], p: Mapping[str, Any],
                     simulated: bool) -> list[dict[str, Any]]:
    """Every decision that changed the gain in force (or ended it: the safe state), with
    the true sampled growth at the gain before and after where the operator is
    `simulated` (the bag's parameters are then its truth)."""
    changes, current = [], starting_gain(p)
    for decision in sorted(decisions, key=lambda d: d["t_s"]):
        if decision["KA"] == current:
            continue
        change = {**decision, "KA_from": current}
        if simulated:
            change["true_growth_before"] = true_growth(p, decision["t_s"], current)
            if decision["KA"] is not None:
                change["true_growth_after"] = true_growth(p, decision["t_s"], decision["KA"])
        changes.append(change)
        if decision["KA"] is None:
            break
        current = decision["KA"]
    return changes


def governor_lines(changes: list[dict[str, Any]]) -> list[str]:
    """The report's Markdown section."""
    lines = ["", "## K_A governor", "", "| from (s) | K_A | estimated growth at the new K_A "
             "(1/s, 95 %) | true growth before -> after (1/s) | why |", "|---|---|---|---|---|"]
    for c in changes:
        to = "safe state" if c["KA"] is None else f"{c['KA']:.4g}"
        ci = c.get("growth_ci95")
        estimated = "" if not ci else f"{ci[0]:+.3f} to {ci[1]:+.3f}"
        truth = ""
        if "true_growth_before" in c:
            after = c.get("true_growth_after")
            truth = f"{c['true_growth_before']:+.3f}" + (
                "" if after is None else f" -> {after:+.3f}")
        lines.append(f"| {c['t_s']:.3f} | {c['KA_from']:.4g} -> {to} | {estimated} | "
                     f"{truth} | {c['reason']} |")
    if not changes:
        lines.append("| | the request stood | | | |")
    return lines
