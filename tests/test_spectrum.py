"""The spectral method: its roots are roots, and it finds the rightmost ones."""

import numpy as np
import pytest

from fad_analysis.theory.characteristic import quasi_polynomial, state_space
from fad_analysis.theory.spectrum import rightmost_roots


@pytest.mark.parametrize("d1,d2", [(0.04, 0.04), (0.6, 0.15), (0.0, 0.3), (0.7, 0.0)])
def test_refined_roots_satisfy_the_characteristic_equation(paper, d1, d2):
    q = quasi_polynomial(paper)
    spectrum = rightmost_roots(paper, d1, d2)
    for s in spectrum.roots:
        assert abs(q(s, d1, d2)) < 1e-8 * max(1.0, abs(np.polyval(q.a, s)))


def test_zero_delay_equals_matrix_eigenvalues(paper):
    A0, A1, A2 = state_space(paper)
    eig = np.linalg.eigvals(A0 + A1 + A2)
    spectrum = rightmost_roots(paper, 0.0, 0.0)
    assert np.isclose(spectrum.spectral_abscissa, eig.real.max())


def test_no_root_to_the_right_by_argument_principle(paper):
    """Count zeros of P in a right-half-plane box by the winding number: equals the method's."""
    q = quasi_polynomial(paper)
    for d1, d2 in [(0.04, 0.04), (0.6, 0.15), (0.17, 0.17), (0.6, 0.375)]:
        spectrum = rightmost_roots(paper, d1, d2, count=10)
        sigma = -0.05  # count roots with Re s > sigma inside |Im s| < 300
        edge = np.concatenate([
            sigma + 1j * np.linspace(-300, 300, 60000),
            np.linspace(sigma, 60, 6000) + 300j,
            60 + 1j * np.linspace(300, -300, 60000),
            np.linspace(60, sigma, 6000) - 300j])
        phase = np.unwrap(np.angle(q(edge, d1, d2)))
        winding = int(round((phase[-1] - phase[0]) / (2 * np.pi)))
        expected = sum(1 if abs(r.imag) < 1e-9 else 2 for r in spectrum.roots if r.real > sigma)
        assert -winding == expected  # the contour runs clockwise


def test_a_vanishing_delay_gives_the_delay_free_roots(paper):
    """Below TINY_DELAY the roots come from the delay-free ones refined by Newton; above it
    from the collocation: the two methods agree across it, and with no delay at all.
    (Fuzzing found d2 = 2e-186 s, whose collocation has entries of 1e186 and no roots.)"""
    from fad_analysis.theory.spectrum import TINY_DELAY
    none = rightmost_roots(paper, 0.0, 0.0)
    below = rightmost_roots(paper, 0.0, 2e-186)
    just_below = rightmost_roots(paper, TINY_DELAY / 2, TINY_DELAY / 2)
    above = rightmost_roots(paper, 2 * TINY_DELAY, 2 * TINY_DELAY)
    assert below.nodes == just_below.nodes == 0 and above.nodes > 0
    for spectrum in (below, just_below, above):
        assert spectrum.stable and spectrum.unstable == 0
        assert np.allclose(spectrum.roots[:3], none.roots[:3], rtol=1e-9)
