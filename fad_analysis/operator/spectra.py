"""From a recorded perturbation run to the spectra at the multisine's lines, with their noise.

The window starts one period after the perturbation does (its transient) and holds whole
periods, so that each line falls in one DFT bin with no leakage. The noise at a line (the
2 x 2 covariance of F_e and theta_h there, closed-loop noise included) is estimated from
the nearest bins the multisine leaves empty, `NEIGHBOURS` of them: the record's own noise,
with no model of it. That needs at least two periods in the window.

A short window of a changing operator also holds the drift of the force and position the
arm holds at (a stiffening arm pushes harder): its leakage into every bin buried the lines
(median SNR 1 within 0.5 s of a co-contraction's start, 2 s windows). With `drift` D a
polynomial of degree D in time is fitted jointly with the lines, by least squares, and
taken away: the lines' own content is left as it was, a drift of that degree is removed
exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from fad_core.perturbation import multisine_for
from fad_core.tick import period_ns

__all__ = ["LineSpectra", "NotIdentifiable", "line_spectra", "without_drift", "NEIGHBOURS"]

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


def without_drift(t: np.ndarray, x: np.ndarray, frequencies: np.ndarray, degree: int
                  ) -> np.ndarray:
    """`x` less the polynomial of `degree` in `t` fitted jointly with sines and cosines at
    `frequencies` (Hz): the drift alone is taken away."""
    tau = (t - t[0]) / max(float(t[-1] - t[0]), 1e-12) * 2.0 - 1.0  # [-1, 1]: conditioned
    drift = np.polynomial.legendre.legvander(tau, degree)
    phase = 2.0 * np.pi * np.outer(t - t[0], frequencies)
    design = np.hstack([drift, np.cos(phase), np.sin(phase)])
    coefficients, *_ = np.linalg.lstsq(design, x, rcond=None)
    return x - drift @ coefficients[:degree + 1]


def line_spectra(p: Mapping[str, float], t: np.ndarray, force: np.ndarray, y_e: np.ndarray,
                 drift: int | None = None) -> LineSpectra:
    """The spectra of a run with parameters `p`: samples at times `t` (s, one per tick) of
    the force sensor (N) and the carriage position (m); `drift`: the degree of the
    polynomial drift taken away first (None: none). NotIdentifiable when there is no
    perturbation or too little of it."""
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
    if drift is not None:
        force, theta = (without_drift(t[span], x, excitation.frequencies, drift)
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
                       (float(t[span][0]), float(t[span][-1] + h)), h, int(p["pipeline"]))
