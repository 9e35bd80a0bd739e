"""Equal delays: the paper's numbers, two independent methods, and the spectrum as referee."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fad_analysis.theory.characteristic import quasi_polynomial
from fad_analysis.theory.equal_delay import critical_delays, equal_delay
from fad_analysis.theory.paper import PAPER_EQUAL_DELAY
from fad_analysis.theory.spectrum import rightmost_roots


def test_paper_section_5_numbers(paper):
    critical = equal_delay(paper).critical
    assert_allclose(critical.T, PAPER_EQUAL_DELAY["T"], atol=5e-6)
    assert_allclose(critical.omega, PAPER_EQUAL_DELAY["omega"], atol=5e-4)
    assert_allclose(critical.delay, PAPER_EQUAL_DELAY["d_c"], atol=5e-5)
    # and the root really sits on the imaginary axis there
    q = quasi_polynomial(paper)
    residual = abs(q(1j * critical.omega, critical.delay, critical.delay))
    assert residual < 1e-9 * abs(np.polyval(q.a, 1j * critical.omega))


def test_rekasius_route_agrees_with_direct_method(paper):
    result = equal_delay(paper, max_delay=2.0)
    real = [r for r in result.rekasius if r.real_omega]
    assert [round(r.T, 5) for r in result.rekasius] == [0.11131, 2.44383]  # paper: 2.44372
    assert len(real) == 1
    assert_allclose(real[0].delays(2.0), [c.delay for c in result.sweep.crossings], rtol=1e-9)
    assert_allclose(real[0].omega, result.sweep.crossings[0].omega, rtol=1e-9)


def test_paper_eq_25_period_is_2pi_over_omega(paper):
    # The paper prints d|l=1 = 3.3015, from "+ l pi" outside the 2/w; the true next crossing:
    crossings = equal_delay(paper).sweep.crossings
    assert_allclose(crossings[1].delay - crossings[0].delay, 2 * np.pi / crossings[0].omega)


@pytest.mark.parametrize("gains", [{}, {"Kd": 0.0, "Kp": 0.0}, {"KA": 1e5, "Gv": 1.11},
                                   {"KA": 60.0, "Gv": 0.8}])
def test_unstable_root_counts_match_spectrum_between_crossings(paper, gains):
    p = {**paper, **gains}
    sweep = equal_delay(p, max_delay=0.6).sweep
    for start, stop, count in sweep.intervals:
        middle = 0.5 * (start + stop)
        assert rightmost_roots(p, middle, middle, count=8).unstable_count() == count


def test_fig5_verdicts(paper):
    for gv, stable in ((1.11, False), (0.3, True)):
        p = {**paper, "KA": 1e5, "Gv": gv}
        d_c = equal_delay(p).sweep.critical_delay
        assert (d_c > 0.04) is stable
        assert rightmost_roots(p, 0.04, 0.04).stable is stable


def test_no_crossing_means_no_critical_delay(paper):
    result = equal_delay({**paper, "Gp": 0.0, "Gv": 0.0})  # no delayed reflex at all
    assert result.stable_at_zero_delay and result.critical is None
    assert result.sweep.critical_delay is None


@pytest.mark.parametrize("max_delay", [0.0, 0.1, 0.159])
def test_a_range_short_of_the_first_crossing_still_gives_it(paper, max_delay):
    """Below d_c no crossing is in range, yet the loop crosses: the first crossing past
    the range is d_c, the one a full range finds (before: 'd_c does not exist')."""
    short, full = equal_delay(paper, max_delay=max_delay), equal_delay(paper, max_delay=2.0)
    assert short.sweep.crossings == [] and short.critical is None
    assert short.sweep.beyond == full.sweep.crossings[0]
    assert equal_delay({**paper, "Gp": 0.0, "Gv": 0.0}, max_delay=0.1).sweep.beyond is None


def test_critical_delay_beyond_max_delay_is_said(paper):
    import json
    import subprocess
    import sys
    run = subprocess.run([sys.executable, "-m", "fad_analysis.cli", "critical-delay",
                          "--max-delay", "0.1", "--json"], capture_output=True, text=True)
    doc = json.loads(run.stdout)
    assert doc["d_c"] == pytest.approx(PAPER_EQUAL_DELAY["d_c"], abs=5e-5)
    assert doc["d_c_beyond_max_delay"] is True and "past it" in doc["message"]


def test_unstable_at_zero_delay_gives_zero(paper):
    result = equal_delay({**paper, "Kd": -200.0})  # outside the schema, on purpose
    assert not result.stable_at_zero_delay
    assert result.sweep.critical_delay == 0.0


def test_single_delay_critical_values_against_spectrum(paper):
    values = critical_delays(paper)
    for key, pair in (("d1_c", lambda d: (d, 0.0)), ("d2_c", lambda d: (0.0, d)),
                      ("d_c", lambda d: (d, d))):
        d = values[key]
        assert rightmost_roots(paper, *pair(0.99 * d)).stable
        assert not rightmost_roots(paper, *pair(1.01 * d)).stable
