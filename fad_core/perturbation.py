"""The identification experiment's perturbation: a multisine force on the carriage.

    P(t) = sum_i A sin(2 pi f_i (t - t0) + phi_i)   for t >= t0 = `perturb_start`, else 0

Its lines f_i are log-spaced from `perturb_low_hz` to `perturb_high_hz` and snapped to
multiples of 1 / `perturb_period`, so that every whole period after the first holds each
line in one DFT bin, with no leakage; all lines have the same amplitude A, chosen so that
P has the rms `perturb_rms`; the phases are random, drawn from `perturb_seed`. The plant's
drive adds P to the motor force, held over each tick as the motor force is. Pure: the
plant node, the per-tick scheme and `fad-analysis identify` all evaluate this one signal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

__all__ = ["Multisine", "multisine_for", "excited_lines"]


def excited_lines(low_hz: float, high_hz: float, count: int, period: float) -> np.ndarray:
    """Harmonic numbers (of 1 / `period`) of `count` log-spaced lines in [low, high] Hz,
    distinct and increasing (fewer than `count` where the grid is too coarse)."""
    low = max(1, int(np.ceil(low_hz * period - 1e-9)))
    high = max(low, int(np.floor(high_hz * period + 1e-9)))
    wanted = np.geomspace(low, high, count) if count > 1 else np.array([low])
    return np.unique(np.clip(np.round(wanted).astype(int), low, high))


@dataclass(frozen=True)
class Multisine:
    harmonics: np.ndarray  # line i is at harmonics[i] / period Hz
    amplitude: float  # N, of each line
    phases: np.ndarray  # rad
    start: float  # s
    period: float  # s

    def __post_init__(self):
        # rad/s of each line, computed once: the plant evaluates P at every tick
        object.__setattr__(self, "_omega", 2.0 * np.pi * self.frequencies)

    @property
    def frequencies(self) -> np.ndarray:
        return self.harmonics / self.period

    def __call__(self, t: float) -> float:
        """P (N) at time `t` (s)."""
        if t < self.start:
            return 0.0
        return float(self.amplitude * np.sin(self._omega * (t - self.start) + self.phases).sum())

    def at(self, t: np.ndarray) -> np.ndarray:
        """P at every time of `t` (s), as `__call__` gives it one by one."""
        return np.array([self(float(x)) for x in np.asarray(t, dtype=float)])


def multisine_for(p: Mapping[str, float]) -> Multisine | None:
    """The perturbation the parameters describe; None when `perturb_rms` is 0."""
    if not p["perturb_rms"]:
        return None
    harmonics = excited_lines(p["perturb_low_hz"], p["perturb_high_hz"], int(p["perturb_lines"]),
                              p["perturb_period"])
    amplitude = p["perturb_rms"] * np.sqrt(2.0 / harmonics.size)  # rms of a sine: A / sqrt 2
    phases = np.random.default_rng(int(p["perturb_seed"])).uniform(0, 2 * np.pi, harmonics.size)
    return Multisine(harmonics, float(amplitude), phases, p["perturb_start"], p["perturb_period"])
