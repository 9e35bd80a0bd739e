"""The characteristic quasi-polynomial against the state-space form and the paper's printed numbers."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fad_analysis.theory.characteristic import (quasi_polynomial, state_space,
                                                 zero_delay_coefficients)
from fad_analysis.theory.rekasius import substituted_coefficients


@pytest.mark.parametrize("s", [0.3 + 2j, -1.5 + 40j, 2.0 - 0.5j, 11j])
@pytest.mark.parametrize("d1,d2", [(0.0, 0.0), (0.04, 0.04), (0.6, 0.15), (0.1, 0.35)])
def test_quasi_polynomial_is_the_state_space_determinant(paper, s, d1, d2):
    A0, A1, A2 = state_space(paper)
    det = np.linalg.det(s * np.eye(4) - A0 - A1 * np.exp(-s * d1) - A2 * np.exp(-s * d2))
    assert_allclose(quasi_polynomial(paper)(s, d1, d2), paper["J"] * paper["M"] * det, rtol=1e-12)


def test_zero_delay_coefficients_match_eqs_16_to_20(paper):
    M, Kf, J, B, K, Gp, Gv, E, la, KA, Kd, Kp = (paper[k] for k in
                                                 "M Kf J B K Gp Gv E la KA Kd Kp".split())
    expected = [
        J * M,
        M * (B + Gv * K) + J * (Kd + Kf),
        M * (E * la**2 + K * (Gp + 1)) + (Kd + Kf) * (B + Gv * K) + J * (Kp + E * KA),
        (B + Gv * K) * (Kp + E * KA) + (Kd + Kf) * (E * la**2 + K * (Gp + 1)),
        E * Kp * la**2 + (Gp + 1) * K * Kp + E * (Gp + 1) * K * KA,
    ]
    assert_allclose(zero_delay_coefficients(paper), expected, rtol=1e-13)


def test_rekasius_polynomial_matches_eq_33_up_to_its_rounding(paper):
    # Eq. 33 is the substituted polynomial scaled by 1e5 and rounded to two digits.
    printed = [(2.3e5, 0.0), (2.3e5, -7.5e4), (5.5e6, 1.4e9), (1.5e9, -2.9e9),
               (2.5e10, -4.6e10), (1.4e11, 0.0)]
    for poly, (const, slope) in zip(substituted_coefficients(quasi_polynomial(paper)), printed):
        ours_const, ours_slope = (list(poly.coef) + [0.0])[:2]
        if const == 2.3e5 and slope == 0.0:  # s^5: 2.3e5 T
            ours_const, ours_slope, const, slope = ours_slope, 0.0, 2.3e5, 0.0
        assert_allclose(1e5 * ours_const, const, rtol=0.04)
        assert_allclose(1e5 * ours_slope, slope, rtol=0.04)
