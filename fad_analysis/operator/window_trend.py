"""What a short window holds besides the multisine's periodic response: a drift, and the
loop's own free mode. Both are fitted jointly with the lines by least squares and taken
away, so that the lines keep exactly their own content.

- The drift: a changing operator moves the force and position the arm holds at (a
  stiffening arm pushes harder); its leakage into every bin buried the lines (median SNR 1
  within 0.5 s of a co-contraction's start, 2 s windows). A Legendre polynomial of the
  given degree is removed exactly.
- The free mode: a loop that has begun to grow (after an operator swap that it cannot
  hold) rings at its dominant closed-loop pole s0 = sigma + j omega on top of the periodic
  response. Not periodic, it leaks into the empty bins the noise is read from: 2 s windows
  after such a swap could not tell. It is a solution of the same linear loop, so the force
  and the angle carry it with the one s0: s0 is found by variable projection (the lines
  and the drift solved for linearly at each trial s0) and kept only where it stands far
  out of the noise and holds a share of the lines' energy (MODE_SIGNIFICANCE,
  MODE_SHARE). What is left at the lines is the periodic response, for which the arm's
  relation F = Z(s) theta holds whether or not the loop is stable.
  Where the loop grows, s0 is its growth as the run shows it (within 0.15 1/s of the
  sampled analysis's after a swap, tests/test_window_trend.py). A stable loop's lightly
  damped resonance, rung by noise, also stands out of the noise, but it is small beside
  the lines and a noise-driven ringing's fitted growth says little about its damping
  (+0.3 to +0.7 1/s fitted for a 12.2 Hz mode whose true growth is -1.15): left in.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

__all__ = ["dominant_mode", "without_trend", "MODE_SIGNIFICANCE", "MODE_SHARE"]

# The mode must explain this many noise variances (summed over the force and the angle,
# each scaled to unit residual) before it is taken away. The best mode fitted to noise
# alone over a 2 s window explains about chi2 with 4 degrees of freedom at its best of a
# few hundred frequencies: some 25.
MODE_SIGNIFICANCE = 200.0
# ... and hold this share of the lines' energy in the force or the angle: a stable loop's
# resonance rung by noise (2.5 % of the force's, 0.1 % of the angle's after 2 s windows of
# the paper's operator at K_A 125) is left in, as without this module; a loop grown after
# an operator swap held 59 % to 21 times the angle's
MODE_SHARE = 0.1
LOWEST_MODE_HZ = 0.25  # below: the drift's
GROWTH_BOUND = 20.0  # 1/s: |sigma| of a mode tried


def _unit_time(t: np.ndarray) -> np.ndarray:
    return (t - t[0]) / max(float(t[-1] - t[0]), 1e-12) * 2.0 - 1.0  # [-1, 1]: conditioned


def _lines_and_drift(t: np.ndarray, frequencies: np.ndarray, degree: int) -> np.ndarray:
    phase = 2.0 * np.pi * np.outer(t - t[0], frequencies)
    return np.hstack([np.polynomial.legendre.legvander(_unit_time(t), degree),
                      np.cos(phase), np.sin(phase)])


def _mode_columns(t: np.ndarray, mode: complex) -> np.ndarray:
    ringing = np.exp(mode * (t - t[0]))
    return np.column_stack([ringing.real, ringing.imag])


def without_trend(t: np.ndarray, x: np.ndarray, frequencies: np.ndarray, degree: int,
                  mode: complex | None = None) -> np.ndarray:
    """`x` less its polynomial drift of `degree` in `t` and, with `mode` (1/s), the free
    ringing at that pole, all fitted jointly with sines and cosines at `frequencies` (Hz):
    the lines' content is left as it was."""
    trend = np.polynomial.legendre.legvander(_unit_time(t), degree)
    if mode is not None:
        trend = np.hstack([trend, _mode_columns(t, mode)])
    design = np.hstack([trend, _lines_and_drift(t, frequencies, degree)[:, degree + 1:]])
    coefficients, *_ = np.linalg.lstsq(design, x, rcond=None)
    return x - trend @ coefficients[:trend.shape[1]]


def dominant_mode(t: np.ndarray, signals: np.ndarray, frequencies: np.ndarray, degree: int,
                  share: float = MODE_SHARE) -> complex | None:
    """The pole s0 (1/s, upper half plane) of the free mode that `signals` (samples x
    channels, at times `t`) share beyond their lines at `frequencies` (Hz) and their drift
    of `degree`; None where no mode stands MODE_SIGNIFICANCE noise variances out and holds
    `share` of the lines' energy in some channel."""
    lines_and_drift = _lines_and_drift(t, frequencies, degree)
    basis, _ = np.linalg.qr(lines_and_drift)
    residual = signals - basis @ (basis.T @ signals)
    scale = np.sqrt(np.mean(residual**2, axis=0))
    if not np.all(scale > 0.0):
        return None
    residual = residual / scale

    def explained(x: np.ndarray) -> float:
        columns = _mode_columns(t, complex(x[0], 2.0 * np.pi * x[1]))
        columns = columns - basis @ (basis.T @ columns)  # what the lines cannot explain
        fit, *_ = np.linalg.lstsq(columns, residual, rcond=None)
        return float(np.sum((columns @ fit)**2))

    h = float(np.median(np.diff(t)))
    padded = 8 * t.size
    power = np.sum(np.abs(np.fft.rfft(residual, n=padded, axis=0))**2, axis=1)
    hz = np.fft.rfftfreq(padded, h)
    power[hz < LOWEST_MODE_HZ] = 0.0
    start = float(hz[int(np.argmax(power))])
    bounds = [(-GROWTH_BOUND, GROWTH_BOUND), (LOWEST_MODE_HZ, 0.5 / h)]
    # the first simplex a 1/s and a bin wide: Nelder-Mead's own, 5 % of each start value
    # (0.00025 where it is 0), left the growth of a ringing that decayed at -0.8 1/s at
    # -0.024, and the lines buried (median SNR 1.3)
    width = 1.0 / max(float(t[-1] - t[0]), h)
    beside = start + width if start + width <= bounds[1][1] else start - width
    simplex = np.array([[0.0, start], [1.0, start], [0.0, beside]])
    best = minimize(lambda x: -explained(x), simplex[0], method="Nelder-Mead", bounds=bounds,
                    options={"xatol": 1e-4, "fatol": 1e-6, "initial_simplex": simplex})
    leftover = (residual.size - explained(best.x)) / max(residual.size - 4, 1)
    if not explained(best.x) >= MODE_SIGNIFICANCE * leftover:
        return None
    mode = complex(best.x[0], 2.0 * np.pi * best.x[1])
    design = np.hstack([lines_and_drift, _mode_columns(t, mode)])
    coefficients, *_ = np.linalg.lstsq(design, signals, rcond=None)
    held = (np.sum((design[:, -2:] @ coefficients[-2:])**2, axis=0)
            / np.sum((design[:, degree + 1:-2] @ coefficients[degree + 1:-2])**2, axis=0))
    return mode if np.max(held) >= share else None
