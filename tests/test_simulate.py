"""The continuous reference simulation against an independent solver and against the roots."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fad_analysis.theory.simulate import simulate
from fad_analysis.theory.spectrum import rightmost_roots
from reference_dde import solve_reference


def test_rk4_matches_method_of_steps_solver(paper):
    run = simulate(paper, duration=2.6, step=1e-4)  # the whole lift (0.5 to 2.5 s)
    samples = run.t[::50]
    reference = solve_reference(paper, 2.6, samples)
    assert np.max(np.abs(run.x[::50] - reference), axis=0)[2] < 1e-7  # y_e, m
    assert np.max(np.abs(run.x[::50, 0] - reference[:, 0])) < 1e-6  # theta_h, rad


def test_paper_rk4_at_1ms_is_close_to_the_fine_step(paper):
    fine = simulate(paper, duration=4.0, step=1e-4)
    coarse = simulate(paper, duration=4.0, step=1e-3)
    assert np.max(np.abs(coarse.y_e - fine.y_e[::10])) < 1e-5


def envelope_growth(run, start, stop):
    """Growth rate of the carriage's oscillation from its peak envelope in two windows."""
    y = run.y_e  # at rest at 0: no lift
    first = (run.t >= start) & (run.t < start + 1.0)
    last = (run.t >= stop - 1.0) & (run.t < stop)
    return np.log(np.max(np.abs(y[last])) / np.max(np.abs(y[first]))) / (stop - start - 1.0)


# the stable case is `slow` (29 s on a slow day); the unstable one checks the growth
@pytest.mark.parametrize("gv,unstable", [(1.11, True),
                                         pytest.param(0.3, False, marks=pytest.mark.slow)])
def test_fig5_by_simulation(paper, gv, unstable):
    p = {**paper, "KA": 1e5, "Gv": gv, "lift_height": 0.0, "pulse_force": 20.0,
         "pulse_start": 0.1, "pulse_duration": 0.02}
    run = simulate(p, duration=9.0, step=1e-4)  # 9 s: the growth within 0.8 % of Re s
    growth = envelope_growth(run, 3.0, 9.0)
    abscissa = rightmost_roots(p, 0.04, 0.04).spectral_abscissa
    assert bool(growth > 0) is unstable
    if unstable:
        assert_allclose(growth, abscissa, rtol=0.05)  # +0.419 1/s
