"""The sampled-data model against a step-by-step run of the models the nodes call."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fad_analysis.theory import sampled
from fad_analysis.theory.scheme import Loop
from fad_analysis.theory.spectrum import rightmost_roots
from fad_human_model.arm import arm_dynamics
from fad_core.tick import HoldDiscretization
from fad_plant_sim.plant import plant_dynamics

SAME_TICK = {"pipeline": 0, "zoh_lead": 0.0}  # eq. 8 sampled as written, a round trip a tick


def simulated_growth(p, seconds):
    """Growth rate and frequency of the dominant mode of the models' own per-tick loop.

    A short disturbance pulse excites the loop at rest; once the slower modes have died out
    the deviation obeys x_{k+2} = alpha x_{k+1} + beta x_k, fitted by least squares.
    """
    p = {**p, "lift_height": 0.0, "pulse_force": 50.0, "pulse_start": 0.0,
         "pulse_duration": 0.005,  # and limits out of the way of a growing loop
         "max_position": 1e6, "max_velocity": 1e7, "max_force": 1e12}
    loop = Loop(p)
    rest = (loop.plant.state().y_e, loop.plant.state().v_e, loop.arm.state().theta,
            loop.arm.state().omega)
    steps = int(seconds * p["rate"])
    window = 400
    trace = np.zeros((window, 4))
    for k in range(steps):
        loop.tick()
        if k >= steps - window:
            plant, arm = loop.plant.state(), loop.arm.state()
            trace[k - (steps - window)] = np.subtract(
                (plant.y_e, plant.v_e, arm.theta, arm.omega), rest)
    trace /= np.abs(trace).max(axis=0)
    X = np.stack([trace[1:-1].ravel(), trace[:-2].ravel()], axis=1)
    alpha, beta = np.linalg.lstsq(X, trace[2:].ravel(), rcond=None)[0]
    roots = np.roots([1.0, -alpha, -beta])
    top = roots[np.argmax(np.abs(roots))]
    return math.log(abs(top)) * p["rate"], abs(np.angle(top)) * p["rate"] / (2 * np.pi)


@pytest.mark.parametrize("change", [
    {}, {"zoh_lead": 1.5}, {"d1": 0.0375, "d2": 0.0425}, {"rate": 500.0, "d1": 0.02, "d2": 0.02},
    SAME_TICK, {**SAME_TICK, "zoh_lead": 0.5}, {**SAME_TICK, "d1": 0.0375, "d2": 0.0425},
    {**SAME_TICK, "rate": 500.0, "d1": 0.02, "d2": 0.02}])
def test_growth_rate_equals_simulation_of_the_models(paper, change):
    """Pipelined (the default) and same-tick loops; growing and decaying ones. The fit's
    error is the slower modes' remainder after 15 s, about 1e-6 of the rate."""
    p = {**paper, **change}
    predicted = sampled.sampled_stability(p, p["rate"], p["d1"], p["d2"])
    # long enough for the slower modes to die out, short enough that a decaying mode
    # stays far above rounding noise
    seconds = min(15.0, 12.0 / abs(predicted.growth_rate))
    growth, frequency = simulated_growth(p, seconds)
    assert_allclose(growth, predicted.growth_rate, rtol=1e-5)
    assert_allclose(frequency, predicted.dominant_frequency_hz, rtol=1e-5)


def brute_force_growth(p, lead, motor_latency, hand_latency, rate=1000.0, d=0.04):
    """The loop's growth rate from a map built column by column: one tick of a state
    vector of the simplest kind (whole queues of th, th', F_A), with the delays a whole
    number of ticks; independent of `sampled`'s layout, folding and chains."""
    h, q = 1.0 / rate, {**p, "zoh_lead": lead}
    arm = HoldDiscretization.of(*arm_dynamics(q), h)
    plant = HoldDiscretization.of(*plant_dynamics(q), h)
    lag = int(round(d / h))
    depth = lag + 3
    n = 2 + 2 * depth + 1 + 3

    def tick(z):
        y_e, v_e = z[0], z[1]
        th, om = z[2:2 + depth], z[2 + depth:2 + 2 * depth]
        force_prev, motors = z[2 + 2 * depth], z[3 + 2 * depth:]
        force = q["E"] * (q["la"] * th[hand_latency] - y_e)
        arm_next = arm.Ad @ np.array([th[0], om[0]]) + \
            arm.G0 @ np.array([th[lag], om[lag], 0.0, force]) + \
            arm.G1 @ np.array([th[lag - 1], om[lag - 1], 0.0, force])
        motor = (q["KA"] - 1) * (force + lead * (force - force_prev)) - q["Kd"] * v_e \
            - q["Kp"] * y_e
        applied = motor if motor_latency == 0 else motors[motor_latency - 1]
        hand_end = q["la"] * (arm_next[0] if hand_latency == 0 else th[hand_latency - 1])
        x = plant.Ad @ np.array([y_e, v_e]) + \
            plant.G0 @ np.array([q["la"] * th[hand_latency], applied]) + \
            plant.G1 @ np.array([hand_end, applied])
        return np.concatenate([x, [arm_next[0]], th[:-1], [arm_next[1]], om[:-1], [force],
                               [motor], motors[:-1]])

    phi = np.column_stack([tick(column) for column in np.eye(n)])
    return rate * math.log(np.abs(np.linalg.eigvals(phi)).max())


@pytest.mark.parametrize("lead,latency,hand_latency,rate,expected", [
    # same tick: +0.632 without lead, -0.537 with half a tick (README.md)
    (0.0, 0, 0, 1000.0, None), (0.5, 0, 0, 1000.0, None),
    # the issue's own model of the pipeline: the command a tick late, the hand not
    # (+1.82, +0.66, -0.51, -1.69 at 1 kHz; -0.085 at 2 kHz, lead 1)
    (0.5, 1, 0, 1000.0, 1.82), (1.0, 1, 0, 1000.0, 0.66), (1.5, 1, 0, 1000.0, -0.51),
    (2.0, 1, 0, 1000.0, -1.69), (1.0, 1, 0, 2000.0, -0.085),
    # the graph's pipeline: both answers a tick late; and a tick later still
    (2.0, 1, 1, 1000.0, None), (1.0, 1, 1, 2000.0, None), (2.0, 2, 2, 1000.0, None),
    (0.0, 0, 1, 1000.0, None)])
def test_transition_matrix_equals_a_brute_force_map(paper, lead, latency, hand_latency, rate,
                                                    expected):
    p = {**paper, "zoh_lead": lead}
    ours = sampled.growth_rate(p, rate, 0.04, 0.04, latency, hand_latency)
    assert ours == pytest.approx(brute_force_growth(paper, lead, latency, hand_latency, rate),
                                 rel=1e-7, abs=1e-7)
    if expected is not None:
        assert round(ours, 2 if abs(expected) > 0.1 else 3) == expected


@pytest.mark.parametrize("rate,d", [(1000, 0.04), (1000, 0.02), (2000, 0.04), (500, 0.1),
                                    (1000, 0.0), (1000, 0.0375), (333.0, 0.05)])
@pytest.mark.parametrize("latency", [0, 1, 2])
def test_winding_number_agrees_with_eigenvalues(paper, rate, d, latency):
    p = {**paper, "zoh_lead": 0.0}  # unstable modes to count, more with each tick of latency
    phi = sampled.transition_matrix(p, rate, d, d, latency)
    outside = int(np.sum(np.abs(np.linalg.eigvals(phi)) > 1.0))
    assert sampled.unstable_count_winding(p, rate, d, d, latency) == outside


def test_paper_case_is_unstable_at_1khz_but_not_in_continuous_time(paper):
    result = sampled.sampled_stability({**paper, **SAME_TICK}, 1000.0, 0.04, 0.04)
    assert not result.stable and 0.5 < result.growth_rate < 0.8
    assert rightmost_roots(paper, 0.04, 0.04).stable
    lead = sampled.sampled_stability({**paper, **SAME_TICK, "zoh_lead": 0.5}, 1000.0, 0.04,
                                     0.04)
    assert lead.stable
    # pipelined, the default lead of two ticks keeps at least the same-tick lead's margin
    assert sampled.growth_rate(paper, 1000.0, 0.04, 0.04) <= lead.growth_rate


# the same-tick loop's (16 s on a slow day) only in `make test-all`
@pytest.mark.parametrize("pipeline", [pytest.param(0, marks=pytest.mark.slow), 1])
def test_fast_sampling_converges_to_the_continuous_abscissa(paper, pipeline):
    paper = {**paper, "pipeline": pipeline, "zoh_lead": 0.0}
    continuous = rightmost_roots(paper, 0.04, 0.04).spectral_abscissa
    errors = [abs(sampled.growth_rate(paper, rate, 0.04, 0.04) - continuous)
              for rate in (2000.0, 8000.0, 20000.0)]
    assert 3.0 < errors[0] / errors[1] < 5.0  # first order in h: 4x the rate, 1/4 the error
    assert errors[2] < 0.1 * (1 + 2 * pipeline)  # a pipeline tick lags more than the hold


def test_min_stable_rate_brackets_a_verdict_change(paper):
    paper = {**paper, **SAME_TICK}
    rate = sampled.min_stable_rate(paper, 0.04, 0.04)
    assert 1500 < rate < 2200
    assert sampled.sampled_stability(paper, rate, 0.04, 0.04).stable
    assert not sampled.sampled_stability(paper, rate / 1.02, 0.04, 0.04).stable


@pytest.mark.parametrize("scheme", [SAME_TICK, {}])
def test_max_stable_gain_and_critical_delay(paper, scheme):
    paper = {**paper, **scheme}
    gain = sampled.max_stable_gain(paper, 1000.0, 0.04, 0.04)
    assert sampled.sampled_stability({**paper, "KA": gain}, 1000.0, 0.04, 0.04).stable
    assert not sampled.sampled_stability({**paper, "KA": gain * 1.01}, 1000.0, 0.04, 0.04).stable
    d = sampled.sampled_critical_delay(paper, 1000.0)
    if paper["zoh_lead"] == 0.0:
        assert 0.01 < d < 0.159933 / 2  # the sampled loop's is far below the continuous one
    else:  # the pipeline's two-tick lead gives back the continuous loop's critical delay
        assert d == pytest.approx(0.159933, abs=0.002)
    assert not sampled.sampled_stability(paper, 1000.0, d, d).stable
    assert sampled.sampled_stability(paper, 1000.0, d - 1e-6, d - 1e-6).stable
    if paper["zoh_lead"] == 0.0:  # a plain bisection by the eigenvalues finds it too
        good, bad = 0.0, 0.04
        while bad - good > 1e-7:
            mid = 0.5 * (good + bad)
            good, bad = (mid, bad) if sampled.sampled_stability(
                paper, 1000.0, mid, mid).stable else (good, mid)
        assert d == pytest.approx(bad, abs=1e-6)


def test_stable_bands_finds_every_band_of_a_known_stable_set():
    """A stable set of three bands: one from the search's start, one in the middle, one up
    to its limit; each end found to the tolerance, and nothing found in the gaps."""
    truth = [(1.0, 5.0), (40.0, 300.0), (9e5, 1e6)]
    calls = []

    def stable(g):
        calls.append(g)
        return any(a <= g <= b for a, b in truth)
    bands = sampled.stable_bands(stable, 1.0, 1e6, tolerance=1e-3)
    assert len(bands) == 3
    for (a, b), (ta, tb) in zip(bands, truth):
        assert ta <= a <= ta * 1.001 and tb / 1.001 <= b <= tb, (bands, truth)
    assert len(calls) < 200  # a grid of 145 and a bisection per edge
    assert sampled.stable_bands(lambda g: False, 1.0, 1e6) == []
