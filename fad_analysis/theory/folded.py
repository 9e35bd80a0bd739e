"""The folded characteristic function of the sampled loop: its definition, and a cheaper
form for a grid of points.

f(lambda) = det(lambda I_c - M(lambda)), M the c x c core of the transition matrix with
each history entry it reads folded into its column as lambda^-back, so that
det(lambda I - Phi) = lambda^history f(lambda) (`sampled`'s winding count, `gain_bands`,
`dominant_root`). `folded_determinant` is the definition, one determinant per lambda.

A determinant is linear in each column, and only the columns that read the history (two,
with four to six taps) depend on lambda^-1: each is either its own (lambda e_j minus the
core's column) or one of its taps (minus the tap's weights, times lambda^-back). Summed
over those choices,

    f(lambda) = sum_s lambda^-s P_s(lambda),

one polynomial P_s of degree <= c for each total shift s (eight to twelve terms), its
coefficients in powers of (lambda - 1) from c + 1 determinants on a circle about 1 (exact
interpolation). `FoldedCharacteristic` evaluates that sum: a few vector operations for a
whole grid instead of a determinant per point. Near lambda = 1 the terms cancel (the core
is I + O(h), and lambda^-s is about 1 for every s): there the sum loses digits (1e-4
relative at 5 kHz, where the determinant keeps 1e-14), so each point's rounding is bounded
from the terms' sizes and every point whose bound exceeds RELATIVE_ERROR of its value is
computed again as the determinant (tests: 2e-10 of the determinant at every point).
"""

from __future__ import annotations

import itertools
from typing import Callable

import numpy as np

__all__ = ["folded_determinant", "FoldedCharacteristic", "RELATIVE_ERROR"]

Taps = list[tuple[int, int, np.ndarray]]  # (core column, ticks back, weights) each
RELATIVE_ERROR = 1e-10  # the sum's rounding bound allowed at a point, relative to |f| there
_ROUNDING = np.finfo(float).eps


def folded_determinant(core: np.ndarray, columns: int, taps: Taps, lam: np.ndarray,
                       inverse_power: Callable[[int], np.ndarray]) -> np.ndarray:
    """f at each lambda by its definition: the c x c determinant, each tap folded into its
    column as lambda^-back (`inverse_power(back)`, one value per lambda). Its rounding is
    the determinant's even next to a root (Newton's method needs that: `dominant_root`)."""
    folded = np.broadcast_to(core[:, :columns].astype(complex),
                             (lam.size, columns, columns)).copy()
    for column, back, weights in taps:
        folded[:, :, column] += weights[None, :] * inverse_power(back)[:, None]
    return np.linalg.det(lam[:, None, None] * np.eye(columns)[None] - folded)


class FoldedCharacteristic:
    """f of the loop whose core rows are `core` (c = `columns` state columns, then the
    history), reading the history as `taps` (`sampled._history_taps`)."""

    def __init__(self, core: np.ndarray, columns: int, taps: Taps):
        c = columns
        self.core, self.columns, self.taps = core, columns, taps
        base = core[:, :c].astype(float)
        by_column: dict[int, list[tuple[int, np.ndarray]]] = {}
        for column, back, weights in taps:
            by_column.setdefault(column, []).append((back, np.asarray(weights, float)))
        read = sorted(by_column)
        choices = list(itertools.product(*[[None, *by_column[j]] for j in read]))
        unit = np.exp(2j * np.pi * np.arange(c + 1) / (c + 1))
        # per choice and node 1 + z_k: lambda I - base, each read column as chosen
        matrices = (1.0 + unit)[None, :, None, None] * np.eye(c) - base
        matrices = np.broadcast_to(matrices, (len(choices), c + 1, c, c)).copy()
        shifts = np.zeros(len(choices), dtype=np.int64)
        for index, choice in enumerate(choices):
            for column, chosen in zip(read, choice):
                if chosen is not None:
                    back, weights = chosen
                    matrices[index, :, :, column] = -weights
                    shifts[index] += back
        values = np.linalg.det(matrices)
        # P(1 + z_k) = sum_j a_j z_k^j, z_k the (c + 1)-th roots of unity: a = fft / (c + 1)
        coefficients = (np.fft.fft(values, axis=1) / (c + 1)).real
        self.shifts = np.unique(shifts)
        #: (c + 1) x shifts: each shift's polynomial in (lambda - 1), ascending powers
        self.polynomials = np.array([coefficients[shifts == s].sum(axis=0)
                                     for s in self.shifts]).T
        # each shift's coefficients are exact to rounding of its largest value at the nodes
        self._sizes = np.array([np.abs(values[shifts == s]).max(axis=1).sum()
                                for s in self.shifts])
        self.recomputed = 0  # points computed again as the determinant, for the record

    def __call__(self, lam: np.ndarray, inverse_powers: Callable[[np.ndarray], np.ndarray],
                 inverse_sizes: Callable[[np.ndarray], np.ndarray] | None = None
                 ) -> np.ndarray:
        """f at each lambda (1-d); `inverse_powers(shifts)` gives lambda^-shift for each
        of the integer `shifts` (rows) and each lambda (columns), the caller's way: exact
        phases on a grid, powers for a single point. `inverse_sizes(shifts)`: their
        magnitudes (rows; one column where every lambda has the same), else taken from
        the powers."""
        lam = np.asarray(lam, dtype=complex)
        offset = lam - 1.0
        offsets = np.empty((lam.size, self.columns + 1), dtype=complex)
        offsets[:, 0] = 1.0
        for power in range(1, self.columns + 1):  # column by column: np.vander is slower
            offsets[:, power] = offsets[:, power - 1] * offset
        inverse = inverse_powers(self.shifts)
        f = np.einsum("ms,sm->m", offsets @ self.polynomials, inverse)
        # rounding: each shift's coefficients to its size at the nodes, over the sum's
        # terms. Over the tests' loops (250 Hz to 20 kHz) (c + 1) times that held the error
        # to a third of the bound, once that did not: twice (c + 1), a few % recomputed
        sizes = np.abs(inverse) if inverse_sizes is None else inverse_sizes(self.shifts)
        distance, terms = np.abs(offset), np.ones(lam.size)
        for _ in range(self.columns):  # sum of |lambda - 1|^j, j = 0..c, by Horner
            terms = terms * distance + 1.0
        bound = 2.0 * (self.columns + 1) * _ROUNDING * terms * (self._sizes @ sizes)
        coarse = np.flatnonzero(~(bound <= RELATIVE_ERROR * np.abs(f)))
        if coarse.size:
            self.recomputed += coarse.size
            points = lam[coarse]
            f[coarse] = folded_determinant(self.core, self.columns, self.taps, points,
                                           lambda back: points ** -back)
        return f
