"""Routh-Hurwitz at zero delay: the paper's proof, as a property test against eigenvalues."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fad_analysis.theory.characteristic import state_space, zero_delay_coefficients
from fad_analysis.theory.routh import routh, routh_array
from fad_msgs_py.params import defaults

positive = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False)


def test_paper_parameters_are_stable(paper):
    result = routh(zero_delay_coefficients(paper))
    assert result.stable
    assert len(result.first_column) == 5
    b1 = (55.406 * 14558.33 - 2.34 * 248549.55) / 55.406  # eq. 22 by hand
    assert np.isclose(result.first_column[2], b1)


@settings(max_examples=200, deadline=None)
@given(st.fixed_dictionaries({k: positive for k in
                              ("M", "J", "B", "K", "Gp", "Gv", "E", "la", "KA", "Kd", "Kp")}),
       st.floats(min_value=0.0, max_value=1e3))
def test_routh_verdict_equals_eigenvalue_verdict(values, kf):
    p = {**defaults(), **values, "Kf": kf}
    A0, A1, A2 = state_space(p)
    eigen_stable = bool(np.all(np.linalg.eigvals(A0 + A1 + A2).real < 0))
    assert routh(zero_delay_coefficients(p)).stable == eigen_stable
    assert eigen_stable  # the paper's claim: stable for every positive parameter set


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(min_value=-10, max_value=10), min_size=3, max_size=7))
def test_routh_on_arbitrary_polynomials(coefficients):
    c = np.array([1.0] + coefficients)
    roots = np.roots(c)
    if np.any(np.abs(roots.real) < 1e-6):  # marginal: the verdict is a matter of rounding
        return
    assert routh(c).stable == bool(np.all(roots.real < 0))


def test_zero_pivot_is_not_stable():
    assert not routh([1.0, 0.0, 1.0, 1.0]).stable
    assert routh_array([1.0, 2.0, 3.0]).shape == (3, 2)
