"""The bands of K_A by D-decomposition, against the eigenvalues and the winding count."""

import json
import subprocess
import sys

import numpy as np
import pytest

from fad_analysis.theory import sampled
from fad_analysis.theory.folded import folded_determinant
from fad_analysis.theory.gain_bands import _characteristic, _Decomposition, gain_bands
from fad_msgs_py.params import defaults

# Issue 30's operator (stable, unstable from about 7 to 50, stable again to about 2819)
TWO_BANDS = ({"Gp": 1.0, "Gv": 0.3, "K": 6.0, "B": 1.5}, 0.11, 0.06)
# the identify scenario's delays (unstable below about 32), the paper's at 40 ms, issue
# 28's co-contracted operator at 40 ms (unstable below about 134), same-tick at 100 ms
OPERATORS = [TWO_BANDS, pytest.param(({}, 0.09, 0.07), marks=pytest.mark.slow),
             ({}, 0.04, 0.04), ({"Gp": 3.0, "Gv": 0.6, "K": 6.0, "B": 1.4}, 0.04, 0.04),
             pytest.param(({"pipeline": 0, "zoh_lead": 0.0}, 0.1, 0.1), marks=pytest.mark.slow)]


def growth(p, gain, d1, d2):
    return sampled.sampled_stability({**p, "KA": gain}, 1000.0, d1, d2).growth_rate


def test_the_characteristic_function_is_affine_in_the_gain():
    """What the method rests on: f(lambda; K_A) = A + K_A B, checked at K_A = 7 and 3000
    on both sides of the unit circle."""
    change, d1, d2 = TWO_BANDS
    p = {**defaults(), **change}
    w = np.linspace(0.0, np.pi, 50)
    for radius in (0.99, 1.0, 1.01):
        at, layout = _characteristic(p, 1000.0, d1, d2, radius)
        a, b = at(w)
        for gain in (7.0, 3000.0):
            core, _ = sampled._core_rows({**p, "KA": gain}, 1000.0, d1, d2)
            taps = sampled._history_taps(core, layout)
            f = folded_determinant(
                core, layout.core, taps, radius * np.exp(1j * w),
                lambda back: np.exp(-back * (np.log(radius) + 1j * w)))
            assert np.allclose(f, a + gain * b, rtol=1e-9, atol=1e-12 * np.abs(f).max())


@pytest.mark.parametrize("operator", OPERATORS)
def test_bands_equal_the_grid_search_and_their_edges_hold_a_root_on_the_circle(operator):
    """Against the grid of gains 10 % apart bisected by eigenvalues (the method before):
    the same bands to its 0.1 %; each edge inside the search has growth 0 to 1e-6 1/s
    (a root on the unit circle), and 30 gains drawn across 1 to 1e4 are stable exactly
    where the winding count (no eigenvalues) says they are. (Two operators slow: the grid
    search takes 3-5 s for each.)"""
    change, d1, d2 = operator
    p = {**defaults(), **change}
    bands = gain_bands(p, 1000.0, d1, d2)
    grid = sampled.stable_bands(lambda g: sampled._stable({**p, "KA": g}, 1000.0, d1, d2))
    assert len(bands) == len(grid) >= 1, (bands, grid)
    for (a, b), (ga, gb) in zip(bands, grid):
        assert a == pytest.approx(ga, rel=1.5e-3) and b == pytest.approx(gb, rel=1.5e-3)
        for edge in (a, b):
            if 1.0 < edge < 1e6:
                assert abs(growth(p, edge, d1, d2)) < 1e-6, (edge, growth(p, edge, d1, d2))

    def winding_stable(gain):
        return sampled.unstable_count_winding({**p, "KA": gain}, 1000.0, d1, d2) == 0
    for gain in np.exp(np.random.default_rng(30).uniform(0.0, np.log(1e4), 30)):
        assert winding_stable(gain) == any(a <= gain <= b for a, b in bands), gain


@pytest.mark.parametrize("change, d1, d2, radius", [
    ({}, 0.04, 0.04, 1.0), ({}, 0.04, 0.04, float(np.exp(-0.5e-3))),
    ({"K": 5.63, "Gp": 1.19, "Gv": 0.217, "B": 0.977}, 0.067, 0.0446, 1.0),
    ({}, 0.27, 0.045, float(np.exp(-2e-3)))])
def test_the_count_outside_the_circle_equals_the_eigenvalues(change, d1, d2, radius):
    """How gain_bands judges each interval (the winding of A + K_A B on the crossings'
    grid, its steps cut where they pass a root near the circle) against the eigenvalues of
    Phi: the same count of roots outside the circle at gains drawn across 1 to 1e5 and at
    the paper's operator's K_A 53, whose slowest root lies 2.5e-4 inside the circle, closer
    than one step of the grid (the last operator holds 317 past samples)."""
    p = {**defaults(), **change}
    decomposition = _Decomposition(p, 1000.0, d1, d2, radius)
    gains = [53.0, *np.exp(np.random.default_rng(28).uniform(0.0, np.log(1e5), 5))]
    for gain in gains:
        eig = np.linalg.eigvals(sampled.transition_matrix({**p, "KA": gain}, 1000.0, d1, d2))
        assert decomposition.outside(gain) == int(np.sum(np.abs(eig) > radius)), gain


def test_issue_30s_operator_has_two_bands():
    change, d1, d2 = TWO_BANDS
    bands = gain_bands({**defaults(), **change}, 1000.0, d1, d2)
    assert len(bands) == 2 and bands[0][0] == 1.0, bands
    assert 6.0 < bands[0][1] < 7.0 and 40.0 < bands[1][0] < 55.0 and 2700 < bands[1][1] < 2900


@pytest.mark.parametrize("sigma", [1.0, 3.0])
def test_bands_with_a_growth_bound_end_where_the_growth_is_that_bound(sigma):
    """growth <= -sigma: the circle of radius exp(-sigma h). The paper's operator at
    40 ms keeps 1 1/s in two bands (16.2 and 115-2743 by this method): each edge inside
    the search grows at -sigma to 1e-6, and 30 gains drawn at random are within the
    bound exactly where the eigenvalues say."""
    p, d1, d2 = defaults(), 0.04, 0.04
    bands = gain_bands(p, 1000.0, d1, d2, growth_at_most=-sigma)
    assert bands
    for a, b in bands:
        for edge in (a, b):
            if 1.0 < edge < 1e6:
                assert growth(p, edge, d1, d2) == pytest.approx(-sigma, abs=1e-6)
    for gain in np.exp(np.random.default_rng(31).uniform(0.0, np.log(1e4), 30)):
        inside = any(a <= gain <= b for a, b in bands)
        assert (growth(p, gain, d1, d2) < -sigma) == inside, gain


def test_the_two_bands_are_given_everywhere_a_largest_gain_was():
    """Issue 30 item 1: `sampled --max-gain` (text and JSON), the runner's prediction (as
    printed), the live margins the analysis node publishes, and `identify`'s margins for
    an arm fitted to that operator: one set of bands, both. (That the runner and the node
    carry them onto --json and /diagnostics: test_recording's paper run.)"""
    from fad_analysis.operator.fit import FisherEstimate
    from fad_analysis.operator.margins import operator_margins
    from fad_analysis.operator.text import identification_text
    from fad_analysis.ros.live import live_margins
    from fad_runner.prediction import describe_prediction, prediction
    from graph_support import ROOT
    change, d1, d2 = TWO_BANDS
    p = {**defaults(), **change, "d1": d1, "d2": d2}
    truth = [list(band) for band in gain_bands(p, 1000.0, d1, d2)]
    words = "1 to 6.395, 46.94 to 2819 (searched 1 to 1e+06)"
    sets = [x for k, v in {**change, "d1": d1, "d2": d2}.items() for x in ("--set", f"{k}={v}")]

    def cli(*args):
        result = subprocess.run([sys.executable, "-m", "fad_analysis.cli", "sampled",
                                 "--max-gain", *sets, *args], capture_output=True, text=True,
                                timeout=120, cwd=ROOT)
        assert result.returncode == 0, result.stderr
        return result.stdout
    assert f"stable K_A: {words}" in cli()
    assert json.loads(cli("--json").splitlines()[-1])["stable_KA_bands"] == truth
    predicted = prediction(p)
    assert predicted["stable_KA_bands"] == truth
    assert f"stable K_A at 1000 Hz with this operator: {words}" in describe_prediction(
        p, predicted)
    assert live_margins(p)["stable_KA_bands"] == truth

    theta = np.array([p[name] for name in ("J", "B", "K", "Gp", "Gv", "d1", "d2")])
    tight = np.diag((1e-6 * np.maximum(np.abs(theta), 1e-3)) ** 2)
    m = operator_margins(p, FisherEstimate(theta, tight, tight))
    assert m["stable_KA_bands"] == truth
    doc = {"identifiable": True, "reason": "", "best_fit": {}, "estimate": {}, "ci95": {},
           "units": {}, "margins": m}
    assert f"stable K_A, sampled, the fitted arm: {words}" in identification_text(doc)
