"""The folded characteristic as shifted polynomials, against its definition (one
determinant per lambda) and the characteristic polynomial of Phi."""

import numpy as np
import pytest

from fad_analysis.theory import sampled
from fad_analysis.theory.folded import folded_determinant
from fad_msgs_py.params import defaults

# the paper's operator; issue 30's unequal delays at a high gain; issue 28's co-contracted
# arm; the same-tick loop (another layout of the core)
LOOPS = [({}, 0.04, 0.04), ({"KA": 300.0}, 0.12, 0.07),
         ({"Gp": 3.2, "Gv": 0.7, "K": 6.5, "B": 1.6}, 0.04, 0.04),
         ({"pipeline": 0, "zoh_lead": 0.0}, 0.1, 0.1)]


@pytest.mark.parametrize("rate", [250.0, 1000.0, 5000.0, 20000.0])
@pytest.mark.parametrize("loop", LOOPS)
def test_the_polynomials_equal_the_determinant_at_every_point(loop, rate):
    """To 2e-10 of |f| at each point of the winding grid, on the circles the bands and
    proofs use: near lambda = 1, where the sum cancels, by recomputing those points (some
    at 5 kHz and beyond, a few at most at 1 kHz)."""
    change, d1, d2 = loop
    p = {**defaults(), **change}
    folded, layout = sampled.folded_of(p, rate, d1, d2)
    core, _ = sampled._core_rows(p, rate, d1, d2)
    taps = sampled._history_taps(core, layout)
    w = np.linspace(0.0, np.pi, 2049)
    for growth in (-30.0, 0.0, 4.0):  # 1/s
        log_radius = growth / rate
        lam = np.exp(log_radius + 1j * w)
        expected = folded_determinant(core, layout.core, taps, lam,
                                      lambda back: np.exp(-back * (log_radius + 1j * w)))
        got = folded(lam, lambda shifts: np.exp(-shifts[:, None] * (log_radius + 1j * w)))
        assert np.all(np.abs(got - expected) <= 2e-10 * np.abs(expected))
    if rate <= 1000.0:
        assert folded.recomputed < 0.05 * 3 * w.size
    if rate >= 5000.0:
        assert folded.recomputed > 0  # the bound is not vacuous where the sum cancels


@pytest.mark.parametrize("loop", LOOPS)
def test_lambda_to_the_history_times_f_is_the_characteristic_polynomial_of_phi(loop):
    """The second route: det(lambda I - Phi) of the whole transition matrix, at points
    around its spectrum, equals lambda^L f(lambda), L the history length."""
    change, d1, d2 = loop
    p = {**defaults(), **change}
    folded, layout = sampled.folded_of(p, 1000.0, d1, d2)
    phi = sampled.transition_matrix(p, 1000.0, d1, d2)
    history = phi.shape[0] - layout.core
    for lam in (1.02 * np.exp(0.3j), 0.9 * np.exp(2.1j), 1.0001 + 0j, -0.95 + 0j):
        sign, log_det = np.linalg.slogdet(lam * np.eye(phi.shape[0]) - phi)
        got = folded(np.array([lam]), lambda shifts: lam ** -shifts[:, None])[0]
        assert got == pytest.approx(sign * np.exp(log_det - history * np.log(lam)),
                                    rel=1e-8)
