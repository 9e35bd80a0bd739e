"""The governor's short windows: the loop's own free mode found and taken away
(fad_analysis/operator/window_trend.py)."""

import numpy as np
import pytest

from fad_analysis.operator.spectra import line_spectra
from fad_analysis.operator.window_trend import dominant_mode, without_trend
from fad_analysis.theory.sampled import sampled_stability
from fad_analysis.theory.scheme import run_scheme
from fad_core.operator_schedule import operator_at, parse_schedule
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario

H = 1e-3
LINES = np.arange(1.0, 21.0)  # Hz: whole periods of 1 s


def synthetic(seed: int, mode: complex | None):
    """Two channels over 2 s: lines of random amplitude and phase, a quadratic drift, and
    a free mode at `mode` (1/s) unless None, in white noise."""
    rng = np.random.default_rng(seed)
    t = 5.0 + np.arange(2000) * H
    u = t - t[0]
    lines = sum(rng.normal() * np.cos(2 * np.pi * f * u + rng.uniform(0, 6.3)) for f in LINES)
    x = np.column_stack([lines, 0.3 * lines])
    x += np.column_stack([2.0 - u + 0.5 * u**2, 0.1 * u])
    if mode is not None:
        ringing = np.exp(mode * u)
        x += np.column_stack([0.8 * ringing.real, 0.5 * ringing.real - 0.2 * ringing.imag])
    return t, x + rng.normal(scale=0.05, size=x.shape), lines


def test_a_growing_mode_is_found_and_the_lines_are_left_as_they_were():
    true = complex(0.45, 2 * np.pi * 2.49)  # the swap's newcomer at K_A 125, 1 kHz
    t, x, lines = synthetic(1, true)
    found = dominant_mode(t, x, LINES, 2)
    assert found is not None
    assert abs(found.real - true.real) < 0.02 and abs(found.imag - true.imag) < 0.01
    # the lines' DFT bins, after the trend is gone, are those of the lines alone (noise
    # aside): against the plain DFT of what was synthesised
    bins = (LINES * 2).astype(int)  # 2 s: line f in bin 2 f
    clean = np.fft.rfft(without_trend(t, x[:, 0], LINES, 2, found))[bins]
    truth = np.fft.rfft(lines)[bins]
    noise_bin = 0.05 * np.sqrt(t.size)  # rms of a white-noise DFT bin
    assert np.max(np.abs(clean - truth)) < 5 * noise_bin
    # without the mode taken away, its leakage is far above the noise at the lines
    leaky = np.fft.rfft(without_trend(t, x[:, 0], LINES, 2))[bins]
    assert np.max(np.abs(leaky - truth)) > 20 * noise_bin


@pytest.mark.parametrize("seed", range(4))
def test_noise_and_lines_alone_show_no_mode(seed):
    t, x, _ = synthetic(seed, None)
    assert dominant_mode(t, x, LINES, 2) is None


@pytest.fixture(scope="module")
def swap():
    p = {**defaults(), **load_scenario("operator_swap"), "pulse_force": 0.0,
         "perturb_rms": 20.0, "perturb_start": 3.0, "perturb_period": 1.0,
         "perturb_low_hz": 1.0, "perturb_high_hz": 20.0, "perturb_lines": 20,
         "noise_force": 0.05, "noise_position": 1e-5, "duration": 13.0}
    return p, run_scheme(p)


def test_after_an_operator_swap_the_window_shows_the_loops_own_growth(swap):
    p, run = swap
    window = slice(11_000, 13_000)  # 1 s after the swap at 10 s
    t = np.arange(11_000, 13_000) * H
    spectra = line_spectra(p, t, run.force_sensor[window], run.y_e[window], drift=2)
    # the mode the window shows is the sampled loop's dominant one for the newcomer (its
    # transition matrix's eigenvalues): a second, independent route to the same growth
    newcomer = {**p, **operator_at(p, parse_schedule(p["operator_schedule"]), 12.0)}
    sampled = sampled_stability(newcomer, p["rate"], newcomer["d1"], newcomer["d2"])
    assert sampled.growth_rate > 0.3  # the loop grows: K_A 125 cannot hold the newcomer
    assert spectra.mode is not None
    assert abs(spectra.mode.real - sampled.growth_rate) < 0.15
    assert abs(spectra.mode.imag / (2 * np.pi) - sampled.dominant_frequency_hz) < 0.05
    # with the mode gone the lines stand out of the noise; in the plain DFT they do not
    assert np.median(spectra.snr()) > 30
    plain = line_spectra(p, t, run.force_sensor[window], run.y_e[window])
    assert plain.mode is None and np.median(plain.snr()) < 10


def test_a_stable_loops_noise_rung_resonance_is_left_in(swap):
    p, run = swap
    window = slice(6_000, 8_000)  # before the swap: the paper's operator, growth -1.152
    t = np.arange(6_000, 8_000) * H
    spectra = line_spectra(p, t, run.force_sensor[window], run.y_e[window], drift=2)
    assert spectra.mode is None
    theta = (run.y_e[window] + run.force_sensor[window] / p["E"]) / p["la"]
    # it is there, out of the noise: only its small share of the lines' energy leaves it
    ringing = dominant_mode(t, np.column_stack([run.force_sensor[window], theta]),
                            spectra.frequencies, 2, share=0.0)
    assert ringing is not None and abs(ringing.imag / (2 * np.pi) - 12.3) < 0.3


def test_after_the_gain_is_raised_the_window_shows_the_decay_of_what_grew():
    """A co-contracted arm at K_A 125 grows (+0.805 1/s) until the gain is raised to 166 at
    6.5 s, where its loop decays: the window after shows that decay, the new loop's
    dominant pole (its transition matrix's eigenvalues, a second route: -0.796 1/s at
    13.81 Hz), and its lines stand out again. Nelder-Mead's own first simplex, 0.00025
    1/s wide in growth about a start of 0, stopped at -0.024 here, the lines buried
    (median SNR 1.3) and the governor's next windows unable to tell (a needless safe
    state in 1 of 60 calibration runs)."""
    arm = {"Gp": 3.2, "Gv": 0.7, "K": 6.5, "B": 1.6}
    p = {**defaults(), **load_scenario("stationary"), **arm, "pulse_force": 0.0,
         "perturb_rms": 20.0, "perturb_start": 3.0, "perturb_period": 1.0,
         "perturb_low_hz": 1.0, "perturb_high_hz": 20.0, "perturb_lines": 20,
         "noise_force": 0.05, "noise_position": 1e-5, "perturb_seed": 9, "noise_seed": 9,
         "duration": 9.0}
    raised = 166.232

    def raise_gain(k, loop, series):  # at 0.1 a tick from 6.5 s, as the governor's slew
        if k >= 6500:
            loop.controller.KA = min(raised, 125.0 + 0.1 * (k - 6499))
        return True
    run = run_scheme(p, each_tick=raise_gain)
    window = slice(7_001, 9_001)
    t = np.arange(7_001, 9_001) * H
    spectra = line_spectra(p, t, run.force_sensor[window], run.y_e[window], drift=2)
    after = sampled_stability({**p, "KA": raised}, p["rate"], p["d1"], p["d2"])
    assert after.growth_rate < -0.5 and spectra.mode is not None
    assert abs(spectra.mode.real - after.growth_rate) < 0.05
    assert abs(spectra.mode.imag / (2 * np.pi) - after.dominant_frequency_hz) < 0.05
    assert np.median(spectra.snr()) > 10
