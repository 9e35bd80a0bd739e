"""The K_A governor's choice: the gain nearest the request that keeps a growth margin for
every operator an estimate allows (issue 28).

For each operator in the estimate's region (its centre and the corners of its 95 %
intervals, say) the gains whose sampled loop grows at most -sigma_min form bands
(`gain_bands` on the circle exp(-sigma_min h)); the gains that serve all of them are the
bands' intersection, clipped to the device's [KA_min, KA_max]. Of those the governor
takes the one nearest the request (by ratio: K_A multiplies the force). None when no gain
keeps the margin for all: the device must then go to its safe state, and the reason says
which operator left no gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

from fad_analysis.theory.gain_bands import gain_bands

__all__ = ["Bands", "intersect", "nearest", "off_request", "GainChoice", "choose_gain"]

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


def choose_gain(device: Mapping[str, float], operators: Sequence[Mapping[str, float]],
                request: float, band: tuple[float, float], sigma_min: float,
                known: dict | None = None) -> GainChoice:
    """The governed K_A for the device `device` (rate, controller) with each of
    `operators` (mappings of J, B, K, Gp, Gv, d1, d2) at the handles. `known`: the bands
    of operators already judged (for this device, band and sigma_min), added to."""
    allowed: Bands = [band]
    known = {} if known is None else known
    for number, operator in enumerate(operators):
        key = tuple(sorted(operator.items()))
        if key not in known:
            q = {**device, **operator}
            known[key] = gain_bands(q, q["rate"], q["d1"], q["d2"], lowest=band[0],
                                    highest=band[1], growth_at_most=-sigma_min)
        allowed = intersect(allowed, known[key])
        if not allowed:
            return GainChoice(None, [], f"no K_A from {band[0]:g} to {band[1]:g} keeps a "
                              f"growth of -{sigma_min:g} 1/s for operator {number} of "
                              f"{len(operators)} the estimate allows")
    gain = nearest(allowed, request)
    reason = "" if gain == request else (
        f"K_A {request:g} requested; {gain:.4g} is the nearest that keeps a growth of "
        f"-{sigma_min:g} 1/s for all {len(operators)} operators the estimate allows")
    return GainChoice(gain, allowed, reason)
