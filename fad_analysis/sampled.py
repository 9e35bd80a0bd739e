"""Sampled-data stability of the node graph: the exact discrete-time loop it runs.

The per-tick scheme (README, "Per-tick data flow"), for tick k -> k+1 with h = 1 / rate:
  * the plant publishes y_e, y_e' and F_e = E (y_h - y_e) at t_k;
  * the human holds F_e_k, reads th(t - d1), th'(t - d2) from its delay queues at both ends
    of the tick (linear interpolation between ticks, never newer than its newest sample),
    ramps them across the tick, integrates exactly and publishes y_h at t_{k+1};
  * the controller computes F_A_k from the t_k samples (eq. 8, optionally leading F_e by
    `zoh_lead` ticks); the plant holds F_A_k, ramps y_h from t_k to t_{k+1}, integrates
    exactly.
Linear in the state z_k = [y_e, y_e', th, th', F_e_{k-1}, th_{k-1..k-L1}, th'_{k-1..k-L2}],
so z_{k+1} = Phi z_k; inputs (W, th_vd) do not affect stability. Saturation and end-stops
are left out (they are not linear).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from fad_human_model.arm import arm_dynamics
from fad_human_model.delay_queue import _WHOLE_TICK_TOLERANCE
from fad_plant_sim.plant import plant_dynamics
from fad_msgs_py.tick import HoldDiscretization, period_ns

__all__ = ["SampledResult", "transition_matrix", "sampled_stability", "growth_rate",
           "unstable_count_winding", "min_stable_rate", "max_stable_gain",
           "sampled_critical_delay"]

_DENSE_LIMIT = 2500  # beyond this many states only the winding-number verdict is computed
_WINDING_CHUNK = 1 << 16  # unit-circle samples evaluated at once
_EIG_VERDICT_LIMIT = 800  # states up to which a verdict uses eigenvalues


@dataclass(frozen=True)
class _Layout:
    taps1: int  # history length of th
    taps2: int  # history length of th'

    @property
    def size(self) -> int:
        return 5 + self.taps1 + self.taps2

    def theta(self, back: int) -> int:
        return 2 if back == 0 else 4 + back

    def omega(self, back: int) -> int:
        return 3 if back == 0 else 4 + self.taps1 + back


def _taps(delay: float, h: float) -> int:
    return int(math.ceil(delay / h - _WHOLE_TICK_TOLERANCE)) + 1


def _delay_row(lag_ticks: float, index: Callable[[int], int], n: int) -> np.ndarray:
    """Row reading a delay queue `lag_ticks` back, as `DelayQueue.read` does."""
    row = np.zeros(n)
    if lag_ticks <= 0.0:
        row[index(0)] = 1.0
        return row
    whole = round(lag_ticks)
    if abs(lag_ticks - whole) < _WHOLE_TICK_TOLERANCE:
        row[index(whole)] = 1.0
        return row
    i = math.floor(lag_ticks)
    frac = lag_ticks - i
    row[index(i)] += 1.0 - frac
    row[index(i + 1)] += frac
    return row


def _core_rows(p: Mapping[str, float], rate: float, d1: float, d2: float
               ) -> tuple[np.ndarray, _Layout]:
    """Rows of Phi for [y_e, y_e', th, th', F_e_prev]; the rest of z only shifts."""
    h = period_ns(rate) * 1e-9
    layout = _Layout(_taps(d1, h), _taps(d2, h))
    n = layout.size
    z = np.eye(5, n)
    y_e, v_e, theta, omega, force_prev = z
    force = p["E"] * (p["la"] * theta - y_e)

    arm = HoldDiscretization.of(*arm_dynamics(p), h)
    start = [_delay_row(d1 / h, layout.theta, n), _delay_row(d2 / h, layout.omega, n),
             np.zeros(n), force]
    end = [_delay_row(d1 / h - 1.0, layout.theta, n), _delay_row(d2 / h - 1.0, layout.omega, n),
           np.zeros(n), force]
    arm_next = arm.Ad @ np.vstack([theta, omega]) + arm.G0 @ np.vstack(start) + \
        arm.G1 @ np.vstack(end)

    predicted = force + p["zoh_lead"] * (force - force_prev)
    motor = (p["KA"] - 1.0) * predicted - p["Kd"] * v_e - p["Kp"] * y_e
    plant = HoldDiscretization.of(*plant_dynamics(p), h)
    plant_next = plant.Ad @ np.vstack([y_e, v_e]) + \
        plant.G0 @ np.vstack([p["la"] * theta, motor]) + \
        plant.G1 @ np.vstack([p["la"] * arm_next[0], motor])
    return np.vstack([plant_next, arm_next, force]), layout


def transition_matrix(p: Mapping[str, float], rate: float, d1: float, d2: float) -> np.ndarray:
    """Phi of the graph's per-tick loop at `rate` Hz with reflex delays d1, d2 (s)."""
    core, layout = _core_rows(p, rate, d1, d2)
    n = layout.size
    phi = np.zeros((n, n))
    phi[:5] = core
    for taps, index in ((layout.taps1, layout.theta), (layout.taps2, layout.omega)):
        for back in range(taps, 0, -1):
            phi[index(back), index(back - 1)] = 1.0
    return phi


def unstable_count_winding(p: Mapping[str, float], rate: float, d1: float, d2: float) -> int:
    """Eigenvalues of Phi outside the unit circle, by the argument principle; no eig needed.

    The history entries of an eigenvector are powers of 1 / lambda times th and th', so
    det(lambda I - Phi) = lambda^L f(lambda) with f = det(lambda I_5 - M(lambda)), M the
    5 x 5 core with each history column folded in as lambda^-back. The number of
    eigenvalues outside the unit circle is 5 minus the winding number of f around 0 on
    |lambda| = 1. Cost grows with the history length L, not L^3: it serves any rate.
    """
    core, layout = _core_rows(p, rate, d1, d2)
    history = layout.taps1 + layout.taps2
    samples = max(4096, 16 * history)
    used = set(np.flatnonzero(np.any(core != 0.0, axis=0)).tolist())  # the queue taps read
    taps = [(column, back, core[:, index(back)])
            for taps_, index, column in ((layout.taps1, layout.theta, 2),
                                         (layout.taps2, layout.omega, 3))
            for back in range(1, taps_ + 1) if index(back) in used]
    # lambda_k^-back = exp(-2 pi i k back / samples), looked up by the exact integer phase
    # (k back mod samples): a complex power per sample cost 70 % of the time at 720 kHz
    unit = np.exp(2j * np.pi * np.arange(samples) / samples)
    turned, previous = 0.0, None  # total change of arg f, summed increment by increment
    for start in range(0, samples + 1, _WINDING_CHUNK):  # chunks bound the memory
        k = np.arange(start, min(start + _WINDING_CHUNK, samples + 1))
        lam = unit[k % samples]
        folded = np.broadcast_to(core[:, :5].astype(complex), (k.size, 5, 5)).copy()
        for column, back, weights in taps:
            folded[:, :, column] += weights[None, :] * unit[(-k * back) % samples][:, None]
        f = np.linalg.det(lam[:, None, None] * np.eye(5)[None] - folded)
        chain = f if previous is None else np.concatenate([[previous], f])
        turned += float(np.sum(np.angle(chain[1:] / chain[:-1])))
        previous = f[-1]
    winding = int(round(turned / (2 * np.pi)))
    return 5 - winding


@dataclass(frozen=True)
class SampledResult:
    rate: float
    spectral_radius: float | None
    growth_rate: float | None  # rate * ln(spectral radius), 1/s; comparable to Re s
    dominant_frequency_hz: float | None
    stable: bool
    states: int


def sampled_stability(p: Mapping[str, float], rate: float, d1: float, d2: float
                      ) -> SampledResult:
    """Verdict, spectral radius and dominant mode of the graph's loop at `rate` Hz."""
    h = period_ns(rate) * 1e-9
    n = 5 + _taps(d1, h) + _taps(d2, h)
    if n > _DENSE_LIMIT:
        stable = unstable_count_winding(p, rate, d1, d2) == 0
        return SampledResult(rate, None, None, None, stable, n)
    phi = transition_matrix(p, rate, d1, d2)
    eig = np.linalg.eigvals(phi)
    top = eig[np.argmax(np.abs(eig))]
    radius = float(np.abs(top))
    return SampledResult(rate, radius, math.log(radius) / h, abs(np.angle(top)) / (2 * np.pi * h),
                         radius < 1.0, n)


def growth_rate(p: Mapping[str, float], rate: float, d1: float, d2: float) -> float:
    """rate * ln(spectral radius) (1/s): the sampled loop's counterpart of Re s."""
    return sampled_stability(p, rate, d1, d2).growth_rate


def _stable(p: Mapping[str, float], rate: float, d1: float, d2: float) -> bool:
    """The verdict alone: eigenvalues for short queues (exact even next to the unit circle),
    the winding count, far cheaper, for long ones."""
    h = period_ns(rate) * 1e-9
    if 5 + _taps(d1, h) + _taps(d2, h) <= _EIG_VERDICT_LIMIT:
        return bool(np.max(np.abs(np.linalg.eigvals(transition_matrix(p, rate, d1, d2)))) < 1.0)
    return unstable_count_winding(p, rate, d1, d2) == 0


def min_stable_rate(p: Mapping[str, float], d1: float, d2: float, lowest: float = 50.0,
                    highest: float = 20000.0, tolerance: float = 0.01) -> float | None:
    """Lowest rate (Hz) at which the loop is stable, and stays so at 2x, 4x, 8x and 16x it.

    Scans a geometric grid upwards (cheap rates first), confirms the first stable rate at
    multiples of it, then bisects the transition below it. None when no rate up to
    `highest` qualifies, and at once when the continuous loop is unstable: the sampled loop
    tends to it as the rate grows, so no rate can help.
    """
    from fad_analysis.spectrum import rightmost_roots
    if not rightmost_roots(p, d1, d2).stable:
        return None
    grid = np.geomspace(lowest, highest, int(np.ceil(np.log(highest / lowest) / np.log(1.25))) + 1)
    bad = None
    for rate in grid:
        if not _stable(p, rate, d1, d2):
            bad = rate
            continue
        checks = [r for r in rate * 2.0 ** np.arange(1, 5) if r <= highest]
        if all(_stable(p, r, d1, d2) for r in checks):
            break
        bad = rate
    else:
        return None
    good = rate
    if bad is None:
        return float(good)
    while good / bad > 1.0 + tolerance:
        mid = math.sqrt(good * bad)
        if _stable(p, mid, d1, d2):
            good = mid
        else:
            bad = mid
    return float(good)


def max_stable_gain(p: Mapping[str, float], rate: float, d1: float, d2: float,
                    highest: float = 1e6, tolerance: float = 0.001) -> float | None:
    """Largest K_A such that every K_A in [1, K_A] gives a stable sampled loop."""
    def stable(gain):
        return _stable({**p, "KA": gain}, rate, d1, d2)
    if not stable(1.0):
        return None
    good, bad = 1.0, None
    gain = 2.0
    while gain <= highest:
        if not stable(gain):
            bad = gain
            break
        good, gain = gain, gain * 2.0
    if bad is None:
        return float(good)
    while bad / good > 1.0 + tolerance:
        mid = math.sqrt(good * bad)
        if stable(mid):
            good = mid
        else:
            bad = mid
    return float(good)


def sampled_critical_delay(p: Mapping[str, float], rate: float, max_delay: float = 0.5,
                           step: float | None = None) -> float | None:
    """Smallest equal delay d at which the sampled loop is unstable (scan, then bisect)."""
    h = period_ns(rate) * 1e-9
    step = step or max(h, 0.002)
    if not _stable(p, rate, 0.0, 0.0):
        return 0.0
    good = 0.0
    d = step
    while d <= max_delay:
        if not _stable(p, rate, d, d):
            bad = d
            while bad - good > 1e-6:
                mid = 0.5 * (good + bad)
                if _stable(p, rate, mid, mid):
                    good = mid
                else:
                    bad = mid
            return float(bad)
        good, d = d, d + step
    return None
