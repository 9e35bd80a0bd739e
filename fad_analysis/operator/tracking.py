"""Tracking the operator while the graph runs: `fad-analysis identify` over a sliding window.

The window is the newest whole periods of the multisine (at most `track_window` seconds,
at least two periods: the noise estimate needs them) that lie past the perturbation's first
period (its transient). Over whole periods a periodic excitation's lines are exact wherever
the window starts, so the same identification as a whole record applies unchanged. What an
update says depends only on the samples of its window, never on when a worker got to it:
two lockstep runs give the same updates.

An operator who changed inside the window is not one arm: the residual test then usually
says "not identifiable", and the update says the window cannot tell.
"""

from __future__ import annotations

import json
from collections import deque
from typing import Any, Mapping

import numpy as np

from fad_analysis.operator.report import identification
from fad_core.perturbation import multisine_for
from fad_core.tick import period_ns
from fad_core.update_ticks import update_due, update_every

__all__ = ["window_ticks", "track", "update_every", "update_due", "status_of",
           "TrackingFeed"]


def window_ticks(p: Mapping[str, Any], newest: int) -> tuple[int, int] | None:
    """[first, end) ticks of the window that ends with tick `newest`; None while the
    perturbation has not yet given two whole periods past its transient."""
    excitation = multisine_for(p)
    if excitation is None:
        return None
    h = period_ns(p["rate"]) * 1e-9
    per_period = int(round(excitation.period / h))
    settled = int(np.ceil((excitation.start + excitation.period) / h - 1e-9))
    end = newest + 1
    periods = min(int(p["track_window"] / excitation.period + 1e-9), (end - settled) // per_period)
    if periods < 2:
        return None
    return end - periods * per_period, end


def track(p: Mapping[str, Any], t: np.ndarray, force: np.ndarray, y_e: np.ndarray,
          KA: float | None = None) -> dict[str, Any]:
    """The update for samples `t` (s), `force` (N), `y_e` (m) whose last is the newest
    tick: `identify`'s JSON contract for the window, with the window itself
    (`window_s`), for the gain `KA` in force (default p's)."""
    newest = int(round(t[-1] / (period_ns(p["rate"]) * 1e-9)))
    ticks = window_ticks(p, newest)
    if ticks is None:
        reason = ("no perturbation (perturb_rms = 0): tracking needs one" if
                  multisine_for(p) is None else "not yet two whole periods of the "
                  "perturbation past its first")
        return {"identifiable": False, "reason": f"cannot tell: {reason}", "window_s": None}
    take = slice(t.size - (ticks[1] - ticks[0]), t.size)
    doc = identification(p, t[take], force[take], y_e[take], KA=KA).doc
    return {**doc, "window_s": [float(t[take][0]), float(t[-1])]}


def status_of(doc: Mapping[str, Any]) -> tuple[str, str, dict[str, str]]:
    """(level OK/WARN/ERROR, one line, key values) of an update for /diagnostics: WARN
    where the window cannot tell, ERROR where the operator as identified makes the loop
    grow at the gain in force."""
    values = {"identifiable": str(doc["identifiable"]).lower(),
              "window_s": json.dumps(doc.get("window_s"))}
    if not doc["identifiable"]:
        return "WARN", doc["reason"], values
    margins = doc["margins"]
    growth, interval = margins["sampled_growth_rate"], margins["ci95"]["sampled_growth_rate"]
    for name, value in doc["estimate"].items():
        values[name] = "not determined" if value is None else f"{value:.6g}"
        values[f"{name}_ci95"] = json.dumps(doc["ci95"][name])
    values.update(confounded=json.dumps(doc["fit"].get("confounded", [])),
                  p_value=f"{doc['fit']['p_value']:.3g}",
                  sampled_growth_rate=f"{growth:+.4f}",
                  sampled_growth_rate_ci95=json.dumps(interval),
                  stable_probability=f"{margins['stable_probability']:.3f}")
    values.update(largest_stable_KA=json.dumps(margins["max_stable_KA"]["sampled"]),
                  stable_KA_bands=json.dumps(margins["stable_KA_bands"]),
                  ray_margin=json.dumps(margins["ray_margin"]),
                  ray_margin_ci95=json.dumps(margins["ci95"]["ray_margin"]),
                  d_c=json.dumps(margins["d_c"]), d_c_ci95=json.dumps(margins["ci95"]["d_c"]))
    level = "OK" if interval and interval[1] < 0 else "ERROR" if growth > 0 else "WARN"
    window = doc["window_s"]
    line = (f"operator over {window[0]:.1f}-{window[1]:.1f} s: sampled growth {growth:+.3f} "
            f"1/s (95 % {interval}) at K_A {margins['KA']:g}")
    return level, line, values


class TrackingFeed:
    """The samples the next update needs, kept as they arrive (serialized, decoded by the
    worker): the force sensor's and the carriage's, by tick. `add` says which update is due
    once both topics have passed its tick, so an update always has its whole window."""

    SLACK = 5.0  # s of samples kept beyond the window: one topic may lead the other

    def __init__(self, p: Mapping[str, Any], force_topic: str, state_topic: str):
        self.p = p
        self.h_ns = period_ns(p["rate"])
        keep = int((p["track_window"] + self.SLACK) * 1e9 / self.h_ns)
        self.blobs = {force_topic: deque(maxlen=keep), state_topic: deque(maxlen=keep)}
        self.newest = {force_topic: -1, state_topic: -1}
        self.origin: int | None = None  # the first stamp: tick 0 (realtime: wall clock)
        self.every = update_every(p)
        self.next_update = self.every  # the tick of the next update (`update_due`'s)

    def add(self, topic: str, stamp: int, blob: bytes) -> int | None:
        """Keep one sample; the tick of an update now due (None: none)."""
        if self.origin is None:
            self.origin = stamp
        self.blobs[topic].append(blob)
        self.newest[topic] = max(self.newest[topic], (stamp - self.origin) // self.h_ns)
        if self.every <= 0 or min(self.newest.values()) < self.next_update:
            return None
        tick, self.next_update = self.next_update, self.next_update + self.every
        return tick

    def stamp_of(self, tick: int) -> int:
        """The stamp (ns) of tick `tick` of this feed."""
        return self.origin + tick * self.h_ns

    def window(self) -> dict[str, list[bytes]]:
        return {topic: list(blobs) for topic, blobs in self.blobs.items()}
