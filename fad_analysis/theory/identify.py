"""The dominant mode of a recorded signal: the matrix pencil method (Hua and Sarkar 1990).

Fits y_k = sum_i A_i z_i^k to evenly spaced samples; each z_i gives a frequency and a growth
rate ln|z_i| / h that can be set beside the predicted rightmost characteristic root.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Mode", "matrix_pencil", "dominant_mode"]


@dataclass(frozen=True)
class Mode:
    frequency_hz: float
    growth_rate: float  # 1/s; > 0 grows
    amplitude: float  # at the start of the window


MAX_PENCIL = 500  # matrix_pencil's longest pencil (samples)


def matrix_pencil(y: np.ndarray, h: float, order: int = 8) -> list[Mode]:
    """Modes of `y` sampled every `h` seconds (at most `order` poles), largest first."""
    y = np.asarray(y, dtype=float)
    n = y.size
    # n / 3 is the pencil length that best averages noise; past MAX_PENCIL the SVD's cost
    # (cubic in n) buys nothing for at most `order` modes, and a minute of 1 kHz force
    # took minutes and gigabytes (docs/recording.md)
    pencil = min(n // 3, MAX_PENCIL)
    Y = np.lib.stride_tricks.sliding_window_view(y, pencil + 1)
    u, sigma, vt = np.linalg.svd(Y, full_matrices=False)
    rank = int(min(order, np.sum(sigma > sigma[0] * 1e-9)))
    if rank == 0:
        return []
    v = vt[:rank].T
    v1, v2 = v[:-1], v[1:]
    poles = np.linalg.eigvals(np.linalg.pinv(v1) @ v2)
    with np.errstate(over="ignore", invalid="ignore"):
        vander = poles[None, :] ** np.arange(n)[:, None]
    # a fast-growing pole overflows late in a long window: fit on the samples it leaves
    rows = np.all(np.isfinite(vander), axis=1)
    try:
        amplitudes = np.linalg.lstsq(vander[rows], y[rows].astype(complex), rcond=None)[0]
    except np.linalg.LinAlgError:  # SVD did not converge: no trustworthy modes
        return []
    modes = []
    for z, a in zip(poles, amplitudes):
        if z.imag < -1e-12 or abs(z) == 0:
            continue  # each conjugate pair once
        weight = abs(a) * (2 if z.imag > 1e-12 else 1)
        modes.append(Mode(abs(np.angle(z)) / (2 * np.pi * h), float(np.log(abs(z)) / h), weight))
    return sorted(modes, key=lambda m: -m.amplitude)


def dominant_mode(y: np.ndarray, h: float, decimate: int = 4, order: int = 16,
                  min_frequency_hz: float = 0.2, significance: float = 1e-4) -> Mode | None:
    """The rightmost (fastest-growing) oscillatory mode present in `y`.

    The signal is decimated (the modes of interest are far below the tick rate) and its
    mean removed. Among the modes carrying at least `significance` of the largest
    amplitude, the one with the largest growth rate is returned: it is what the rightmost
    characteristic root predicts, even while a slower mode still dominates the amplitude.
    Modes slower than `min_frequency_hz` count as drift. Tuned for simulated (noise-free)
    data; on noisy hardware data raise `significance`.
    """
    y = np.asarray(y, dtype=float)[::decimate]
    if y.size < 30 or not np.all(np.isfinite(y)):
        return None
    y = y - y.mean()
    if not np.any(y):
        return None
    modes = [m for m in matrix_pencil(y, h * decimate, order) if m.frequency_hz >= min_frequency_hz]
    if not modes:
        return None
    largest = max(m.amplitude for m in modes)
    return max((m for m in modes if m.amplitude >= significance * largest),
               key=lambda m: m.growth_rate)
