"""From a recorded perturbation run to the spectra at the multisine's lines, with their noise.

The window starts one period after the perturbation does (its transient) and holds whole
periods, so that each line falls in one DFT bin with no leakage. The noise at a line (the
2 x 2 covariance of F_e and theta_h there, closed-loop noise included) is estimated from
the nearest bins the multisine leaves empty, `NEIGHBOURS` of them: the record's own noise,
with no model of it. That needs at least two periods in the window.

With `drift` D (the governor's short windows) a polynomial drift of degree D and, where one
stands out of the noise, the loop's own free mode are fitted jointly with the lines and
taken away first (`window_trend`): the lines' own content is left as it was.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from fad_analysis.operator.window_trend import dominant_mode, without_trend
from fad_core.perturbation import multisine_for
from fad_core.tick import period_ns

__all__ = ["LineSpectra", "NotIdentifiable", "line_spectra", "NEIGHBOURS"]

NEIGHBOURS = 8  # empty bins per line for its noise estimate


class NotIdentifiable(ValueError):
    """The record cannot tell the operator's parameters; the message says why."""


@dataclass(frozen=True)
class LineSpectra:
    frequencies: np.ndarray  # Hz, the excited lines
    force: np.ndarray  # DFT of F_e at the lines (complex)
    theta: np.ndarray  # DFT of theta_h at the lines
    perturbation: np.ndarray  # DFT of the perturbation at the lines
    noise: np.ndarray  # lines x 2 x 2: covariance of (F_e, theta_h) bins at each line
    periods: int  # whole periods in the window
    window: tuple[float, float]  # s
    h: float  # tick (s)
    lag_ticks: int  # the plant hears the hand this many ticks late (pipeline)
    mode: complex | None = None  # 1/s: the loop's free mode taken away (`window_trend`)

    @property
    def s(self) -> np.ndarray:
        return 2j * np.pi * self.frequencies

    def snr(self) -> np.ndarray:
        """Per line, the smaller of the force's and the angle's signal-to-noise power ratio."""
        return np.minimum(np.abs(self.force)**2 / self.noise[:, 0, 0].real,
                          np.abs(self.theta)**2 / self.noise[:, 1, 1].real)

    def coherence(self) -> np.ndarray:
        """SNR / (1 + SNR): the share of each line's power the perturbation explains."""
        snr = self.snr()
        return snr / (1.0 + snr)


def line_spectra(p: Mapping[str, float], t: np.ndarray, force: np.ndarray, y_e: np.ndarray,
                 drift: int | None = None) -> LineSpectra:
    """The spectra of a run with parameters `p`: samples at times `t` (s, one per tick) of
    the force sensor (N) and the carriage position (m); `drift`: the degree of the
    polynomial drift taken away first, with the loop's free mode (None: neither).
    NotIdentifiable when there is no perturbation or too little of it."""
    excitation = multisine_for(p)
    if excitation is None:
        raise NotIdentifiable("the run has no perturbation (perturb_rms = 0): a plain run "
                              "does not excite the arm; record the `identify` scenario")
    h = period_ns(p["rate"]) * 1e-9
    per_period = excitation.period / h
    if abs(per_period - round(per_period)) > 1e-6:
        raise NotIdentifiable(f"perturb_period {excitation.period:g} s is not a whole number "
                              f"of ticks at {p['rate']:g} Hz")
    per_period = int(round(per_period))
    t = np.asarray(t, dtype=float)
    first = int(np.searchsorted(t, excitation.start + excitation.period - 0.5 * h))
    periods = (t.size - first) // per_period
    if periods < 2:
        have = max(0.0, float(t[-1] - excitation.start)) if t.size else 0.0
        raise NotIdentifiable(
            f"too short: {have:.1f} s of perturbation; the first period ({excitation.period:g} s)"
            " is its transient and the noise estimate needs two more")
    span = slice(first, first + periods * per_period)
    steps = np.diff(t[span])
    if np.any(np.abs(steps - h) > 0.25 * h):
        gap = int(np.argmax(np.abs(steps - h) > 0.25 * h))
        missing = int(np.sum(np.maximum(np.round(steps / h) - 1, 0)))
        raise NotIdentifiable(
            f"the record has gaps: {missing} ticks missing between {t[span][0]:.3f} and "
            f"{t[span][-1]:.3f} s, the first after {t[span][gap]:.3f} s; the fit needs every "
            "tick (a lockstep run, or a realtime one that kept its rate)")
    theta = (y_e[span] + force[span] / p["E"]) / p["la"]
    force = force[span]
    mode = None
    if drift is not None:
        mode = dominant_mode(t[span], np.column_stack([force, theta]),
                             excitation.frequencies, drift)
        force, theta = (without_trend(t[span], x, excitation.frequencies, drift, mode)
                        for x in (force, theta))
    spectra = [np.fft.rfft(x - np.mean(x)) for x in (force, theta,
                                                      excitation.at(t[span]))]
    lines = excitation.harmonics * periods
    if lines[-1] >= spectra[0].size - 1:
        raise NotIdentifiable("the multisine reaches the Nyquist frequency of the record")
    excited = np.zeros(spectra[0].size, dtype=bool)
    excited[lines] = True
    excited[0] = True  # the mean: not noise
    empty = np.nonzero(~excited)[0]
    noise = np.empty((lines.size, 2, 2), dtype=complex)
    for i, line in enumerate(lines):
        nearest = empty[np.argsort(np.abs(empty - line), kind="stable")[:NEIGHBOURS]]
        u = np.stack([spectra[0][nearest], spectra[1][nearest]])  # 2 x NEIGHBOURS
        noise[i] = u @ u.conj().T / nearest.size
    return LineSpectra(excitation.frequencies, spectra[0][lines], spectra[1][lines],
                       spectra[2][lines], noise, int(periods),
                       (float(t[span][0]), float(t[span][-1] + h)), h, int(p["pipeline"]),
                       mode)
