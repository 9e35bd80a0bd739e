"""The growth rate by Newton's method from a nearby root, against the eigenvalues of Phi."""

import numpy as np
import pytest

from fad_analysis.theory import sampled
from fad_analysis.theory.dominant_root import growth_from, root_of
from fad_msgs_py.params import defaults

RATE = 1000.0
# the paper's operator at 40 ms; a co-contracted one; an operator a 2 s window allowed
# with 317 past samples (d1 270 ms)
LOOPS = [({}, 0.04, 0.04), ({"Gp": 3.0, "Gv": 0.6, "K": 6.0, "B": 1.4}, 0.04, 0.04),
         ({"K": 5.63, "Gp": 1.19, "Gv": 0.217, "B": 0.977}, 0.27, 0.045)]


@pytest.mark.parametrize("change, d1, d2", LOOPS)
def test_from_a_nearby_loops_root_the_growth_is_the_eigenvalues(change, d1, d2):
    """Started from the dominant root of the same operator 5 % stiffer and with 2 ms
    longer reflexes: the spectral radius of Phi to 1e-9 1/s, at a gain on each side of
    the stability boundary."""
    for gain in (60.0, 125.0, 3000.0):
        p = {**defaults(), **change, "KA": gain}
        near = {**p, "K": 1.05 * p["K"]}
        start = root_of(sampled.sampled_stability(near, RATE, d1 + 0.002, d2 + 0.002))
        found = growth_from(p, RATE, d1, d2, start)
        eig = np.linalg.eigvals(sampled.transition_matrix(p, RATE, d1, d2))
        truth = RATE * np.log(np.max(np.abs(eig)))
        assert found is not None, gain
        assert found[0] == pytest.approx(truth, abs=1e-9), gain
        assert np.min(np.abs(eig - found[1])) < 1e-9


def test_a_root_that_is_not_the_dominant_one_is_refused():
    """Started at the second root of the paper's loop (by modulus, upper half-plane),
    Newton converges there; the winding count finds a root outside and says None."""
    p, d1, d2 = {**defaults(), "KA": 125.0}, 0.04, 0.04
    eig = np.linalg.eigvals(sampled.transition_matrix(p, RATE, d1, d2))
    upper = sorted(eig[eig.imag > 1e-9], key=abs, reverse=True)
    assert abs(upper[1]) < abs(upper[0]) - 1e-6
    assert growth_from(p, RATE, d1, d2, upper[1]) is None
    assert growth_from(p, RATE, d1, d2, upper[0]) is not None


@pytest.mark.parametrize("change, d1, d2", LOOPS)
def test_the_count_with_a_root_divided_out_is_the_eigenvalues(change, d1, d2):
    """Just outside each of the loop's three largest complex roots (upper half-plane),
    the winding count with that root's pair divided out (`outside_of`, as the proof
    takes it) and without it both give the eigenvalues of Phi farther out."""
    from fad_analysis.theory.gain_bands import outside_of
    p = {**defaults(), **change, "KA": 125.0}
    eig = np.linalg.eigvals(sampled.transition_matrix(p, RATE, d1, d2))
    folded, layout = sampled.folded_of(p, RATE, d1, d2)
    for root in sorted(eig[eig.imag > 1e-6], key=abs, reverse=True)[:3]:
        radius = abs(root) * (1.0 + 1e-7)
        farther = int(np.sum(np.abs(eig) > radius))
        assert outside_of(folded, layout, radius, root) == farther
        assert outside_of(folded, layout, radius) == farther
