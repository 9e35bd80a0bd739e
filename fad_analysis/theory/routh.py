"""The Routh array of a real polynomial and the Routh-Hurwitz verdict (eqs. 15-23)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RouthResult", "routh_array", "routh"]


@dataclass(frozen=True)
class RouthResult:
    coefficients: list[float]  # highest power first
    first_column: list[float]
    stable: bool  # all roots in the open left half-plane


def routh_array(coefficients) -> np.ndarray:
    """Rows of the Routh array, one per power of s from n down to 0."""
    c = np.trim_zeros(np.asarray(coefficients, dtype=float), "f")
    n = c.size - 1
    width = n // 2 + 1
    rows = np.zeros((n + 1, width + 1))
    rows[0, :c[0::2].size] = c[0::2]
    rows[1, :c[1::2].size] = c[1::2]
    with np.errstate(all="ignore"):  # an overflow leaves a non-finite entry: "not stable"
        for i in range(2, n + 1):
            pivot = rows[i - 1, 0]
            if pivot == 0.0 or not np.isfinite(pivot):
                break  # a zero pivot: the polynomial is not Hurwitz; leave the rest zero
            rows[i, :-1] = (pivot * rows[i - 2, 1:] - rows[i - 2, 0] * rows[i - 1, 1:]) / pivot
    return rows[:, :width]


def routh(coefficients) -> RouthResult:
    """Stable iff every first-column entry is nonzero and of the leading coefficient's sign."""
    c = np.trim_zeros(np.asarray(coefficients, dtype=float), "f")
    column = routh_array(c)[:, 0]
    stable = bool(np.all(np.isfinite(column)) and np.all(np.sign(column) == np.sign(c[0]))
                  and np.all(column != 0.0))
    return RouthResult([float(x) for x in c], [float(x) for x in column], stable)
