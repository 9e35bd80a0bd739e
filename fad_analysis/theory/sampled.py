"""Sampled-data stability of the node graph: the exact discrete-time loop it runs.

The per-tick scheme (docs/architecture.md, "Per-tick data flow"), tick k -> k+1, h = 1/rate:
  * the plant publishes y_e, y_e' and F_e = E (y_h - y_e) at t_k;
  * the human holds F_e_k, reads th(t - d1), th'(t - d2) from its delay queues at both ends
    of the tick (linear interpolation between ticks, never newer than its newest sample),
    ramps them across the tick, integrates exactly and publishes y_h at t_{k+1};
  * the controller computes F_A_k from the t_k samples (eq. 8, optionally leading F_e by
    `zoh_lead` ticks);
  * the plant holds the motor command answering its state k - L (`pipeline` L = 0: F_A_k,
    the same tick; 1: F_A_{k-1}), ramps y_h between the hand positions answering its
    states k - L - 1 and k - L, and integrates exactly.
Linear in the state z_k = [y_e, y_e', th, th', F_e_{k-1}, (F_A_{k-1}), th_{k-1..k-L1},
th'_{k-1..k-L2}, (F_A_{k-2..k-L})], so z_{k+1} = Phi z_k; inputs (W, th_vd) do not affect
stability. Saturation and end-stops are left out (they are not linear).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Mapping

import numpy as np

from fad_analysis.theory.budget import BeyondBudget
from fad_analysis.theory.folded import FoldedCharacteristic
from fad_control.controller import augmenting_force
from fad_human_model.arm import arm_dynamics
from fad_human_model.delay_queue import WHOLE_TICK_TOLERANCE
from fad_plant_sim.plant import plant_dynamics
from fad_core.tick import HoldDiscretization, period_ns

__all__ = ["SampledResult", "transition_matrix", "sampled_stability", "growth_rate",
           "unstable_count_winding", "min_stable_rate", "describe_min_rate", "max_stable_gain",
           "sampled_critical_delay", "largest_stable", "stable_bands"]

MAX_HISTORY = 2_000_000  # past samples the winding count folds in (16 unit-circle points each)
_DENSE_LIMIT = 2500  # beyond this many states only the winding-number verdict is computed
_WINDING_CHUNK = 1 << 16  # unit-circle samples evaluated at once
_EIG_VERDICT_LIMIT = 800  # states up to which a verdict uses eigenvalues


@dataclass(frozen=True)
class _Layout:
    """Where each quantity sits in z.

    The core is [y_e, y_e', th, th', F_e_{k-1}] and, with latency L >= 1, F_A_{k-1}; each
    history chain holds one core quantity 1, 2, ... ticks back: th and th' (the reflex
    queues, and with L >= 1 the hand position the plant still ramps from), and F_A
    2 .. L ticks back (commands still in flight).
    """

    taps1: int  # history length of th
    taps2: int  # history length of th'
    latency: int  # ticks from a state to the plant applying the motor command answering it
    hand_latency: int  # ... and the hand position answering it

    @property
    def core(self) -> int:
        return 5 + (self.latency >= 1)

    @property
    def chains(self) -> tuple[tuple[int, int, int], ...]:
        """(core column, first index, length) of each history chain."""
        start = self.core
        chains = []
        for column, length in ((2, self.taps1), (3, self.taps2), (5, self.latency - 1)):
            if length > 0:
                chains.append((column, start, length))
                start += length
        return tuple(chains)

    @property
    def size(self) -> int:
        return self.core + self.taps1 + self.taps2 + max(0, self.latency - 1)

    def _index(self, column: int, back: int) -> int:
        if back == 0:
            return column
        for chain_column, start, _ in self.chains:
            if chain_column == column:
                return start + back - 1
        raise IndexError(column)

    def theta(self, back: int) -> int:
        return self._index(2, back)

    def omega(self, back: int) -> int:
        return self._index(3, back)

    def motor(self, back: int) -> int:
        """F_A_{k-back}, back >= 1."""
        return self._index(5, back - 1)


def _taps(delay: float, h: float) -> int:
    return int(math.ceil(delay / h - WHOLE_TICK_TOLERANCE)) + 1


def _layout(p: Mapping[str, float], rate: float, d1: float, d2: float,
            latency: int | None, hand_latency: int | None = None) -> _Layout:
    h = period_ns(rate) * 1e-9
    latency = int(p["pipeline"] if latency is None else latency)
    hand_latency = latency if hand_latency is None else int(hand_latency)
    if min(latency, hand_latency) < 0:
        raise ValueError(f"latencies must be >= 0 ticks (got {latency}, {hand_latency})")
    return _Layout(max(_taps(d1, h), hand_latency), _taps(d2, h), latency, hand_latency)


def _delay_row(lag_ticks: float, index: Callable[[int], int], n: int) -> np.ndarray:
    """Row reading a delay queue `lag_ticks` back, as `DelayQueue.read` does."""
    row = np.zeros(n)
    if lag_ticks <= 0.0:
        row[index(0)] = 1.0
        return row
    whole = round(lag_ticks)
    if abs(lag_ticks - whole) < WHOLE_TICK_TOLERANCE:
        row[index(whole)] = 1.0
        return row
    i = math.floor(lag_ticks)
    frac = lag_ticks - i
    row[index(i)] += 1.0 - frac
    row[index(i + 1)] += frac
    return row


def _hold(A: np.ndarray, B: np.ndarray, h: float) -> HoldDiscretization:
    """`HoldDiscretization.of`, remembered: searches over delays or gains build the loop
    hundreds of times with the same arm and plant, and the matrix exponential was half of
    each build."""
    A, B = (np.ascontiguousarray(M, dtype=float) for M in (A, B))
    return _hold_of(A.tobytes(), A.shape, B.tobytes(), B.shape, h)


@lru_cache(maxsize=64)
def _hold_of(A: bytes, a_shape, B: bytes, b_shape, h: float) -> HoldDiscretization:
    return HoldDiscretization.of(np.frombuffer(A).reshape(a_shape),
                                 np.frombuffer(B).reshape(b_shape), h)


def _core_rows(p: Mapping[str, float], rate: float, d1: float, d2: float,
               latency: int | None = None, hand_latency: int | None = None
               ) -> tuple[np.ndarray, _Layout]:
    """Rows of Phi for the core of z (`_Layout`); the history chains only shift.

    With latency L (hand latency H) the plant, stepping from t_k to t_{k+1}, applies
    F_A_{k-L} and ramps the hand from la th_{k-H} to la th_{k+1-H}: the answers to its
    states k - L and k - H. Its force sensor reads F_e_k = E (la th_{k-H} - y_e_k).
    """
    h = period_ns(rate) * 1e-9
    layout = _layout(p, rate, d1, d2, latency, hand_latency)
    L, H, n = layout.latency, layout.hand_latency, layout.size

    def unit(index: int) -> np.ndarray:  # the row reading z[index]; never all of eye(n)
        row = np.zeros(n)
        row[index] = 1.0
        return row

    y_e, v_e, theta, omega, force_prev = np.eye(5, n)
    hand = p["la"] * unit(layout.theta(H))
    force = p["E"] * (hand - y_e)

    arm = _hold(*arm_dynamics(p), h)
    start = [_delay_row(d1 / h, layout.theta, n), _delay_row(d2 / h, layout.omega, n),
             np.zeros(n), force]
    end = [_delay_row(d1 / h - 1.0, layout.theta, n), _delay_row(d2 / h - 1.0, layout.omega, n),
           np.zeros(n), force]
    arm_next = arm.Ad @ np.vstack([theta, omega]) + arm.G0 @ np.vstack(start) + \
        arm.G1 @ np.vstack(end)

    motor = augmenting_force(p["KA"], p["Kd"], p["Kp"], p["zoh_lead"], force, force_prev,
                             y_e, v_e)
    applied = motor if L == 0 else unit(layout.motor(L))
    hand_next = p["la"] * (arm_next[0] if H == 0 else unit(layout.theta(H - 1)))
    plant = _hold(*plant_dynamics(p), h)
    plant_next = plant.Ad @ np.vstack([y_e, v_e]) + \
        plant.G0 @ np.vstack([hand, applied]) + plant.G1 @ np.vstack([hand_next, applied])
    rows = [plant_next, arm_next, force[None]] + ([motor[None]] if L >= 1 else [])
    return np.vstack(rows), layout


def transition_matrix(p: Mapping[str, float], rate: float, d1: float, d2: float,
                      latency: int | None = None, hand_latency: int | None = None
                      ) -> np.ndarray:
    """Phi of the graph's per-tick loop at `rate` Hz with reflex delays d1, d2 (s).

    `latency`: ticks from a state to the plant applying the answers to it; default the
    `pipeline` parameter (0 = same tick, 1 = pipelined); one more shows what a sustained
    tick of lateness would do. `hand_latency`, the hand position's alone, defaults to it
    (0 with a motor latency of 0 is the safe state's hold computed inside the plant).
    """
    core, layout = _core_rows(p, rate, d1, d2, latency, hand_latency)
    phi = np.zeros((layout.size, layout.size))
    phi[:layout.core] = core
    for column, start, length in layout.chains:
        previous = column
        for j in range(length):
            phi[start + j, previous] = 1.0
            previous = start + j
    return phi


def unstable_count_winding(p: Mapping[str, float], rate: float, d1: float, d2: float,
                           latency: int | None = None, hand_latency: int | None = None,
                           radius: float = 1.0) -> int:
    """Eigenvalues of Phi outside the unit circle (or the circle of `radius`), by the
    argument principle; no eig needed.

    The history entries of an eigenvector are powers of 1 / lambda times their core
    quantity, so det(lambda I - Phi) = lambda^L f(lambda) with f = det(lambda I_c - M(lambda)),
    M the c x c core with each history column folded in as lambda^-back
    (`folded.FoldedCharacteristic`). The number of
    eigenvalues outside the unit circle is c minus the winding number of f around 0 on
    |lambda| = 1. Cost grows with the history length L, not L^3: it serves any rate.
    """
    layout = _layout(p, rate, d1, d2, latency, hand_latency)
    if layout.size - layout.core > MAX_HISTORY:  # before any row of that size is built
        raise BeyondBudget(f"the sampled loop at {rate:g} Hz with delays of {d1:g} s and "
                           f"{d2:g} s holds {layout.size - layout.core} past samples; the "
                           f"limit is {MAX_HISTORY:,}: lower the rate or the delays")
    folded, layout = folded_of(p, rate, d1, d2, latency, hand_latency)
    samples = winding_points(layout)
    # lambda_k^-back = exp(-2 pi i k back / samples), looked up by the exact integer phase
    # (k back mod samples): a complex power per sample is far slower at high rates
    unit = np.exp(2j * np.pi * np.arange(samples) / samples)
    turned, previous = 0.0, None  # total change of arg f, summed increment by increment
    for begin in range(0, samples + 1, _WINDING_CHUNK):  # chunks bound the memory
        k = np.arange(begin, min(begin + _WINDING_CHUNK, samples + 1))
        f = folded(radius * unit[k % samples], lambda shifts: radius ** -shifts[:, None]
                   * unit[(-k[None, :] * shifts[:, None]) % samples])
        chain = f if previous is None else np.concatenate([[previous], f])
        turned += float(np.sum(np.angle(chain[1:] / chain[:-1])))
        previous = f[-1]
    winding = int(round(turned / (2 * np.pi)))
    return layout.core - winding


def winding_points(layout: _Layout) -> int:
    """Points round the circle a winding count takes: 16 per history sample, at least
    4096 (an even number)."""
    return max(4096, 16 * (layout.size - layout.core))


def folded_of(p: Mapping[str, float], rate: float, d1: float, d2: float,
              latency: int | None = None, hand_latency: int | None = None
              ) -> tuple[FoldedCharacteristic, _Layout]:
    """The folded characteristic function of the loop (latencies as for
    `transition_matrix`) and its layout."""
    core, layout = _core_rows(p, rate, d1, d2, latency, hand_latency)
    return FoldedCharacteristic(core, layout.core, _history_taps(core, layout)), layout


def _history_taps(core: np.ndarray, layout: _Layout) -> list[tuple[int, int, np.ndarray]]:
    """(core column, ticks back, weights) of every history entry the core rows read."""
    used = set(np.flatnonzero(np.any(core != 0.0, axis=0)).tolist())
    return [(column, back, core[:, start + back - 1])
            for column, start, length in layout.chains
            for back in range(1, length + 1) if start + back - 1 in used]


@dataclass(frozen=True)
class SampledResult:
    rate: float
    spectral_radius: float | None
    growth_rate: float | None  # rate * ln(spectral radius), 1/s; comparable to Re s
    dominant_frequency_hz: float | None
    stable: bool
    states: int


def sampled_stability(p: Mapping[str, float], rate: float, d1: float, d2: float,
                      latency: int | None = None, hand_latency: int | None = None
                      ) -> SampledResult:
    """Verdict, spectral radius and dominant mode of the graph's loop at `rate` Hz.

    Latencies as for `transition_matrix` (default: the `pipeline` parameter)."""
    h = period_ns(rate) * 1e-9
    n = _layout(p, rate, d1, d2, latency, hand_latency).size
    if n > _DENSE_LIMIT:
        stable = unstable_count_winding(p, rate, d1, d2, latency, hand_latency) == 0
        return SampledResult(rate, None, None, None, stable, n)
    phi = transition_matrix(p, rate, d1, d2, latency, hand_latency)
    eig = np.linalg.eigvals(phi)
    top = eig[np.argmax(np.abs(eig))]
    radius = float(np.abs(top))
    return SampledResult(rate, radius, math.log(radius) / h, abs(np.angle(top)) / (2 * np.pi * h),
                         radius < 1.0, n)


def growth_rate(p: Mapping[str, float], rate: float, d1: float, d2: float,
                latency: int | None = None, hand_latency: int | None = None) -> float:
    """rate * ln(spectral radius) (1/s): the sampled loop's counterpart of Re s."""
    return sampled_stability(p, rate, d1, d2, latency, hand_latency).growth_rate


def _stable(p: Mapping[str, float], rate: float, d1: float, d2: float,
            radius: float = 1.0) -> bool:
    """The verdict alone (every eigenvalue inside the unit circle, or the circle of
    `radius`): eigenvalues for short queues (exact even next to the circle), the winding
    count, far cheaper, for long ones."""
    if _layout(p, rate, d1, d2, None).size <= _EIG_VERDICT_LIMIT:
        eig = np.linalg.eigvals(transition_matrix(p, rate, d1, d2))
        return bool(np.max(np.abs(eig)) < radius)
    return unstable_count_winding(p, rate, d1, d2, radius=radius) == 0


MIN_RATE_RESOLUTION = 1e-4  # relative: min_stable_rate to 0.01 %
#: Hz: where min_stable_rate stops unless asked for more (the loop's delay queues grow
#: with the rate, and so does each rate's eigenproblem: to 2 MHz takes minutes)
DEFAULT_HIGHEST_RATE = 20000.0
# rates checked between the boundary and the grid rate above it; fewer where each verdict
# needs the winding count (states beyond _EIG_VERDICT_LIMIT: seconds each at 100s of kHz)
_LOCAL_CHECKS, _LOCAL_CHECKS_COSTLY = 32, 8


def min_stable_rate(p: Mapping[str, float], d1: float, d2: float, lowest: float = 50.0,
                    highest: float = DEFAULT_HIGHEST_RATE) -> float | None:
    """Lowest rate r (Hz, to 0.01 %) above which every rate checked up to `highest` is
    stable. Stability need not be monotone in the rate (the delay queues' taps change with
    it), so "checked" is: a geometric grid of ratio 1.25 from `lowest`; the first grid rate
    g that is stable, as are 2g, 4g, 8g and 16g; the boundary below g bisected to 0.01 %;
    then 32 rates evenly spaced from r to g (8 where the loop has more than 800 states).
    An unstable one among them moves the boundary above it and the check repeats. None
    when no rate up to `highest` qualifies, and at once when the continuous loop is
    unstable: the sampled loop tends to it as the rate grows, so no rate can help.
    """
    from fad_analysis.theory.spectrum import rightmost_roots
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
    top = good = float(rate)
    while bad is not None:
        while good / bad > 1.0 + MIN_RATE_RESOLUTION:
            mid = math.sqrt(good * bad)
            if _stable(p, mid, d1, d2):
                good = mid
            else:
                bad = mid
        costly = _layout(p, top, d1, d2, None).size > _EIG_VERDICT_LIMIT
        between = np.linspace(good, top, (_LOCAL_CHECKS_COSTLY if costly else _LOCAL_CHECKS)
                              + 2)[1:-1]
        unstable = [r for r in between if not _stable(p, r, d1, d2)]
        if not unstable:
            break
        bad = float(max(unstable))
        good = float(between[between > bad][0]) if np.any(between > bad) else top
    return float(good)


def describe_min_rate(rate: float | None, highest: float) -> str:
    """The one wording of `min_stable_rate`'s answer, for every report that quotes it."""
    if rate is None:
        return f"no rate up to {highest:g} Hz makes the sampled loop stable"
    return f"stable at every rate checked from {rate:.1f} Hz up to {highest:g} Hz"


def largest_stable(stable: Callable[[float], bool], lowest: float = 1.0,
                   highest: float = 1e6, tolerance: float = 0.001) -> float | None:
    """Largest gain g such that `stable` holds for every gain checked in [lowest, g]:
    doubling from `lowest`, then bisection to `tolerance` (relative). None when `lowest`
    itself is unstable."""
    if not stable(lowest):
        return None
    good, bad = lowest, None
    gain = 2.0 * lowest
    while gain <= highest:
        if not stable(gain):
            bad = gain
            break
        good, gain = gain, gain * 2.0
    return float(good) if bad is None else _stable_edge(stable, good, bad, tolerance)


def _stable_edge(stable: Callable[[float], bool], good: float, bad: float,
                 tolerance: float) -> float:
    """Bisect (geometrically) between a stable gain `good` and an unstable `bad`, on
    either side of it, to `tolerance` (relative): the stable end."""
    while max(good, bad) / min(good, bad) > 1.0 + tolerance:
        mid = math.sqrt(good * bad)
        if stable(mid):
            good = mid
        else:
            bad = mid
    return float(good)


BAND_GRID_RATIO = 1.1  # stable_bands: grid of gains 10 % apart, then bisection


def stable_bands(stable: Callable[[float], bool], lowest: float = 1.0,
                 highest: float = 1e6, tolerance: float = 0.001,
                 ratio: float = BAND_GRID_RATIO) -> list[tuple[float, float]]:
    """Every band [a, b] of gains in [lowest, highest] where `stable` holds: a geometric
    grid of `ratio` from `lowest` to `highest` (both included), each change of verdict
    between neighbours bisected to `tolerance` (relative); a and b are stable gains found,
    the unstable ones beside them within `tolerance`. The stable set need not be one
    interval (a loop can be stable at low gain, unstable above, and stable again higher
    up). A band, or a gap, narrower than the grid's step can be missed."""
    count = max(1, math.ceil(math.log(highest / lowest) / math.log(ratio)))
    grid = [lowest * (highest / lowest) ** (i / count) for i in range(count + 1)]
    verdicts = [stable(g) for g in grid]
    bands, start = [], grid[0] if verdicts[0] else None
    for (g0, v0), (g1, v1) in zip(zip(grid, verdicts), zip(grid[1:], verdicts[1:])):
        if v0 and not v1:
            bands.append((float(start), _stable_edge(stable, g0, g1, tolerance)))
        elif v1 and not v0:
            start = _stable_edge(stable, g1, g0, tolerance)
    if verdicts[-1]:
        bands.append((float(start), float(grid[-1])))
    return bands


def max_stable_gain(p: Mapping[str, float], rate: float, d1: float, d2: float,
                    highest: float = 1e6, tolerance: float = 0.001, lowest: float = 1.0
                    ) -> float | None:
    """Largest K_A such that every K_A in [lowest, K_A] gives a stable sampled loop."""
    return largest_stable(lambda gain: _stable({**p, "KA": gain}, rate, d1, d2), lowest,
                          highest, tolerance)


_DELAY_RESOLUTION = 1e-6  # s, of sampled_critical_delay


def _sign_change(f: Callable[[float], float], good: float, bad: float,
                 tolerance: float = _DELAY_RESOLUTION) -> float:
    """The smallest x of a bracket [good, bad] with f(good) < 0 <= f(bad), narrowed to
    `tolerance` by the Illinois method; its answer is a point where f >= 0."""
    f_good, f_bad, kept = f(good), f(bad), 0
    while bad - good > tolerance:
        x = (good * f_bad - bad * f_good) / (f_bad - f_good)
        x = min(max(x, good + 0.25 * tolerance), bad - 0.25 * tolerance)
        fx = f(x)
        if fx < 0.0:
            good, f_good = x, fx
            f_bad, kept = (0.5 * f_bad if kept == -1 else f_bad), -1
        else:
            bad, f_bad = x, fx
            f_good, kept = (0.5 * f_good if kept == 1 else f_good), 1
    return float(bad)


def sampled_critical_delay(p: Mapping[str, float], rate: float, max_delay: float = 0.5,
                           step: float | None = None) -> float | None:
    """Smallest equal delay d at which the sampled loop is unstable, to 1e-6 s: a scan
    of `step` by the winding count (a few ms a delay, where eigenvalues take tens), each
    unstable verdict confirmed by the eigenvalues (the winding count can miss a root just
    outside the circle), then the growth rate's sign change found by the Illinois method
    (regula falsi; 3-6 eigenvalue problems where bisection takes 11)."""
    h = period_ns(rate) * 1e-9
    step = step or max(h, 0.002)
    if not _stable(p, rate, 0.0, 0.0):
        return 0.0
    grown: dict[float, float] = {}

    def growth(x: float) -> float:  # each delay's eigenvalue problem solved once
        if x not in grown:
            grown[x] = growth_rate(p, rate, x, x)
        return grown[x]
    good = 0.0
    d = step
    while d <= max_delay:
        if unstable_count_winding(p, rate, d, d) == 0:
            good, d = d, d + step
            continue
        if _layout(p, rate, d, d, None).size > _DENSE_LIMIT:  # no growth rate: bisect
            if _stable(p, rate, d, d):
                good, d = d, d + step
                continue
            while d - good > _DELAY_RESOLUTION:
                mid = 0.5 * (good + d)
                good, d = (mid, d) if _stable(p, rate, mid, mid) else (good, mid)
            return float(d)
        if growth(d) < 0.0:  # the winding count's false alarm
            good, d = d, d + step
            continue
        while good > 0.0 and growth(good) >= 0.0:  # it missed a root just outside before
            good, d = max(0.0, good - step), good
        return _sign_change(growth, good, d)
    return None
