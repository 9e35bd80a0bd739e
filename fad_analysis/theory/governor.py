"""The K_A governor's choice: the gain nearest the request that keeps a growth margin for
every operator an estimate allows (issue 28).

For each operator in the estimate's region (its centre and the corners of its 95 %
intervals, say) the gains whose sampled loop grows at most -sigma_min form bands
(`gain_bands` on the circle exp(-sigma_min h)); the gains that serve all of them are the
bands' intersection, clipped to the device's [KA_min, KA_max]. Of those the governor
takes the one nearest the request (by ratio: K_A multiplies the force), finding the bands
of those operators only that bound it (`choose_gain`). None when no gain
keeps the margin for all: the device must then go to its safe state, and the reason says
which operator left no gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

from fad_analysis.theory.gain_bands import gain_bands, keeps_growth

__all__ = ["Bands", "intersect", "nearest", "off_request", "GainChoice", "choose_gain",
           "admits"]

Bands = list[tuple[float, float]]


def intersect(a: Bands, b: Bands) -> Bands:
    """The gains in both band lists (each sorted, non-overlapping)."""
    out, i, j = [], 0, 0
    while i < len(a) and j < len(b):
        low, high = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        if low <= high:
            out.append((low, high))
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return out


def off_request(gain: float, request: float) -> float:
    """How far a gain is from the request: by ratio (K_A multiplies the force)."""
    return abs(math.log(gain / request))


def nearest(bands: Bands, request: float) -> float | None:
    """The gain of `bands` nearest `request` by ratio (the request itself if allowed)."""
    best = None
    for low, high in bands:
        gain = min(max(request, low), high)
        if best is None or off_request(gain, request) < off_request(best, request):
            best = gain
    return best


@dataclass(frozen=True)
class GainChoice:
    gain: float | None  # None: no gain in the device's band keeps the margin
    allowed: Bands  # every gain that does, within [KA_min, KA_max]
    reason: str  # one line: why the gain is not the request, or why there is none


def _key(operator: Mapping[str, float]) -> tuple:
    return tuple(sorted(operator.items()))


def admits(device: Mapping[str, float], operator: Mapping[str, float], gain: float,
           sigma_min: float, known: dict | None = None) -> bool:
    """Whether `gain` keeps a growth of -sigma_min for `operator` on `device` (the winding
    count's verdict, `keeps_growth`). `known`: verdicts and bands found already."""
    known = {} if known is None else known
    key = (_key(operator), float(gain))
    if key not in known:
        q = {**device, **operator, "KA": float(gain)}
        known[key] = keeps_growth(q, q["rate"], q["d1"], q["d2"], -sigma_min)
    return known[key]


def choose_gain(device: Mapping[str, float], operators: Sequence[Mapping[str, float]],
                request: float, band: tuple[float, float], sigma_min: float,
                known: dict | None = None) -> GainChoice:
    """The governed K_A for the device `device` (rate, controller) with each of
    `operators` (mappings of J, B, K, Gp, Gv, d1, d2) at the handles. `known`: the bands
    and verdicts of operators already judged (for this device, band and sigma_min), added
    to.

    The bands are found as they are needed: the first operator's; then, at the gain
    nearest the request in the bands found so far, each other operator's verdict
    (`admits`); the first that refuses it has its bands found and intersected, until every
    operator admits the gain. That gain is the one the intersection of all the operators'
    bands gives: it lies in each of them, and is the nearest the request in a set that
    holds their intersection. `allowed` is the intersection of the bands found: the gains
    that keep the margin for the operators that bound the choice (every other one was
    judged at the gain chosen), so it may hold gains another operator refuses."""
    allowed: Bands = [band]
    known = {} if known is None else known
    bounded: set[int] = set()

    def bound_by(number: int) -> Bands:
        bounded.add(number)
        key = _key(operators[number])
        if key not in known:
            q = {**device, **operators[number]}
            known[key] = gain_bands(q, q["rate"], q["d1"], q["d2"], lowest=band[0],
                                    highest=band[1], growth_at_most=-sigma_min)
        return intersect(allowed, known[key])

    refusing = 0 if operators else None
    while refusing is not None:
        allowed = bound_by(refusing)
        if not allowed:
            return GainChoice(None, [], f"no K_A from {band[0]:g} to {band[1]:g} keeps a "
                              f"growth of -{sigma_min:g} 1/s for operator {refusing} of "
                              f"{len(operators)} the estimate allows")
        gain = nearest(allowed, request)
        refusing = next((number for number, operator in enumerate(operators)
                         if number not in bounded
                         and not admits(device, operator, gain, sigma_min, known)), None)
    gain = nearest(allowed, request)
    reason = "" if gain == request else (
        f"K_A {request:g} requested; {gain:.4g} is the nearest that keeps a growth of "
        f"-{sigma_min:g} 1/s for all {len(operators)} operators the estimate allows")
    return GainChoice(gain, allowed, reason)
