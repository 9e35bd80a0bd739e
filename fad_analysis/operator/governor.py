"""Governing K_A for the operator at the handles, as the live tracker identifies them.

The governor keeps the gain nearest the user's request KA, within the device's band
[KA_min, KA_max], whose sampled growth rate is <= -sigma_min for every operator the
estimate's 95 % region holds: the fitted arm, every parameter set the record cannot reject
(`ArmFit.plausible`), and the two first-order extremes of the growth at the gain in
question (the fitted arm moved by 1.96 sigma of the growth along its gradient, in the fit's
covariance) where the record cannot reject them.
`fad_analysis.theory.governor.choose_gain` intersects those operators' exact bands and
takes the gain nearest the request. That gain is then checked against the growth's whole
95 % interval there (`growth_interval`); where the check fails, the gain's own extremes
join the region and the bands are intersected again, and after CHECKS rounds gains 5 %
apart are tried away from the request through the admissible bands.

Moving away from the request is done at once; moving back toward it only after the
estimates have allowed it for `governor_hold` s. A window that holds the governor's own
move of the gain is not used (the loop changed inside it). A window that cannot tell
keeps the gain in force for `governor_patience` s after the last estimate, then the
device goes to its safe state: an operator who changed leaves windows that cannot tell
(the three across an operator swap could not; those after it can, the loop's growing free
mode taken away: `window_trend`).
Before the first estimate the request stands, unverified, and the decision says so. When
no gain of the band keeps the margin for the region's operators, the decision has no
gain: the device goes to its safe state, with the reason. When gains they admit exist
but the growth's interval is too wide at every one tried, the window cannot tell (above).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from fad_analysis.operator.arm_impedance import NAMES, from_linear, to_linear
from fad_analysis.operator.fit import PHI_LOWER, PHI_UPPER, ArmFit
from fad_analysis.operator.margins import GrowthAt, growth_at, growth_interval
from fad_analysis.theory.governor import (Bands, GainChoice, admits, choose_gain,
                                          off_request)
from fad_core.update_ticks import starting_gain
from fad_msgs_py.names import GOVERNOR_REASON, KA_TARGET

__all__ = ["Decision", "Governor", "region_of"]

CHECKS = 3  # rounds of adding the picked gain's own extremes before giving up on it
GROWTH_TOLERANCE = 1e-6  # 1/s: at a band's edge an operator's growth is -sigma_min itself
SCAN_RATIO, SCAN_STEPS = 1.05, 24  # then gains 5 % apart, away from the request


def region_of(p: Mapping[str, Any], fit: ArmFit, KA: float,
              at: GrowthAt | None = None) -> list[np.ndarray]:
    """The first-order extremes of the sampled growth at `KA` over the fit's 95 % region:
    theta moved by -+1.96 sigma of the growth along its gradient (the covariance's
    metric), in the fit's linear coordinates, within its bounds, each kept only where the
    record cannot reject it (`ArmFit.allows`). Empty where the gradient cannot be had.
    `at`: the growth at KA already found (`growth_at`)."""
    gradient = (growth_at(p, fit, KA) if at is None else at).gradient
    if not np.all(np.isfinite(gradient)):
        return []
    step = fit.phi_covariance @ gradient
    sigma = math.sqrt(max(float(gradient @ step), 0.0))
    if sigma == 0.0:
        return []
    # kept within the fit's bounds: along a confounded direction the first-order step
    # reached B = -18 N m s/rad and d2 = -21 ms
    phi = to_linear(fit.theta)
    extremes = [from_linear(np.clip(phi + sign * 1.96 * step / sigma, PHI_LOWER, PHI_UPPER))
                for sign in (1.0, -1.0)]
    # where the growth is far from linear in theta the step lands where the record rejects
    # the operator outright (cost 2318 and 3810 against 44.6 allowed, for a co-contracted
    # arm at K_A 162: one of them left no gain, and a needless safe state): not in the region
    return [theta for theta in extremes if fit.allows(theta)]


class _Growths:
    """The growth at each gain a decision looks at, for one fit, each found once: its
    region's extremes and its interval rest on the same gradient. Each gain's dominant
    root starts from the last one found (Newton's method, proved dominant; the
    eigenvalues where that fails), the first from the last decision's: no eigenvalue
    problem while the operator moves little from one window to the next."""

    def __init__(self, p: Mapping[str, Any], fit: ArmFit, near: complex | None = None):
        self.p, self.fit = p, fit
        self.found: dict[float, GrowthAt] = {}
        self.near = near  # the last dominant root found

    def at(self, KA: float) -> GrowthAt:
        KA = float(KA)
        if KA not in self.found:
            self.found[KA] = growth_at(self.p, self.fit, KA, self.near)
            self.near = self.found[KA].root or self.near
        return self.found[KA]

    def region(self, KA: float) -> list[np.ndarray]:
        return region_of(self.p, self.fit, KA, self.at(KA))

    def interval(self, KA: float) -> list[float] | None:
        return growth_interval(self.p, self.fit, KA, self.at(KA))


def _named(operators: list[np.ndarray]) -> list[dict[str, float]]:
    return [dict(zip(NAMES, map(float, theta))) for theta in operators]


def _choice(p: Mapping[str, Any], operators: list[np.ndarray], request: float,
            known: dict) -> GainChoice:
    return choose_gain(p, _named(operators), request,
                       (float(p["KA_min"]), float(p["KA_max"])), p["sigma_min"], known)


def _admitted(p: Mapping[str, Any], operators: list[np.ndarray], gain: float,
              known: dict) -> bool:
    """Every operator keeps -sigma_min at `gain` (`admits`)."""
    return all(admits(p, operator, gain, p["sigma_min"], known)
               for operator in _named(operators))


@dataclass(frozen=True)
class Decision:
    """What one update decided: the gain to go to (None: no gain keeps the margin, the
    safe state), why, and what it rests on."""

    KA: float | None
    reason: str
    # the bands of the operators that bound KA, where an estimate gave them: they hold
    # every admissible gain, and may hold gains another operator refuses (`choose_gain`)
    bands: Bands | None = None
    growth_ci95: list[float] | None = None  # at KA, for the operator as identified
    verified: bool = False  # KA was checked against the estimate
    held: bool = False  # the gain in force was kept (no estimate, or waiting to relax)

    def as_values(self) -> dict[str, str]:
        """Key values for /diagnostics (`json`-able strings)."""
        return {KA_TARGET: "none" if self.KA is None else repr(float(self.KA)),  # exact
                GOVERNOR_REASON: self.reason, "verified": str(self.verified).lower(),
                "admissible_KA": json.dumps(self.bands), "growth_ci95_at_target":
                json.dumps(self.growth_ci95)}


@dataclass
class _Choice:
    """What `_robust_choice` found: the gain (None: none keeps the margin across the
    region), the bands of the operators that bound it, its growth interval, why there is
    none; and the operators and verdicts it rests on, to judge another gain by.
    `too_wide`: gains the region's operators admit exist, but the growth's first-order
    interval was too wide at every one tried: the estimate cannot tell, rather than
    telling that no gain will do."""
    gain: float | None
    bands: Bands
    interval: list[float] | None
    why: str
    operators: list[np.ndarray]
    known: dict
    too_wide: bool = False

    def admits(self, p: Mapping[str, Any], gain: float) -> bool:
        return _admitted(p, self.operators, gain, self.known)


def _robust_choice(p: Mapping[str, Any], fit: ArmFit, request: float, growths: _Growths
                   ) -> _Choice:
    """The gain for the fitted operator (`growths`: of that fit) that keeps the margin
    across the region."""
    operators = [fit.theta, *fit.plausible, *growths.region(request)]
    interval, known = None, {}
    for _ in range(CHECKS):
        choice = _choice(p, operators, request, known)
        if choice.gain is None:
            return _Choice(None, choice.allowed, None, choice.reason, operators, known)
        interval = growths.interval(choice.gain)
        if interval is not None and interval[1] <= -p["sigma_min"] + GROWTH_TOLERANCE:
            return _Choice(choice.gain, choice.allowed, interval, "", operators, known)
        operators += growths.region(choice.gain)
    # the first-order spread still reaches past -sigma_min at the nearest admissible gain:
    # step away from the request through the admissible bands until it does not
    for gain in _candidates(choice.allowed, request):
        candidate = growths.interval(gain)
        if candidate is not None and candidate[1] <= -p["sigma_min"] + GROWTH_TOLERANCE \
                and _admitted(p, operators, gain, known):
            return _Choice(gain, choice.allowed, candidate, "", operators, known)
    return _Choice(None, choice.allowed, interval, (
        f"no K_A keeps a growth of -{p['sigma_min']:g} 1/s across the estimate's 95 % "
        f"interval (at K_A {choice.gain:.4g}: {interval}; {SCAN_STEPS} gains beyond it "
        "tried)"), operators, known, too_wide=True)


def _candidates(bands: Bands, request: float) -> list[float]:
    """Gains of `bands` in steps of SCAN_RATIO, nearest the request first, SCAN_STEPS at
    most."""
    gains = []
    for low, high in bands:
        start = min(max(request, low), high)
        for direction in (SCAN_RATIO, 1.0 / SCAN_RATIO):
            gain = start * direction
            while low <= gain <= high:
                gains.append(gain)
                gain *= direction
    return sorted(gains, key=lambda g: off_request(g, request))[:SCAN_STEPS]


class Governor:
    """The governor's state across updates: the gain it last chose and how long a gain
    nearer the request has been allowed. Pure and deterministic: the same updates give
    the same decisions."""

    def __init__(self, p: Mapping[str, Any]):
        self.p = dict(p)
        # before any estimate: the request, clipped to the band, unverified (`first`)
        self.KA: float | None = starting_gain(p)
        self.verified = False
        self._relax_since: float | None = None  # run time a nearer gain was first allowed
        self._estimated_at: float | None = None  # run time of the last window that told
        self._settled_at = -math.inf  # run time our last move of the gain is complete
        self._root: complex | None = None  # the last decision's last dominant root found

    @property
    def request(self) -> float:
        return float(self.p["KA"])

    def retune(self, p: Mapping[str, Any]) -> None:
        """New parameters (a new request or band): judged at the next update."""
        self.p = dict(p)

    def first(self) -> Decision:
        """Before any estimate: the request, clipped to the band, stands unverified."""
        return Decision(self.KA, f"no estimate yet: K_A {self.KA:g} (the request) "
                        "unverified", held=True)

    def _untold(self, now: float, cannot_tell: str) -> Decision:
        """A window that cannot tell: the gain in force stands, for `governor_patience` s
        after the last window that told; then no gain (the safe state)."""
        self._relax_since = None
        since = None if self._estimated_at is None else now - self._estimated_at
        if since is not None and since > self.p["governor_patience"] + 1e-9:
            self.KA, self.verified = None, False
            return Decision(None, f"the operator is not known: no window has told for "
                            f"{since:.1f} s (governor_patience "
                            f"{self.p['governor_patience']:g} s): {cannot_tell}")
        if self.KA is None:
            return Decision(None, f"still no gain: {cannot_tell}")
        state = "verified" if self.verified else "unverified"
        return Decision(self.KA, f"holding K_A {self.KA:g} ({state}): {cannot_tell}",
                        verified=self.verified, held=True)

    def decide(self, fit: ArmFit | None, now: float, cannot_tell: str = "",
               window_start: float | None = None) -> Decision:
        """The decision of the update at run time `now` (s) from the window's fit (None:
        the window cannot tell, `cannot_tell` says why) over the window from
        `window_start` (s)."""
        if window_start is not None and window_start < self._settled_at \
                and self.KA is not None:
            # our own move of the gain changed the loop inside the window: not one loop,
            # whether or not it fits (one such fit left no gain for one of its operators);
            # no news of the operator, whose last estimate stands
            self._estimated_at = now
            return Decision(self.KA, f"holding K_A {self.KA:g}: the window holds the gain's "
                            f"own change (settled at {self._settled_at:.3f} s)"
                            + (f"; {cannot_tell}" if cannot_tell else ""),
                            verified=self.verified, held=True)
        if fit is None:
            return self._untold(now, cannot_tell)
        growths = _Growths(self.p, fit, self._root)
        choice = _robust_choice(self.p, fit, self.request, growths)
        self._root = growths.near
        gain, bands, interval = choice.gain, choice.bands, choice.interval
        if gain is None and choice.too_wide:
            # gains the estimate's operators admit, but a first-order spread too wide to
            # verify any (a window whose Fisher matrix was nearly singular: -1.36 +- 16.5
            # 1/s, its first-order extremes at 140-4 400 times the cost the record allows,
            # where the windows either side gave intervals 0.2-0.3 wide): it cannot tell
            return self._untold(now, f"the estimate cannot verify a gain: {choice.why}")
        self._estimated_at = now
        if gain is None:
            self.KA, self.verified, self._relax_since = None, False, None
            return Decision(None, choice.why, bands)
        nearer = self.KA is not None and \
            off_request(gain, self.request) < off_request(self.KA, self.request)
        current_ok = self.KA is not None and any(a <= self.KA <= b for a, b in bands) \
            and choice.admits(self.p, self.KA)
        if nearer and current_ok and self.verified:
            if self._relax_since is None:
                self._relax_since = now
            if now - self._relax_since < self.p["governor_hold"]:
                return Decision(self.KA, f"holding K_A {self.KA:g}: K_A {gain:.4g} nearer "
                                f"the request allowed for {now - self._relax_since:.1f} of "
                                f"{self.p['governor_hold']:g} s", bands,
                                growths.interval(self.KA), True, True)
        self._relax_since = None
        if self.KA is not None and gain != self.KA:
            self._settled_at = (now + self.p["governor_delay"]
                                + abs(gain - self.KA) / self.p["KA_slew"])
        self.KA, self.verified = gain, True
        limited = "" if gain == self.request else f" (request {self.request:g})"
        return Decision(gain, f"K_A {gain:.4g}{limited}: sampled growth "
                        f"{interval[0]:+.3f} to {interval[1]:+.3f} 1/s for the operator as "
                        f"identified", bands, interval, True)
