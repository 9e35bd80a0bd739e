"""`identify`'s answer as text, for the command line and the run page."""

from __future__ import annotations

__all__ = ["identification_text", "number", "span"]


def identification_text(doc: dict) -> str:
    """`identify`'s answer in words: the operator with its intervals, and its margins."""
    from fad_analysis.theory.gain_bands import describe_bands
    if not doc["identifiable"]:
        return doc["reason"]
    lines = ["operator (95 % interval; '-' where this record cannot tell):"]
    for name, value in doc["best_fit"].items():
        low, high = doc["ci95"][name]
        shown_value = "-" if doc["estimate"][name] is None else f"{value:.4g}"
        interval = "fixed" if name in doc.get("fixed", {}) else f"[{low:.4g}, {high:.4g}]"
        lines.append(f"  {name:3s} {shown_value:>9s} {doc['units'][name]:10s} {interval}")
    if doc["reason"]:
        lines.append("  " + doc["reason"])
    m = doc["margins"]
    gains = m["max_stable_KA"]
    lines.append(f"margins at K_A = {m['KA']:g}, {m['rate']:g} Hz (95 % intervals):")
    lines.append(f"  ray margin {number(m['ray_margin'])} {span(m['ci95']['ray_margin'])}, "
                 f"equal-delay d_c {number(m['d_c'])} s {span(m['ci95']['d_c'])}")
    lines.append(f"  continuous {'stable' if m['continuous_stable'] else 'unstable'}, sampled "
                 f"{'stable' if m['sampled_stable'] else 'unstable'} (growth rate "
                 f"{number(m['sampled_growth_rate'])} 1/s {span(m['ci95']['sampled_growth_rate'])}"
                 f"{'' if m['verdict_certain'] else '; a plausible fit disagrees'})")
    limit = m["max_stable_KA_searched_to"]
    lines.append("  largest stable K_A from the run's: " + ", ".join(
        f"{kind} {number(gains[kind]) if gains[kind] else f'none below {limit:g}'}"
        for kind in ("continuous", "sampled")))
    lines.append("  stable K_A, sampled, the fitted arm: " + describe_bands(
        [tuple(band) for band in m["stable_KA_bands"]], highest=limit))
    return "\n".join(lines)


def span(interval) -> str:
    if interval is None:
        return "[unknown]"
    return f"[{number(interval[0])}, {'open' if interval[1] is None else number(interval[1])}]"


def number(x) -> str:
    return "none" if x is None else f"{x:.4g}"
