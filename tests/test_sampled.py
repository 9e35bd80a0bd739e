"""The sampled-data model against a step-by-step run of the models the nodes call."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fad_analysis import sampled
from fad_analysis.scheme import Loop
from fad_analysis.spectrum import rightmost_roots


def simulated_growth(p, seconds):
    """Growth rate and frequency of the dominant mode of the models' own per-tick loop.

    A short disturbance pulse excites the loop at rest; once the slower modes have died out
    the deviation obeys x_{k+2} = alpha x_{k+1} + beta x_k, fitted by least squares.
    """
    p = {**p, "lift_height": 0.0, "pulse_force": 50.0, "pulse_start": 0.0,
         "pulse_duration": 0.005}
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


@pytest.mark.parametrize("change", [{}, {"zoh_lead": 0.5}, {"d1": 0.0375, "d2": 0.0425},
                                    {"rate": 500.0, "d1": 0.02, "d2": 0.02}])
def test_growth_rate_equals_simulation_of_the_models(paper, change):
    p = {**paper, **change}
    predicted = sampled.sampled_stability(p, p["rate"], p["d1"], p["d2"])
    growth, frequency = simulated_growth(p, seconds=15.0)
    assert_allclose(growth, predicted.growth_rate, rtol=1e-6)
    assert_allclose(frequency, predicted.dominant_frequency_hz, rtol=1e-6)


@pytest.mark.parametrize("rate,d", [(1000, 0.04), (1000, 0.02), (2000, 0.04), (500, 0.1),
                                    (1000, 0.0), (1000, 0.0375), (333.0, 0.05)])
def test_winding_number_agrees_with_eigenvalues(paper, rate, d):
    phi = sampled.transition_matrix(paper, rate, d, d)
    outside = int(np.sum(np.abs(np.linalg.eigvals(phi)) > 1.0))
    assert sampled.unstable_count_winding(paper, rate, d, d) == outside


def test_paper_case_is_unstable_at_1khz_but_not_in_continuous_time(paper):
    result = sampled.sampled_stability(paper, 1000.0, 0.04, 0.04)
    assert not result.stable and 0.5 < result.growth_rate < 0.8
    assert rightmost_roots(paper, 0.04, 0.04).stable
    lead = sampled.sampled_stability({**paper, "zoh_lead": 0.5}, 1000.0, 0.04, 0.04)
    assert lead.stable


def test_fast_sampling_converges_to_the_continuous_abscissa(paper):
    continuous = rightmost_roots(paper, 0.04, 0.04).spectral_abscissa
    errors = [abs(sampled.growth_rate(paper, rate, 0.04, 0.04) - continuous)
              for rate in (2000.0, 8000.0, 20000.0)]
    assert 3.0 < errors[0] / errors[1] < 5.0  # first order in h: 4x the rate, 1/4 the error
    assert errors[2] < 0.1


def test_min_stable_rate_brackets_a_verdict_change(paper):
    rate = sampled.min_stable_rate(paper, 0.04, 0.04)
    assert 1500 < rate < 2200
    assert sampled.sampled_stability(paper, rate, 0.04, 0.04).stable
    assert not sampled.sampled_stability(paper, rate / 1.02, 0.04, 0.04).stable


def test_max_stable_gain_and_critical_delay(paper):
    gain = sampled.max_stable_gain(paper, 1000.0, 0.04, 0.04)
    assert sampled.sampled_stability({**paper, "KA": gain}, 1000.0, 0.04, 0.04).stable
    assert not sampled.sampled_stability({**paper, "KA": gain * 1.01}, 1000.0, 0.04, 0.04).stable
    d = sampled.sampled_critical_delay(paper, 1000.0)
    assert 0.01 < d < 0.159933 / 2  # the sampled loop's is far below the continuous one
    assert not sampled.sampled_stability(paper, 1000.0, d, d).stable
    assert sampled.sampled_stability(paper, 1000.0, d - 1e-5, d - 1e-5).stable
